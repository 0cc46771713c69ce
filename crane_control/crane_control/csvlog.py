"""Pure core of the CSV logger: decoding, column naming, row formatting, accounting, files.

No rclpy and no message packages here (a test checks it): the logger node hands this module
the raw bytes of each message (a ``raw=True`` subscription) and plain values, and calls
:meth:`RunLog.flush` from a timer. Everything that decides what ends up in the run folder
is here, so it is tested without ROS.

Run folder (``output_dir``, created by :class:`RunLog`, never reused):

- ``log.csv``: one row per control step (columns: :class:`Layout`). When the labels of the
  controller's record change mid-run (another law with other entries), the rows that follow
  go to a new part file ``log.part2.csv`` (then ``log.part3.csv``, ...), each with its own
  header; ``time_s`` keeps counting from the run's first record, so the parts concatenate.
- ``events.csv``: every parameter change seen on ``/parameter_events``.
- ``params.yaml``: the parameter snapshot (ROS params-file form, :func:`params_yaml`).
- ``summary.json``: written at the end (:meth:`RunLog.close`).

Why raw bytes: deserialising a 20-entry ``Float64MultiArray`` in rclpy costs ~50 us and a
``JointState`` ~18 us; at 1 kHz that alone took 30 % of a core. Reading the CDR buffer
directly (:class:`Float64MultiArrayDecoder`, :func:`joint_state_stamp`) halves the
logger's load (measured in ``docs/logger.md``).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import struct
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

# --- CDR decoding ------------------------------------------------------------------------

_CDR_BE = b"\x00\x00"
_CDR_LE = b"\x00\x01"


def _endian(buf: bytes) -> str:
    """struct byte-order prefix of a serialised ROS 2 message (plain CDR, XCDR1)."""
    if len(buf) < 4:
        raise ValueError(f"message of {len(buf)} bytes is too short for a CDR header")
    rep = buf[:2]
    if rep == _CDR_LE:
        return "<"
    if rep == _CDR_BE:
        return ">"
    raise ValueError(f"unsupported CDR encapsulation 0x{rep.hex()} (expected plain CDR)")


def joint_state_stamp(buf: bytes) -> float:
    """``header.stamp`` of a serialised sensor_msgs/JointState in seconds [s].

    Computed as ``sec + nanosec * 1e-9``, exactly like
    :func:`crane_msgs_py.convert.stamp_to_seconds`, so it compares equal (bit for bit) to
    the ``stamp_s`` the controller puts in the record answering this sample.
    """
    e = _endian(buf)
    if len(buf) < 12:
        raise ValueError(f"JointState of {len(buf)} bytes has no stamp")
    sec, nanosec = struct.unpack_from(e + "iI", buf, 4)
    return sec + nanosec * 1e-9


class Float64MultiArrayDecoder:
    """Decodes a serialised std_msgs/Float64MultiArray into ``(labels, values)``.

    Layout (plain CDR, alignment relative to the byte after the 4-byte encapsulation
    header): ``uint32 n_dim``; per dim ``string label`` (uint32 length with the NUL, the
    bytes, pad to 4), ``uint32 size``, ``uint32 stride``; ``uint32 data_offset``;
    ``uint32 n``; pad to 8; ``float64 data[n]``.

    The layout of a controller's records rarely changes, so the bytes that define it are
    remembered: a message whose length and layout bytes (padding masked out, it is not
    initialised by the serialiser) match the previous one is decoded with a single
    ``struct.unpack_from``, and the *same* ``labels`` tuple object is returned.
    """

    def __init__(self) -> None:
        self._size = -1
        self._key_len = 0
        self._mask = 0
        self._key = 0
        self._labels: tuple[str, ...] = ()
        self._unpack: Callable[[bytes, int], tuple[float, ...]] = struct.Struct("<0d").unpack_from
        self._data_pos = 0

    def decode(self, buf: bytes) -> tuple[tuple[str, ...], tuple[float, ...]]:
        if (
            len(buf) == self._size
            and int.from_bytes(buf[: self._key_len], "little") & self._mask == self._key
        ):
            return self._labels, self._unpack(buf, self._data_pos)
        return self._parse(buf)

    def _parse(self, buf: bytes) -> tuple[tuple[str, ...], tuple[float, ...]]:
        e = _endian(buf)
        u32 = struct.Struct(e + "I").unpack_from
        origin = 4
        pos = origin
        pads: list[tuple[int, int]] = []

        def align(pos: int, n: int) -> int:
            aligned = origin + -(-(pos - origin) // n) * n
            if aligned != pos:
                pads.append((pos, aligned))
            return aligned

        try:
            (n_dim,) = u32(buf, pos)
            pos += 4
            if n_dim > len(buf):
                raise ValueError(f"{n_dim} dimensions in a {len(buf)}-byte message")
            labels = []
            for _ in range(n_dim):
                (n_chars,) = u32(buf, pos)
                pos += 4
                raw = buf[pos : pos + n_chars]
                if n_chars == 0 or len(raw) != n_chars or raw[-1] != 0:
                    raise ValueError("a label is not a NUL-terminated string")
                labels.append(raw[:-1].decode("utf-8", "replace"))
                pos = align(pos + n_chars, 4)
                pos += 8  # size, stride
            pos += 4  # data_offset
            (n,) = u32(buf, pos)
            pos += 4
            key_len = pos
            pos = align(pos, 8)
            if pos + 8 * n > len(buf):
                raise ValueError(f"{n} values do not fit in a {len(buf)}-byte message")
            unpack = struct.Struct(f"{e}{n}d").unpack_from
            values = unpack(buf, pos)
        except struct.error as err:
            raise ValueError(f"truncated Float64MultiArray: {err}") from err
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
        return self._labels, values


# --- columns and rows ------------------------------------------------------------------


def check_label(label: str) -> str:
    """Reason a record label cannot name a CSV column, or ""."""
    if not label or not label.isascii() or not label.replace("_", "").isalnum():
        return f"label {label!r} is not a snake_case identifier"
    if label[0].isdigit():
        return f"label {label!r} starts with a digit"
    return ""


class Layout:
    """The CSV columns for one label set of the controller's record, and its row format.

    Columns: ``time_s`` (stamp_s minus the run's first stamp_s, rounded to 1 us), then the
    record's header entries in their order except ``law_id``, then ``law`` (the law's
    name), then every entry of the law's own record under its own label (labels carry
    their units: ``s_mps``, ``P_hat_1_kg``). A law label that collides with ``time_s`` or
    ``law`` is prefixed ``law_`` (then suffixed ``_2``, ``_3`` until unique).

    Values are written with ``repr`` (shortest round-trip form, ``nan``/``inf`` for
    non-finite values), ``seq`` as an integer.
    """

    def __init__(self, labels: tuple[str, ...], header: Sequence[str]) -> None:
        h = len(header)
        if tuple(labels[:h]) != tuple(header):
            raise ValueError(
                f"record labels {list(labels[:h])} do not start with the controller_state "
                f"header {list(header)}"
            )
        seen: set[str] = set()
        for lab in labels:
            reason = check_label(lab)
            if reason:
                raise ValueError(reason)
            if lab in seen:
                raise ValueError(f"label {lab!r} appears twice")
            seen.add(lab)
        self.labels = labels
        self.n_values = len(labels)
        self.header_len = h
        self.law_index = list(header).index("law_id")
        self.stamp_index = list(header).index("stamp_s")
        self.seq_index = list(header).index("seq")
        base = ["time_s"] + [x for x in header if x != "law_id"] + ["law"]
        taken = set(base)
        law_cols = []
        for lab in labels[h:]:
            col = lab
            if col in taken:
                col = "law_" + lab
                k = 2
                while col in taken or col in labels:
                    col = f"law_{lab}_{k}"
                    k += 1
            taken.add(col)
            law_cols.append(col)
        self.columns: tuple[str, ...] = tuple(base + law_cols)
        fmts = ["%r"] + ["%d" if x == "seq" else "%r" for x in header if x != "law_id"]
        fmts += ["%s"] + ["%r"] * len(law_cols)
        self.row_format = ",".join(fmts) + "\n"
        self.header_line = ",".join(self.columns) + "\n"

    def row(self, time_s: float, values: tuple[float, ...], law: str) -> tuple:
        """The argument tuple of :attr:`row_format` for one record."""
        li, h = self.law_index, self.header_len
        return (time_s, *values[:li], *values[li + 1 : h], law, *values[h:])


def format_rows(layout: Layout, rows: Iterable[tuple]) -> str:
    """CSV text of many rows at once (one ``%`` per row, one join)."""
    return "".join(map(layout.row_format.__mod__, rows))


# --- accounting ------------------------------------------------------------------------


class SeqTracker:
    """Counts lost records from the controller's ``seq`` (0, 1, 2, ... per record).

    - A jump forward by k > 1 is one gap of k - 1 lost records.
    - A jump backward to n is a reset (a restarted controller): the new controller numbers
      its records from 0, so the n records before this one were published and never
      received. They are one gap of n lost records (none if n = 0), listed with
      ``reset: True``.
    - A repeat of the last ``seq`` is a reset too (a duplicate), not a loss.

    The first ``seq`` seen is not judged: a logger that starts after the controller has
    lost nothing while it ran (``first`` tells). A restarted controller whose first
    record reaching the logger is numbered above the old one's last looks like a forward
    gap, so the count is then a lower bound.
    """

    MAX_LISTED = 200
    """Gaps listed one by one in the summary (all are counted)."""

    def __init__(self) -> None:
        self.first: int | None = None
        self.last: int | None = None
        self.gaps = 0
        self.lost = 0
        self.resets = 0
        self.listed: list[dict[str, float]] = []
        self.new_notes: list[str] = []

    def see(self, seq: int, time_s: float) -> None:
        last = self.last
        self.last = seq
        if last is None:
            self.first = seq
            return
        if seq == last + 1:
            return
        if seq > last:
            self.gaps += 1
            self.lost += seq - last - 1
            if len(self.listed) < self.MAX_LISTED:
                self.listed.append(
                    {"time_s": time_s, "after_seq": last, "next_seq": seq, "lost": seq - last - 1}
                )
            if len(self.new_notes) < 5:
                self.new_notes.append(
                    f"lost {seq - last - 1} record(s) between seq {last} and {seq} "
                    f"(at time_s ~{time_s:.3f})"
                )
        else:
            self.resets += 1
            if seq == last:
                if len(self.new_notes) < 5:
                    self.new_notes.append(f"seq {seq} came twice (a duplicate record?)")
                return
            if seq > 0:
                self.gaps += 1
                self.lost += seq
                if len(self.listed) < self.MAX_LISTED:
                    self.listed.append(
                        {
                            "time_s": time_s,
                            "after_seq": last,
                            "next_seq": seq,
                            "lost": seq,
                            "reset": True,
                        }
                    )
            if len(self.new_notes) < 5:
                self.new_notes.append(
                    f"seq went back from {last} to {seq} (controller restart?)"
                    + (
                        f": lost the {seq} record(s) it numbered before (at time_s ~{time_s:.3f})"
                        if seq
                        else ""
                    )
                )


MATCH_HORIZON_S = 10.0
"""How long a plant sample waits for its record [s of stamp time] before it is settled as
unanswered. Longer than a reliable-QoS retransmission can hold the record stream back
(Fast DDS re-sends after a heartbeat, 3 s by default), so a delayed record still finds
its sample; 10 s of 1 kHz stamps are 80 kB."""


class SampleMatcher:
    """Pairs plant samples (joint_states stamps) with the control records answering them.

    A record answers the sample whose stamp equals its ``stamp_s`` (the same float, see
    :func:`joint_state_stamp`). Each stream arrives in stamp order, but the two topics may
    interleave either way and one may be held back (a retransmission), so an unanswered
    sample waits in ``pending`` and a record that arrives before its sample in ``early``.
    Since samples come in order, a record older than the newest sample has lost its
    sample for good and is settled at once.

    Counted (see ``docs/logger.md``):

    - ``without_record``: samples stamped between the first and the last record that no
      record answered (the controller skipped them, or their record was lost: those are
      also counted as lost records by :class:`SeqTracker`);
    - ``before_first``: samples before the first record (logger or controller starting);
    - ``after_last``: samples after the last record when the log closes;
    - ``records_without_sample``: records whose sample the logger never saw, of which
      ``records_before_first_sample`` came before the logger's first sample (its
      joint_states subscription matched the plant later than the controller's did).

    Memory stays bounded: samples older than ``horizon_s`` [s] behind the newest sample
    are settled even when no record came (a stopped controller), and at most
    ``max_early`` records wait for their sample.
    """

    def __init__(self, horizon_s: float = MATCH_HORIZON_S, max_early: int = 10000) -> None:
        self.horizon_s = horizon_s
        self.max_early = max_early
        self.pending: deque[float] = deque()
        self.early: deque[float] = deque()
        self.samples = 0
        self.records = 0
        self.matched = 0
        self.without_record = 0
        self.before_first = 0
        self.records_without_sample = 0
        self.records_before_first_sample = 0
        self.after_last = 0
        self.first_sample: float | None = None
        self.first_record: float | None = None
        self.last_record = -math.inf
        self.new_notes: list[str] = []
        self._expired_after_last = 0
        self._finished = False

    def _no_sample(self, record_stamp: float) -> None:
        self.records_without_sample += 1
        if self.first_sample is None or record_stamp < self.first_sample:
            self.records_before_first_sample += 1

    def add_sample(self, stamp: float) -> None:
        self.samples += 1
        early = self.early
        if self.first_sample is None:
            self.first_sample = stamp
            n = sum(1 for r in early if r < stamp)
            if n:
                self.new_notes.append(
                    f"the first plant sample came after {n} control record(s) "
                    f"({stamp - early[0]:.3f} s of stamps): they have no plant sample "
                    "(the logger's joint_states subscription matched the plant late)"
                )
        if early:
            while early and early[0] < stamp:
                self._no_sample(early.popleft())
            if early and early[0] == stamp:
                early.popleft()
                self.matched += 1
                return
        if stamp < self.last_record:
            self.without_record += 1  # its record would have come before the later one
            return
        p = self.pending
        p.append(stamp)
        if p[0] < stamp - self.horizon_s:
            while p and p[0] < stamp - self.horizon_s:
                p.popleft()
                if self.first_record is None:
                    self.before_first += 1
                else:
                    self._expired_after_last += 1

    def add_record(self, stamp: float) -> None:
        self.records += 1
        p = self.pending
        if self.first_record is None:
            self.first_record = stamp
            while p and p[0] < stamp:
                p.popleft()
                self.before_first += 1
        if self._expired_after_last:
            self.without_record += self._expired_after_last
            self._expired_after_last = 0
        if stamp > self.last_record:
            self.last_record = stamp
        if p and p[0] == stamp:
            p.popleft()
            self.matched += 1
            return
        while p and p[0] < stamp:
            p.popleft()
            self.without_record += 1
        if p and p[0] == stamp:
            p.popleft()
            self.matched += 1
            return
        self.early.append(stamp)
        if len(self.early) > self.max_early:
            self._no_sample(self.early.popleft())

    def finish(self) -> None:
        """Settle what is left when the log closes (idempotent)."""
        if self._finished:
            return
        self._finished = True
        if self.first_record is None:
            self.before_first += len(self.pending) + self._expired_after_last
        else:
            for s in self.pending:
                if s < self.last_record:
                    self.without_record += 1
                else:
                    self.after_last += 1
            self.after_last += self._expired_after_last
        self.pending.clear()
        self._expired_after_last = 0
        for r in self.early:
            self._no_sample(r)
        self.early.clear()

    def counts(self) -> dict[str, int]:
        return {
            "plant_samples": self.samples,
            "plant_samples_with_record": self.matched,
            "plant_samples_without_record": self.without_record,
            "plant_samples_before_first_record": self.before_first,
            "plant_samples_after_last_record": self.after_last,
            "records_without_plant_sample": self.records_without_sample,
            "records_before_first_plant_sample": self.records_before_first_sample,
        }

    def plant_log_note(self) -> str:
        """ "" when every record so far has its plant sample, else one line saying how
        many have none and why that is likely."""
        n = self.records_without_sample
        if not n:
            return ""
        at_start = self.records_before_first_sample
        why = []
        if at_start:
            why.append(
                f"{at_start} before the logger's first plant sample (its joint_states "
                "subscription matched the plant after the controller's)"
            )
        if n - at_start:
            why.append(
                f"{n - at_start} later (samples lost, or held back more than {self.horizon_s:g} s)"
            )
        return (
            f"plant log incomplete: {n} of {self.records} control records have no plant "
            f"sample: {'; '.join(why)}"
        )


# --- files -------------------------------------------------------------------------------


class RunFolderError(Exception):
    """The run folder cannot be created or written at start: a message for the user."""


class LineFile:
    """A file written in whole lines with plain ``os.write`` (no hidden buffer).

    Whatever is passed to :meth:`write` ends with a newline, and a write that fails
    half-way (disk full, file-size limit) is cut back to the last complete line, so the
    file always ends on a whole line; the error is then raised as ``OSError``.
    """

    _os_write = staticmethod(os.write)  # replaced in tests to simulate a full disk

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        self.size = 0
        self.lines_kept = 0
        """After a failed write: the complete lines of it that stayed in the file."""

    def write(self, text: str) -> int:
        """Write complete lines; returns the number of lines written. Raises OSError after
        truncating the file to its last complete line."""
        data = text.encode()
        view = memoryview(data)
        done = 0
        try:
            while done < len(data):
                done += self._os_write(self.fd, view[done:])
        except OSError:
            keep = data.rfind(b"\n", 0, done) + 1
            try:
                os.ftruncate(self.fd, self.size + keep)
                os.lseek(self.fd, self.size + keep, os.SEEK_SET)
            except OSError:
                pass
            self.size += keep
            self.lines_kept = data.count(b"\n", 0, keep)
            raise
        self.size += done
        return data.count(b"\n")

    def sync(self) -> None:
        os.fsync(self.fd)

    def close(self) -> None:
        if self.fd >= 0:
            try:
                os.fsync(self.fd)
            except OSError:
                pass
            os.close(self.fd)
            self.fd = -1


def write_file_atomically(path: Path, text: str) -> None:
    """Write ``path`` through a temporary file and a rename: a reader sees the old file or
    the whole new one, never a half-written file."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def default_run_folder(now: float | None = None) -> Path:
    """``runs/<YYYYmmdd-HHMMSS>`` in the current directory."""
    return Path("runs") / time.strftime("%Y%m%d-%H%M%S", time.localtime(now))


def create_run_folder(path: str | os.PathLike) -> Path:
    """Create the run folder (and missing parents). Never reuses a folder: an existing
    target is an error, so nothing of an earlier run is overwritten."""
    p = Path(os.path.expanduser(os.fspath(path)))
    if os.path.lexists(p):
        raise RunFolderError(
            f"output_dir '{p}' already exists; the logger never overwrites a run: "
            "pass a new folder (output_dir:=...)"
        )
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.mkdir()
    except FileExistsError as e:
        if os.path.lexists(p):
            raise RunFolderError(
                f"output_dir '{p}' already exists; the logger never overwrites a run"
            ) from e
        raise RunFolderError(
            f"cannot create the run folder '{p}': a path component is a file, not a folder "
            "(choose a writable output_dir)"
        ) from e
    except OSError as e:
        raise RunFolderError(
            f"cannot create the run folder '{p}': {e.strerror or e} (choose a writable output_dir)"
        ) from e
    return p.absolute()


# --- parameters --------------------------------------------------------------------------


def format_value(v: object) -> str:
    """A parameter value as one CSV field: strings as they are, the rest as JSON
    (``true``, ``0.6``, ``[20.0, 20.0, 20.0]``); ``None`` (not set) as ""."""
    if v is None:
        return ""
    if isinstance(v, str):
        return v
    if isinstance(v, tuple):
        v = list(v)
    return json.dumps(v)


class _ParamsDumper(yaml.SafeDumper):
    pass


def _flow_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True)


_ParamsDumper.add_representer(list, _flow_list)
_ParamsDumper.add_representer(tuple, _flow_list)


def params_yaml(
    snapshot: Mapping[str, Mapping[str, object]],
    missing: Sequence[str] = (),
    when: str = "",
) -> str:
    """The parameter snapshot in ROS params-file form, ready for ``--params-file``::

        /crane_controller:
          ros__parameters:
            apdsmc.k_p: 50.0

    ``snapshot`` maps a node's fully qualified name to ``{parameter: value}``. Keys stay
    flat (``apdsmc.k_p``), which rcl's parser accepts. Values the parser cannot read back
    (not set, empty arrays: their type is unknown) are left out and named in a comment.
    """
    lines = ["# Parameter snapshot written by crane_logger" + (f" at {when}" if when else "")]
    body: dict[str, dict[str, dict[str, object]]] = {}
    skipped: list[str] = []
    for node in sorted(snapshot):
        params: dict[str, object] = {}
        for name in sorted(snapshot[node]):
            v = snapshot[node][name]
            if v is None or (isinstance(v, (list, tuple)) and len(v) == 0):
                skipped.append(f"{node}:{name}")
                continue
            params[name] = list(v) if isinstance(v, tuple) else v
        body[node] = {"ros__parameters": params}
    for m in missing:
        lines.append(f"# no answer from node '{m}' (not running, or too slow to answer)")
    if skipped:
        lines.append("# left out (not set, or an empty array): " + ", ".join(skipped))
    text = yaml.dump(body, Dumper=_ParamsDumper, default_flow_style=False, sort_keys=False)
    return "\n".join(lines) + "\n" + (text if body else "{}\n")


class ParamHistory:
    """Known parameter values per node, to give every change its old value."""

    def __init__(self) -> None:
        self.known: dict[str, dict[str, object]] = {}

    def seed(self, node: str, values: Mapping[str, object]) -> None:
        """Values from the snapshot; a value already set by a (newer) event wins."""
        k = self.known.setdefault(node, {})
        for name, v in values.items():
            k.setdefault(name, v)

    def changes(
        self,
        node: str,
        new: Mapping[str, object],
        changed: Mapping[str, object],
        deleted: Iterable[str],
    ) -> list[tuple[str, str, object, object]]:
        """``[(name, change, old, new), ...]`` for one ParameterEvent; updates the known
        values. ``change`` is ``new``, ``changed`` or ``deleted``."""
        k = self.known.setdefault(node, {})
        out: list[tuple[str, str, object, object]] = []
        for kind, items in (("new", new), ("changed", changed)):
            for name, v in items.items():
                out.append((name, kind, k.get(name), v))
                k[name] = v
        for name in deleted:
            out.append((name, "deleted", k.pop(name, None), None))
        return out


EVENTS_COLUMNS = ("time_s", "stamp_s", "node", "name", "change", "old", "new")


def events_rows(time_s: float | None, stamp_s: float, node: str, changes: Iterable[tuple]) -> str:
    """CSV lines of ``events.csv`` (quoted where a value holds a comma or quote)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    t = "" if time_s is None else repr(time_s)
    for name, kind, old, new in changes:
        w.writerow([t, repr(stamp_s), node, name, kind, format_value(old), format_value(new)])
    return buf.getvalue()


# --- the run log -------------------------------------------------------------------------


@dataclass
class _Part:
    layout: Layout
    file: LineFile
    rows: int = 0
    header_written: bool = False
    first_time_s: float | None = None
    last_time_s: float | None = None
    laws: set[str] = field(default_factory=set)


def validate_settings(values: Mapping[str, object]) -> str:
    """Reason a logger setting is unacceptable, or "" (used by the node at start)."""
    for name, lo in (("flush_period", 0.001), ("fsync_period", 0.0), ("duration", 0.0)):
        if name in values:
            v = values[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                return f"{name} must be a finite number of seconds, got {v!r}"
            if v < lo:
                return f"{name} must be >= {lo:g} s, got {v!r}"
    if "snapshot_timeout" in values:
        v = values["snapshot_timeout"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0.0:
            return f"snapshot_timeout must be >= 0 s, got {v!r}"
    return ""


class RunLog:
    """The run folder and everything written into it.

    Hot path (per message, no I/O): :meth:`add_record`, :meth:`add_sample`. From a timer:
    :meth:`flush` (formats and writes the buffered rows as whole lines), :meth:`sync`.
    At the end: :meth:`close` (writes ``summary.json``).

    The first OSError while writing (disk full, file-size limit, I/O error) stops all
    logging: the file is cut back to its last complete line, nothing more is written
    (except ``summary.json`` at the end, if it fits), the error is returned once by
    :meth:`take_notes`, and the rows that follow are counted as not written.
    """

    def __init__(
        self,
        folder: str | os.PathLike,
        header: Sequence[str],
        law_names: Mapping[int, str],
        duration_s: float = 0.0,
    ) -> None:
        self.folder = create_run_folder(folder)
        self.header = tuple(header)
        for need in ("stamp_s", "seq", "law_id"):
            if need not in self.header:
                raise ValueError(f"the controller_state header has no {need!r}")
        self.law_names = dict(law_names)
        self.duration_s = float(duration_s)
        self.wall_start = time.time()
        try:
            self.events = LineFile(self.folder / "events.csv")
            self.events.write(",".join(EVENTS_COLUMNS) + "\n")
            self._first_file = LineFile(self.folder / "log.csv")
        except OSError as e:
            self._abandon_folder()
            raise RunFolderError(
                f"cannot write in the run folder '{self.folder}': {e.strerror or e}"
            ) from e
        self.seq = SeqTracker()
        self.matcher = SampleMatcher()
        self.parts: list[_Part] = []
        self._part: _Part | None = None
        self._labels: tuple[str, ...] | None = None
        self._pending: list[tuple] = []
        self._t0: float | None = None
        self._last_t = -math.inf
        self.records_received = 0
        self.malformed = 0
        self.malformed_reason = ""
        self.bad_samples = 0
        self.non_monotonic = 0
        self.records_after_duration = 0
        self.rows_not_written = 0
        self.parameter_events = 0
        self.disk_error: str | None = None
        self.finished = False
        self.closed = False
        self.snapshot_nodes: list[str] = []
        self.snapshot_missing: list[str] = []
        self._notes: list[tuple[str, str]] = []

    def _abandon_folder(self) -> None:
        """Remove what this run created when the start fails (only our own files)."""
        for name in ("events.csv", "log.csv"):
            try:
                (self.folder / name).unlink()
            except OSError:
                pass
        try:
            self.folder.rmdir()
        except OSError:
            pass

    # -- hot path --

    def add_sample(self, stamp: float) -> None:
        """One plant sample (its stamp [s])."""
        self.matcher.add_sample(stamp)

    def bad_sample(self) -> None:
        self.bad_samples += 1

    def reject(self, reason: str) -> None:
        """A controller_state message that cannot be decoded."""
        self.records_received += 1
        self._malformed(reason)

    def _malformed(self, reason: str) -> None:
        self.malformed += 1
        if not self.malformed_reason:
            self.malformed_reason = reason
            self._notes.append(("warn", f"malformed controller_state record: {reason}"))

    def add_record(self, labels: tuple[str, ...], values: tuple[float, ...]) -> None:
        """One controller_state record: its labels and values, as decoded."""
        self.records_received += 1
        if labels is not self._labels:
            if labels != self._labels and not self._switch_layout(labels):
                return
            self._labels = labels
        layout = self._part.layout  # type: ignore[union-attr]
        if len(values) != layout.n_values:
            self._malformed(f"{len(labels)} labels but {len(values)} values")
            return
        stamp = values[layout.stamp_index]
        seq = values[layout.seq_index]
        if not (math.isfinite(stamp) and math.isfinite(seq) and seq == int(seq)):
            self._malformed(f"non-finite stamp_s or non-integer seq ({stamp!r}, {seq!r})")
            return
        if self._t0 is None:
            self._t0 = stamp
        t = round(stamp - self._t0, 6)
        self.seq.see(int(seq), t)
        if self.finished:
            self.records_after_duration += 1
            return
        if t <= self._last_t:
            self.non_monotonic += 1
            return
        if self.duration_s and t >= self.duration_s:
            self.finished = True
            self.records_after_duration += 1
            return
        self._last_t = t
        self.matcher.add_record(stamp)
        law = values[layout.law_index]
        name = self.law_names.get(law)  # type: ignore[call-overload]
        if name is None:
            name = f"law_{law:g}"
        part = self._part
        if name not in part.laws:  # type: ignore[union-attr]
            part.laws.add(name)  # type: ignore[union-attr]
        self._pending.append(layout.row(t, values, name))

    def _switch_layout(self, labels: tuple[str, ...]) -> bool:
        try:
            layout = Layout(labels, self.header)
        except ValueError as e:
            self._malformed(str(e))
            return False
        self.flush()
        if self.disk_error is not None:
            # Keep counting on a layout of its own; nothing is written any more.
            self._part = _Part(layout, self._part.file if self._part else self._first_file)
            return True
        if self._part is None:
            f = self._first_file
        else:
            name = f"log.part{len(self.parts) + 1}.csv"
            try:
                f = LineFile(self.folder / name)
            except OSError as e:
                self._disk_failed(e, name)
                self._part = _Part(layout, self._part.file)
                return True
            self._notes.append(
                ("info", f"record labels changed: rows continue in {name} ({len(labels)} entries)")
            )
        self._part = _Part(layout, f)
        self.parts.append(self._part)
        return True

    # -- timer --

    def flush(self) -> int:
        """Write the buffered rows as whole lines; returns the rows written."""
        rows = self._pending
        part = self._part
        if not rows or part is None:
            return 0
        self._pending = []
        if self.disk_error is not None:
            self.rows_not_written += len(rows)
            return 0
        text = format_rows(part.layout, rows)
        header = 0
        if not part.header_written:
            text = part.layout.header_line + text
            header = 1
        try:
            n = part.file.write(text) - header
        except OSError as e:
            kept = part.file.lines_kept
            if header and kept:
                part.header_written = True
                kept -= 1
            written = max(0, kept)
            self._count_rows(part, rows[:written])
            self.rows_not_written += len(rows) - written
            self._disk_failed(e, part.file.path.name)
            return written
        part.header_written = True
        self._count_rows(part, rows)
        return n

    @staticmethod
    def _count_rows(part: _Part, rows: list[tuple]) -> None:
        if not rows:
            return
        if part.first_time_s is None:
            part.first_time_s = rows[0][0]
        part.last_time_s = rows[-1][0]
        part.rows += len(rows)

    def sync(self) -> None:
        """fsync the log (a power cut then loses at most what came since)."""
        if self.disk_error is None and self._part is not None:
            try:
                self._part.file.sync()
            except OSError as e:
                self._disk_failed(e, self._part.file.path.name)

    def _disk_failed(self, e: OSError, name: str) -> None:
        if self.disk_error is not None:
            return
        self.disk_error = f"writing {self.folder / name} failed: {e.strerror or e}"
        self._notes.append(
            ("error", f"{self.disk_error}; logging stopped (files end on their last full line)")
        )

    def take_notes(self) -> list[tuple[str, str]]:
        """``[(level, message), ...]`` to report since the last call: the disk error (once),
        lost records, a malformed record (first one), a new part file, records that came
        before the first plant sample."""
        notes = self._notes
        self._notes = []
        for source in (self.seq, self.matcher):
            if source.new_notes:
                notes += [("warn", m) for m in source.new_notes]
                source.new_notes = []
        return notes

    # -- parameters --

    def last_time_s(self) -> float | None:
        """time_s of the newest accepted row, or None before the first one."""
        return None if self._last_t == -math.inf else self._last_t

    def add_parameter_event(
        self, stamp_s: float, node: str, changes: list[tuple[str, str, object, object]]
    ) -> None:
        """Append one ParameterEvent's changes to events.csv (written at once)."""
        if not changes:
            return
        self.parameter_events += len(changes)
        if self.disk_error is not None:
            return
        try:
            self.events.write(events_rows(self.last_time_s(), stamp_s, node, changes))
        except OSError as e:
            self._disk_failed(e, "events.csv")

    def write_snapshot(self, text: str) -> None:
        if self.disk_error is not None:
            return
        try:
            write_file_atomically(self.folder / "params.yaml", text)
        except OSError as e:
            self._disk_failed(e, "params.yaml")

    # -- end --

    @property
    def rows_written(self) -> int:
        return sum(p.rows for p in self.parts)

    def close(self, interrupted: bool, stop_reason: str = "") -> dict[str, object]:
        """Flush, close the files, write ``summary.json``; returns the summary.

        With no record at all, ``log.csv`` still gets the header of the common columns,
        so it reads as an empty table.
        """
        if self.closed:
            return self.summary(interrupted, stop_reason)
        self.closed = True
        self.flush()
        if not self.parts and self.disk_error is None:
            cols = ["time_s"] + [x for x in self.header if x != "law_id"] + ["law"]
            try:
                self._first_file.write(",".join(cols) + "\n")
            except OSError as e:
                self._disk_failed(e, "log.csv")
        files = {self._first_file, self.events} | {p.file for p in self.parts}
        for f in files:
            f.close()
        self.matcher.finish()
        summary = self.summary(interrupted, stop_reason)
        try:
            write_file_atomically(
                self.folder / "summary.json", json.dumps(summary, indent=2) + "\n"
            )
        except OSError as e:
            summary["summary_error"] = f"writing summary.json failed: {e.strerror or e}"
        return summary

    def summary(self, interrupted: bool, stop_reason: str = "") -> dict[str, object]:
        parts = [
            {
                "file": p.file.path.name,
                "rows": p.rows,
                "first_time_s": p.first_time_s,
                "last_time_s": p.last_time_s,
                "laws": sorted(p.laws),
                "columns": list(p.layout.columns),
            }
            for p in self.parts
        ]
        s: dict[str, object] = {
            "output_dir": str(self.folder),
            "interrupted": bool(interrupted),
            "stop_reason": stop_reason,
            "rows_written": self.rows_written,
            "records_received": self.records_received,
            "lost_records": self.seq.lost,
            "gaps": self.seq.gaps,
            "gap_list": list(self.seq.listed),
            "seq_resets": self.seq.resets,
            "first_seq": self.seq.first,
            "last_seq": self.seq.last,
            "non_monotonic_dropped": self.non_monotonic,
            "malformed_records": self.malformed,
            "malformed_reason": self.malformed_reason,
            "records_after_duration": self.records_after_duration,
            **self.matcher.counts(),
            "plant_log_complete": self.matcher.records_without_sample == 0,
            "plant_log_note": self.matcher.plant_log_note(),
            "bad_plant_samples": self.bad_samples,
            "parameter_changes": self.parameter_events,
            "disk_error": self.disk_error,
            "rows_not_written": self.rows_not_written + len(self._pending),
            "first_stamp_s": self._t0,
            "last_time_s": self.last_time_s(),
            "duration_s": self.duration_s,
            "wall_start": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(self.wall_start)),
            "wall_seconds": round(time.time() - self.wall_start, 3),
            "parts": parts,
            "params_snapshot": {"nodes": self.snapshot_nodes, "missing": self.snapshot_missing},
        }
        return s
