"""sensor_msgs/JointState as plain-CDR bytes, read and written without rclpy's messages.

Pure Python (``struct``), like the record codec. At 1 kHz rclpy's message objects cost more
than the work around them: turning a JointState into Python objects on ``take`` and back
into CDR on ``publish`` is most of what the controller and the simulator do per step beyond
the middleware (docs/performance.md, "Raw joint_states"). So the controller subscribes with
``raw=True`` and reads the bytes with :class:`JointStateReader`, and the simulator publishes
the bytes of :class:`JointStateBytes`; any other node keeps using the typed message, and the
wire form is the same.

Layout after the 4-byte encapsulation header (alignment counted from the byte after it):
``int32 sec``, ``uint32 nanosec``, ``string frame_id``; ``sequence<string> name``;
``sequence<double> position``, ``velocity``, ``effort`` (a uint32 count, then the doubles
aligned to 8; no padding when there are none). A string is a uint32 length that counts its
NUL, the bytes, the NUL. rclpy's ``serialize_message`` may return a few bytes more than the
message (uninitialised, like its padding); they are not read.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from crane_msgs_py.cdr import CDR_LE, HEADER_LEN, aligned, endian

_HEADER_LE = struct.Struct("<iII")  # sec, nanosec, frame_id length


class JointStateReader:
    """Reads serialised JointState messages: ``read(buf)`` returns
    ``(sec, nanosec, names, position, velocity, effort)`` (the arrays as tuples).

    Either byte order. Raises ValueError, with the reason, for bytes that are not a
    JointState (truncated, a count beyond the message, a string without its NUL). The names
    are decoded once: while the bytes of the name list equal the previous message's, the
    same tuple is returned, so a caller can compare name lists by identity first.

    A stream keeps one layout (same length, frame, names and counts), so after each full
    read the layout is kept as one ``struct`` (:class:`_Layout`); a message whose every
    byte outside the stamp and the values equals the kept layout's is read with that one
    call, any other by the full read.
    """

    def __init__(self) -> None:
        self._names_raw = b""
        self._names: tuple[str, ...] = ()
        self._doubles: dict[tuple[str, int], struct.Struct] = {}
        self._layout: _Layout | None = None

    def read(
        self, buf: bytes
    ) -> tuple[int, int, tuple[str, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        lay = self._layout
        if lay is not None and len(buf) == lay.size and buf[:HEADER_LEN] == lay.head:
            v = lay.struct.unpack_from(buf, HEADER_LEN)
            if (v[2], v[lay.fixed[1]], v[lay.fixed[2]]) == lay.fixed_bytes:
                (p0, p1), (v0, v1), (e0, e1) = lay.arrays
                return v[0], v[1], self._names, v[p0:p1], v[v0:v1], v[e0:e1]
        self._layout = None  # (a failed full read may have changed the names)
        got, runs = self._read_full(buf)
        self._layout = _Layout(buf, runs)
        return got

    def _read_full(self, buf: bytes):
        """The field-by-field read: the message and where its value runs are, as
        ``(count, start)`` per array."""
        e = endian(buf)
        size = len(buf)
        try:
            if e == "<":
                sec, nanosec, n = _HEADER_LE.unpack_from(buf, HEADER_LEN)
            else:
                sec, nanosec, n = struct.unpack_from(">iII", buf, HEADER_LEN)
            pos = HEADER_LEN + 12 + n
            if n == 0 or pos > size or buf[pos - 1] != 0:
                raise ValueError("frame_id is not a NUL-terminated string")
            u32 = struct.Struct(e + "I").unpack_from
            pos = aligned(pos, 4)
            (count,) = u32(buf, pos)
            start = pos
            pos += 4
            if 4 * count > size - pos:
                raise ValueError(f"{count} joint names in a {size}-byte message")
            names_at = pos
            for _ in range(count):
                (n,) = u32(buf, pos)
                end = pos + 4 + n
                if n == 0 or end > size or buf[end - 1] != 0:
                    raise ValueError("a joint name is not a NUL-terminated string")
                pos = aligned(end, 4)
            raw = buf[start:pos]
            if raw != self._names_raw:
                self._names = self._decode_names(buf, names_at, count, u32)
                self._names_raw = raw
            arrays = []
            runs = []
            for _ in range(3):
                pos = aligned(pos, 4)
                (count,) = u32(buf, pos)
                if not count:  # no values, no padding to them
                    arrays.append(())
                    pos += 4
                    runs.append((0, pos))
                    continue
                pos = aligned(pos + 4, 8)
                if 8 * count > size - pos:
                    raise ValueError(f"an array of {count} values in a {size}-byte message")
                st = self._doubles.get((e, count))
                if st is None:
                    st = self._doubles.setdefault((e, count), struct.Struct(f"{e}{count}d"))
                arrays.append(st.unpack_from(buf, pos))
                runs.append((count, pos))
                pos += 8 * count
        except struct.error as err:
            raise ValueError(f"truncated JointState: {err}") from err
        return (sec, nanosec, self._names, arrays[0], arrays[1], arrays[2]), runs

    @staticmethod
    def _decode_names(buf: bytes, pos: int, count: int, u32) -> tuple[str, ...]:
        names = []
        for _ in range(count):
            (n,) = u32(buf, pos)
            names.append(buf[pos + 4 : pos + 3 + n].decode("utf-8", "replace"))
            pos = aligned(pos + 4 + n, 4)
        return tuple(names)


class _Layout:
    """One JointState layout, learnt from a message read in full: the ``struct`` of the
    whole message after the header: the stamp, then before each of the three value runs
    the bytes up to it (the frame, the names and the first count; each other count, with
    its padding)."""

    __slots__ = ("arrays", "fixed", "fixed_bytes", "head", "size", "struct")

    def __init__(self, buf: bytes, runs: list[tuple[int, int]]) -> None:
        e = endian(buf)
        self.size = len(buf)
        self.head = buf[:HEADER_LEN]
        fmt = [e, "iI"]
        fixed_at = []  # index of each byte field in the unpacked tuple
        fixed = []
        arrays = []
        at, index = HEADER_LEN + 8, 2
        for count, start in runs:  # a byte field up to each run, then the run's doubles
            fmt.append(f"{start - at}s")
            fixed_at.append(index)
            fixed.append(buf[at:start])
            index += 1
            fmt.append(f"{count}d")
            arrays.append((index, index + count))
            index += count
            at = start + 8 * count
        self.struct = struct.Struct("".join(fmt))
        self.fixed = tuple(fixed_at)
        self.fixed_bytes = tuple(fixed)
        self.arrays = tuple(arrays)


class JointStateBytes:
    """The bytes of a JointState with fixed joint names, little-endian plain CDR, laid out
    once: each :meth:`write` packs only the stamp and the values (one ``struct`` call), for
    ``publish`` as they are.

    ``write(sec, nanosec, position, velocity, effort)`` takes one value per name in each
    array (``effort`` may be empty). Raises ValueError for another number of values.
    """

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        self.names = tuple(names)
        self._frame = self._string(frame_id, HEADER_LEN + 8)
        self._layouts: dict[int, tuple[struct.Struct, list[bytes]]] = {}

    @staticmethod
    def _string(text: str, pos: int) -> bytes:
        raw = text.encode("utf-8") + b"\x00"
        out = struct.pack("<I", len(raw)) + raw
        return out + bytes(aligned(pos + len(out), 4) - pos - len(out))

    def _layout(self, n_effort: int) -> tuple[struct.Struct, list[bytes]]:
        """The Struct of a whole message after the header and its fixed byte fields (the
        frame, the names, each array's count and padding); the stamp and the doubles are
        the other fields."""
        got = self._layouts.get(n_effort)
        if got is not None:
            return got
        n = len(self.names)
        fmt = ["<iI", f"{len(self._frame)}s"]
        fixed = [self._frame]
        pos = HEADER_LEN + 8 + len(self._frame)
        names = struct.pack("<I", n)
        for name in self.names:
            names += self._string(name, pos + len(names))
        fmt.append(f"{len(names)}s")
        fixed.append(names)
        pos += len(names)
        for count in (n, n, n_effort):
            head = struct.pack("<I", count)
            pos = aligned(pos, 4) + 4
            pad = aligned(pos, 8) - pos if count else 0  # no values: no padding to them
            head += bytes(pad)
            pos += pad
            fmt.append(f"{len(head)}s{count}d")
            fixed.append(head)
            pos += 8 * count
        got = struct.Struct("".join(fmt)), fixed
        self._layouts[n_effort] = got
        return got

    def write(
        self,
        sec: int,
        nanosec: int,
        position: Sequence[float],
        velocity: Sequence[float],
        effort: Sequence[float] = (),
    ) -> bytes:
        n = len(self.names)
        if len(position) != n or len(velocity) != n or len(effort) not in (0, n):
            raise ValueError(
                f"{n} joints but {len(position)} positions, {len(velocity)} velocities, "
                f"{len(effort)} efforts"
            )
        st, (frame, names, hp, hv, he) = self._layout(len(effort))
        return CDR_LE + st.pack(
            sec, nanosec, frame, names, hp, *position, hv, *velocity, he, *effort
        )
