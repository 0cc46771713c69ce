"""The ``controller_state`` record and its one codec (encode: controller, decode: logger, tests).

Pure Python: no rclpy, no message packages, so the logger's core and the unit tests use the
very code the controller publishes with.

Wire form: a std_msgs/Float64MultiArray in plain CDR with one ``MultiArrayDimension`` per
entry (``label`` = the entry's name, ``size`` 1, ``stride`` 1, ``data_offset`` 0) and the
values in ``data``, in the same order: ``layout.dim[i].label`` names ``data[i]``. Every
record carries its labels, so any subscriber (``ros2 topic echo controller_state``, a
logger started late, a record after a law switch) can name every value without knowing
the law. The record starts with :data:`CONTROLLER_STATE_HEADER`; the law's own entries
follow. Why this form and not a typed ``.msg``: ``docs/decisions.md``.

Several records in one message (the controller sends its records in batches, one message
every few steps, to save the middleware's per-message work): the same form with
``dim[i].size`` = the number of records n and ``data`` = the n records one after the other
(entry i of record k is ``data[k * len(dim) + i]``), so ``ros2 topic echo`` still shows every
name and a one-record message is byte for byte the form above (``size`` 1).
:meth:`RecordDecoder.records` yields every record of a message.

Cheap at 1 kHz: the labels change only at a law switch, so :class:`RecordEncoder` lays out
the bytes before the data once per label set (and batch size), and each message appends its
doubles (the data sequence is the message's last field). :class:`RecordDecoder` remembers
the layout bytes of the previous message and, when they match, reads the values with one
``struct.unpack_from``.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence

from crane_msgs_py.cdr import CDR_LE, HEADER_LEN, aligned, endian

CONTROLLER_STATE_HEADER = (
    "stamp_s",
    "seq",
    "samples",
    "law_id",
    "x_m",
    "x_dot_mps",
    "theta_rad",
    "theta_dot_radps",
    "target_m",
    "force_raw_n",
    "force_n",
    "saturated",
)
"""Entries every controller_state record starts with, in this order.

``stamp_s`` is the stamp of the joint_states sample the step answered [s]; ``seq`` counts
the controller's published records (0, 1, 2, ...), so a subscriber detects a lost record
exactly. ``samples`` counts the joint_states samples the controller has received, this one
included, so a subscriber counts the samples that got no record from the records alone
(``Δsamples − Δseq`` between two records). ``force_raw_n`` is the law's output before
saturation, ``force_n`` the published command, ``saturated`` is 1.0 when they differ. The
law's own record (its labels carry their units, e.g. ``s_mps``, ``P_hat_1_kg``) follows.
"""


def check_labels(labels: Sequence[str]) -> str:
    """Reason ``labels`` cannot name a record, or "".

    The one label rule of the contract (the controller checks a law's labels with it, the
    logger every label set it receives): each label is a non-empty ASCII snake_case
    identifier (letters, digits, ``_``; not starting with a digit), so it can name a CSV
    column as it is, and no label appears twice.
    """
    seen: set[str] = set()
    for lab in labels:
        if not isinstance(lab, str) or not lab:
            return f"label {lab!r} is not a snake_case identifier"
        if not lab.isascii() or not lab.replace("_", "").isalnum():
            return f"label {lab!r} is not a snake_case identifier"
        if lab[0].isdigit():
            return f"label {lab!r} starts with a digit"
        if lab in seen:
            return f"label {lab!r} appears twice"
        seen.add(lab)
    return ""


class RecordEncoder:
    """Serialised controller_state messages for one label set, ready for ``publish``.

    ``encode(values)`` returns the bytes of a one-record message, ``encode_many(flat, n)``
    those of n records given one after the other in ``flat`` (little-endian plain CDR);
    rclpy publishes ``bytes`` as they are. Raises ValueError at construction for labels that
    :func:`check_labels` refuses.
    """

    def __init__(self, labels: Sequence[str]) -> None:
        labels = tuple(labels)
        reason = check_labels(labels)
        if reason:
            raise ValueError(reason)
        self.labels = labels
        self._prefixes: dict[int, tuple[bytes, struct.Struct]] = {}
        self._prefix, self._struct = self._layout(1)

    def _layout(self, n: int) -> tuple[bytes, struct.Struct]:
        """The bytes before the data of an n-record message, and the data's Struct."""
        got = self._prefixes.get(n)
        if got is not None:
            return got
        labels = self.labels
        out = bytearray(CDR_LE)
        out += struct.pack("<I", len(labels))
        for lab in labels:
            raw = lab.encode("ascii") + b"\x00"
            out += struct.pack("<I", len(raw)) + raw
            out += bytes(aligned(len(out), 4) - len(out))
            out += struct.pack("<II", n, 1)  # size (records), stride
        out += struct.pack("<II", 0, n * len(labels))  # data_offset, number of values
        out += bytes(aligned(len(out), 8) - len(out))
        got = (bytes(out), struct.Struct(f"<{n * len(labels)}d"))
        if len(self._prefixes) < 64:  # a controller uses one or two batch sizes
            self._prefixes[n] = got
        return got

    def encode(self, values: Sequence[float]) -> bytes:
        """The one-record message of ``values`` (one per label, in label order)."""
        try:
            return self._prefix + self._struct.pack(*values)
        except struct.error as e:
            raise ValueError(f"{len(self.labels)} labels but {len(values)} values: {e}") from e

    def encode_many(self, flat: Sequence[float], n: int) -> bytes:
        """The message of ``n`` >= 1 records whose values are given one record after the
        other in ``flat`` (``n * len(labels)`` floats)."""
        if n < 1 or len(flat) != n * len(self.labels):
            raise ValueError(f"{n} records of {len(self.labels)} labels but {len(flat)} values")
        prefix, st = self._layout(n)
        try:
            return prefix + st.pack(*flat)
        except struct.error as e:
            raise ValueError(f"controller_state batch not encoded: {e}") from e


class RecordDecoder:
    """Decodes serialised controller_state messages into their labels and records.

    Reads any plain-CDR Float64MultiArray (either byte order). Layout (alignment relative
    to the byte after the encapsulation header): ``uint32 n_dim``; per dim ``string label``
    (uint32 length with the NUL, the bytes, pad to 4), ``uint32 size``, ``uint32 stride``;
    ``uint32 data_offset``; ``uint32 n``; pad to 8; ``float64 data[n]``. A message holds k
    records when every dim's ``size`` is k and ``n`` is k times the number of dims;
    otherwise it is read as one record (whose value count :func:`record_dict` checks).

    :meth:`records` returns ``(labels, records)``, every record of the message as a tuple
    of floats in order; :meth:`decode` returns ``(labels, values)`` of the message's last
    (newest) record, which is all a display needs. A message whose length and layout bytes
    (padding masked out: serialisers need not initialise it) match the previous one is
    decoded with a single ``struct`` call, and the *same* ``labels`` tuple object is
    returned, so a caller can compare label sets by identity first. Raises ValueError for
    a message that is not such an array. It does not judge the labels (see
    :func:`check_labels`).
    """

    def __init__(self) -> None:
        self._size = -1
        self._key_len = 0
        self._mask = 0
        self._key = 0
        self._labels: tuple[str, ...] = ()
        self._unpack: Callable[[bytes, int], tuple[float, ...]] = struct.Struct("<0d").unpack_from
        self._data_pos = 0
        self._n_records = 1
        self._last_pos = 0
        self._one = self._unpack
        self._record_struct = struct.Struct("<0d")

    def _known(self, buf: bytes) -> bool:
        return (
            len(buf) == self._size
            and int.from_bytes(buf[: self._key_len], "little") & self._mask == self._key
        )

    def decode(self, buf: bytes) -> tuple[tuple[str, ...], tuple[float, ...]]:
        """``(labels, values)`` of the message's last record."""
        if not self._known(buf):
            self._parse(buf)
        if self._n_records == 1:
            return self._labels, self._unpack(buf, self._data_pos)
        return self._labels, self._one(buf, self._last_pos)

    def records(self, buf: bytes) -> tuple[tuple[str, ...], tuple[tuple[float, ...], ...]]:
        """``(labels, records)``: every record of the message, oldest first."""
        if not self._known(buf):
            self._parse(buf)
        if self._n_records == 1:
            return self._labels, (self._unpack(buf, self._data_pos),)
        start = self._data_pos
        end = start + self._record_struct.size * self._n_records
        return self._labels, tuple(self._record_struct.iter_unpack(memoryview(buf)[start:end]))

    def _parse(self, buf: bytes) -> None:
        e = endian(buf)
        u32 = struct.Struct(e + "I").unpack_from
        pos = HEADER_LEN
        pads: list[tuple[int, int]] = []

        def align(pos: int, n: int) -> int:
            a = aligned(pos, n)
            if a != pos:
                pads.append((pos, a))
            return a

        try:
            (n_dim,) = u32(buf, pos)
            pos += 4
            if n_dim > len(buf):
                raise ValueError(f"{n_dim} dimensions in a {len(buf)}-byte message")
            labels = []
            sizes = set()
            for _ in range(n_dim):
                (n_chars,) = u32(buf, pos)
                pos += 4
                raw = buf[pos : pos + n_chars]
                if n_chars == 0 or len(raw) != n_chars or raw[-1] != 0:
                    raise ValueError("a label is not a NUL-terminated string")
                labels.append(raw[:-1].decode("utf-8", "replace"))
                pos = align(pos + n_chars, 4)
                sizes.add(u32(buf, pos)[0])
                pos += 8  # size, stride
            pos += 4  # data_offset
            (n,) = u32(buf, pos)
            pos += 4
            key_len = pos
            pos = align(pos, 8)
            if pos + 8 * n > len(buf):
                raise ValueError(f"{n} values do not fit in a {len(buf)}-byte message")
            unpack = struct.Struct(f"{e}{n}d").unpack_from
        except struct.error as err:
            raise ValueError(f"truncated Float64MultiArray: {err}") from err
        k = sizes.pop() if len(sizes) == 1 else 1
        if not (k > 1 and k * n_dim == n):
            k = 1
        mask = bytearray(b"\xff" * key_len)
        for a, b in pads:
            mask[a : min(b, key_len)] = bytes(max(0, min(b, key_len) - a))
        self._mask = int.from_bytes(mask, "little")
        self._key = int.from_bytes(buf[:key_len], "little") & self._mask
        self._key_len = key_len
        self._size = len(buf)
        self._labels = tuple(labels)
        self._unpack = unpack
        self._data_pos = pos
        self._n_records = k
        self._record_struct = struct.Struct(f"{e}{n_dim}d")
        self._one = self._record_struct.unpack_from
        self._last_pos = pos + (k - 1) * 8 * n_dim


def record_dict(labels: Sequence[str], values: Sequence[float]) -> dict[str, float]:
    """``{label: value}`` of one decoded record. Raises ValueError when the numbers differ."""
    if len(labels) != len(values):
        raise ValueError(f"controller_state has {len(labels)} labels but {len(values)} values")
    return dict(zip(labels, values, strict=True))


def decode_record(buf: bytes) -> dict[str, float]:
    """``{label: value}`` of the last record of a serialised message (a fresh decoder: for
    tests and tools, not for a 1 kHz loop, which keeps one :class:`RecordDecoder`)."""
    return record_dict(*RecordDecoder().decode(buf))


def decode_records(buf: bytes) -> list[dict[str, float]]:
    """``{label: value}`` of every record of a serialised message, oldest first (a fresh
    decoder, as :func:`decode_record`)."""
    labels, recs = RecordDecoder().records(buf)
    return [record_dict(labels, r) for r in recs]
