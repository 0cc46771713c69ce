"""The two ends of a testbed link: frames found in bytes, checked, numbered.

:class:`Receiver` turns serial bytes (:class:`StreamDecoder` finds the frames whatever the
chunking, resynchronising on garbage) or UDP datagrams (:func:`decode_datagram`, one frame
each) into messages; what it returns has passed the CRC, the version, the type/length
check, the payload's own checks (:func:`crane_sim.testbed_protocol.decode_payload`) and the
sequence check (:class:`SequenceTracker`), and nothing else ever leaves it; every rejected
frame is counted in :class:`LinkCounters`. :class:`Sender` numbers and encodes what one end
sends. Pure (no rclpy, no I/O): the driver node and ``crane_sim.fake_testbed`` move the
bytes. The format is :mod:`crane_sim.testbed_protocol`'s.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

from crane_sim.testbed_protocol import (
    CRC_SIZE,
    CRC_STRUCT,
    HEADER,
    HEADER_SIZE,
    MAX_PAYLOAD,
    OVERHEAD,
    PAYLOAD_SIZE,
    PROTOCOL_VERSION,
    REORDER_WINDOW,
    SEQ_MODULO,
    SYNC,
    Frame,
    Message,
    crc16,
    decode_payload,
    encode,
)


@dataclass(slots=True)
class LinkCounters:
    """What a receiver threw away, and why. Every rejected frame lands in exactly one
    of the frame counters; ``garbage_bytes`` counts bytes skipped while resynchronising.

    ``bad_checksum`` also counts false sync candidates inside a corrupt frame that a
    stream decoder tries on its way to the next real frame (a CRC mismatch is all
    that distinguishes them), so it can exceed the number of corrupt frames on serial.
    """

    frames_ok: int = 0  # passed every check and were delivered
    bad_checksum: int = 0  # CRC mismatch
    bad_header: int = 0  # sync found, but an impossible length (see _header_ok)
    bad_version: int = 0  # valid CRC, unknown protocol version
    unknown_type: int = 0  # valid CRC, type this end does not accept
    invalid_payload: int = 0  # valid frame, value check failed (non-finite force, ARM magic)
    garbage_bytes: int = 0  # bytes skipped looking for sync
    dropped: int = 0  # sequence numbers skipped (frames lost on the way)
    out_of_order: int = 0  # late or duplicate frames (discarded)
    seq_restarts: int = 0  # sender restarted its sequence (followed from its 2nd frame)

    @property
    def rejected(self) -> int:
        """Frames that arrived but were not delivered."""
        return (
            self.bad_checksum
            + self.bad_header
            + self.bad_version
            + self.unknown_type
            + self.invalid_payload
            + self.out_of_order
        )

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


_KNOWN_SIZES = {int(t): n for t, n in PAYLOAD_SIZE.items()}


def _header_ok(version: int, msg_type: int, length: int) -> bool:
    """Checks before the CRC, on the header alone: a length over MAX_PAYLOAD, or a
    version-1 header whose length is not its type's, cannot start a frame. Rejecting it
    at once (instead of waiting for ``length`` bytes and failing the CRC) means a
    corrupt length byte never delays the frames behind it."""
    if length > MAX_PAYLOAD:
        return False
    if version == PROTOCOL_VERSION:
        expected = _KNOWN_SIZES.get(msg_type)
        return expected is None or expected == length
    return True


def _check_frame(version: int, msg_type: int, accept: frozenset[int], c: LinkCounters) -> bool:
    """Checks after the CRC passed: the version, and a type this end accepts."""
    if version != PROTOCOL_VERSION:
        c.bad_version += 1
        return False
    if msg_type not in accept:
        c.unknown_type += 1
        return False
    return True


def decode_datagram(
    data: bytes, accept: frozenset[int], counters: LinkCounters | None = None
) -> Frame | None:
    """Decode one UDP datagram, which must hold exactly one frame and nothing else.

    Returns None (and counts why in ``counters``) for anything else.
    """
    c = counters if counters is not None else LinkCounters()
    n = len(data)
    if n < OVERHEAD or data[:2] != SYNC:
        c.bad_header += 1
        return None
    _, version, msg_type, seq, length = HEADER.unpack_from(data)
    if n != OVERHEAD + length or not _header_ok(version, msg_type, length):
        c.bad_header += 1
        return None
    end = HEADER_SIZE + length
    if crc16(memoryview(data)[2:end]) != CRC_STRUCT.unpack_from(data, end)[0]:
        c.bad_checksum += 1
        return None
    if not _check_frame(version, msg_type, accept, c):
        return None
    return Frame(msg_type, seq, bytes(data[HEADER_SIZE:end]))


class StreamDecoder:
    """Finds frames in a byte stream (serial), whatever the chunking.

    Resynchronisation: bytes before a sync pattern are skipped (``garbage_bytes``). An
    impossible header (see :func:`_header_ok`) or a frame whose CRC fails costs only its
    first byte: the search restarts one byte later, so a corrupt frame can never swallow
    the good frame that follows it.
    """

    def __init__(self, accept: frozenset[int], counters: LinkCounters | None = None) -> None:
        self.accept = accept
        self.counters = counters if counters is not None else LinkCounters()
        self._buf = bytearray()

    @property
    def buffered(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[Frame]:
        """Add received bytes; return the complete, checked frames now available."""
        buf = self._buf
        buf += data
        c = self.counters
        out: list[Frame] = []
        while True:
            i = buf.find(SYNC)
            if i < 0:
                # Keep a trailing first sync byte: its partner may be in the next chunk.
                keep = 1 if buf and buf[-1] == SYNC[0] else 0
                c.garbage_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                return out
            if i:
                c.garbage_bytes += i
                del buf[:i]
            if len(buf) < HEADER_SIZE:
                return out
            _, version, msg_type, seq, length = HEADER.unpack_from(buf)
            if not _header_ok(version, msg_type, length):
                c.bad_header += 1
                c.garbage_bytes += 1
                del buf[0]
                continue
            end = HEADER_SIZE + length
            if len(buf) < end + CRC_SIZE:
                return out
            if crc16(memoryview(buf)[2:end]) != CRC_STRUCT.unpack_from(buf, end)[0]:
                c.bad_checksum += 1
                c.garbage_bytes += 1
                del buf[0]
                continue
            payload = bytes(buf[HEADER_SIZE:end])
            del buf[: end + CRC_SIZE]
            if _check_frame(version, msg_type, self.accept, c):
                out.append(Frame(msg_type, seq, payload))


class SequenceTracker:
    """Checks one sender's sequence numbers (u16, wrapping).

    ``check(seq)`` returns True for a frame to use: the first frame, the next number, or
    a jump ahead (the numbers skipped are counted as ``dropped``). A frame up to
    :data:`REORDER_WINDOW` behind (a duplicate or a late datagram) returns False and is
    counted ``out_of_order``: a receiver must never go back to an older sample. A frame
    further behind may be a restart of the sender, or an old datagram replayed on a noisy
    link: it is discarded too (``out_of_order``) and only remembered; the sender counts as
    restarted (``seq_restarts``), and is followed, when the next frame continues it (its
    number + 1). So a rebooted board loses its first frame, and a single replayed frame,
    however old, never moves the receiver back (it reset the driver's clock mapping and
    velocity filters, and an old DISARM or ARM was obeyed, before this rule).
    """

    def __init__(self, counters: LinkCounters | None = None) -> None:
        self.counters = counters if counters is not None else LinkCounters()
        self.last: int | None = None
        self._restart_at: int | None = None  # a far-behind number waiting for its successor

    def check(self, seq: int) -> bool:
        c = self.counters
        candidate, self._restart_at = self._restart_at, None
        if self.last is None:
            self.last = seq
            return True
        if candidate is not None and seq == (candidate + 1) % SEQ_MODULO:
            c.seq_restarts += 1
            self.last = seq
            return True
        ahead = (seq - self.last) % SEQ_MODULO
        if 0 < ahead < SEQ_MODULO // 2:
            c.dropped += ahead - 1
            self.last = seq
            return True
        behind = SEQ_MODULO - ahead if ahead else 0
        c.out_of_order += 1
        if behind > REORDER_WINDOW:
            self._restart_at = seq
        return False

    def reset(self) -> None:
        self.last = None
        self._restart_at = None


class Received(NamedTuple):
    """A message that passed every check, with the frame's sequence number."""

    seq: int
    msg: Message


class Receiver:
    """One end of a link: frames in (stream bytes or datagrams), checked messages out.

    Parameters
    ----------
    accept : frozenset of int
        Message types this end takes (:data:`DEVICE_TO_HOST` on the host,
        :data:`HOST_TO_DEVICE` on the board).
    stream : bool
        True for a byte stream (serial, pty), False for datagrams (UDP).
    """

    def __init__(self, accept: frozenset[int], stream: bool) -> None:
        self.counters = LinkCounters()
        self.stream = stream
        self.accept = accept
        self._decoder = StreamDecoder(accept, self.counters) if stream else None
        self.sequence = SequenceTracker(self.counters)
        self.last_reason = ""

    def feed(self, data: bytes) -> list[Received]:
        """Bytes from the stream, or one whole datagram."""
        if self._decoder is not None:
            frames = self._decoder.feed(data)
        else:
            f = decode_datagram(data, self.accept, self.counters)
            frames = [f] if f is not None else []
        out: list[Received] = []
        c = self.counters
        for f in frames:
            msg, reason = decode_payload(f)
            if msg is None:
                c.invalid_payload += 1
                self.last_reason = reason
                continue
            if not self.sequence.check(f.seq):
                continue
            c.frames_ok += 1
            out.append(Received(f.seq, msg))
        return out


class Sender:
    """Numbers and encodes the frames one end sends (one counter for all types)."""

    def __init__(self, first_seq: int = 0) -> None:
        self.seq = first_seq % SEQ_MODULO
        self.frames = 0

    def frame(self, msg: Message) -> tuple[int, bytes]:
        """(seq used, encoded frame); the counter moves on."""
        seq = self.seq
        data = encode(msg, seq)
        self.seq = (seq + 1) % SEQ_MODULO
        self.frames += 1
        return seq, data
