"""Wire protocol between the hardware driver and the testbed's motion board.

Pure Python (``struct``, ``binascii``; no rclpy, no I/O), shared by the driver node
(``crane_control.driver_node``, the host) and the device emulator
(``crane_sim.fake_testbed``, the device), so both ends encode and decode with the same
code. It lives in ``crane_sim`` because the dependencies run one way,
``crane_control -> crane_sim -> crane_msgs_py``. The byte-by-byte specification is
``docs/testbed-protocol.md``; this module implements it.

Frame (little-endian, no padding)::

    offset size field
    0      2    sync       0xA5 0x5A
    2      1    version    PROTOCOL_VERSION (1)
    3      1    type       MsgType
    4      2    seq        u16, +1 per frame the sender sends (all types), wraps
    6      1    length     payload bytes, <= MAX_PAYLOAD
    7      n    payload    per type, see the message classes
    7+n    2    crc        CRC-16/CCITT-FALSE over bytes 2 .. 7+n-1 (version .. payload)

The same frames travel over a serial byte stream (:class:`StreamDecoder` finds them,
resynchronising on garbage) and over UDP, one frame per datagram
(:func:`decode_datagram`). :class:`Receiver` adds payload decoding and sequence
checking on top of either: what it returns has passed the CRC, the version, the
type/length check, the payload's own checks and the sequence check, and nothing else
ever leaves it.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import asdict, dataclass
from enum import IntEnum, IntFlag
from typing import NamedTuple

PROTOCOL_VERSION = 1
SYNC = b"\xa5\x5a"
HEADER = struct.Struct("<2sBBHB")  # sync, version, type, seq, length
HEADER_SIZE = HEADER.size  # 7
CRC_SIZE = 2
OVERHEAD = HEADER_SIZE + CRC_SIZE  # 9 bytes around every payload
MAX_PAYLOAD = 64
"""Longest payload any version-1 message has, with room to grow [bytes]. A header that
claims more is rejected at once, so a corrupt length never stalls the stream decoder."""

SEQ_MODULO = 1 << 16
REORDER_WINDOW = 64
"""A frame at most this many sequence numbers behind the last accepted one is a late
duplicate or a reordered datagram and is dropped; one further behind means the sender
restarted its counter (a rebooted board) and the receiver follows it."""

ARM_MAGIC = 0x4D524141
"""Payload of ARM (bytes ``AARM``): arming is the one message that enables force, so it
carries 32 bits on top of the CRC that a corrupted frame would also have to match."""


class MsgType(IntEnum):
    """Message types. The high bit gives the direction: 0 device -> host, 1 host -> device."""

    STATE = 0x01
    MOTOR_COMMAND = 0x81
    ARM = 0x82
    DISARM = 0x83
    HEARTBEAT = 0x84


class Status(IntFlag):
    """Status bits of :class:`DeviceState` (u16; bits 6-15 are reserved and sent as 0)."""

    LIMIT_LEFT = 1 << 0  # end switch at the x-min end of the rail is pressed
    LIMIT_RIGHT = 1 << 1  # end switch at the x-max end
    ESTOP = 1 << 2  # the emergency-stop button (hardware circuit) is pressed
    AMP_FAULT = 1 << 3  # the motor amplifier reports a fault
    ARMED = 1 << 4  # the board applies MOTOR_COMMAND forces (else it applies 0 N)
    HOST_TIMEOUT = 1 << 5  # the board's link watchdog disarmed it (cleared by ARM)


STATUS_STOP_BITS = Status.LIMIT_LEFT | Status.LIMIT_RIGHT | Status.ESTOP | Status.AMP_FAULT
"""Conditions under which the board refuses to arm and disarms itself."""


# --- messages ---------------------------------------------------------------------------


class DeviceState(NamedTuple):
    """STATE, device -> host at 1 kHz. Payload ``<IiifHH``, 16 + 4 = 20 bytes.

    Attributes
    ----------
    time_us : int
        Board clock at the sample [µs], u32, wraps after 2^32 µs (71.6 min).
    trolley_counts : int
        Trolley encoder [counts], i32.
    swing_counts : int
        Swing-angle encoder [counts], i32.
    applied_force : float
        Force the board applied over the period that ended at this sample, in the wire
        unit of MOTOR_COMMAND [N], f32, finite.
    applied_cmd_seq : int
        ``seq`` of the MOTOR_COMMAND frame that force came from (0 before the first).
    status : int
        :class:`Status` bits.
    """

    time_us: int
    trolley_counts: int
    swing_counts: int
    applied_force: float
    applied_cmd_seq: int
    status: int


class MotorCommand(NamedTuple):
    """MOTOR_COMMAND, host -> device. Payload ``<f``: trolley force [N], f32."""

    force: float


@dataclass(frozen=True, slots=True)
class Arm:
    """ARM, host -> device. Payload ``<I`` = :data:`ARM_MAGIC`."""


@dataclass(frozen=True, slots=True)
class Disarm:
    """DISARM, host -> device. Empty payload."""


class Heartbeat(NamedTuple):
    """HEARTBEAT, host -> device. Payload ``<I``: host clock [ms], wraps (informational;
    any valid host frame feeds the board's link watchdog)."""

    host_time_ms: int


Message = DeviceState | MotorCommand | Arm | Disarm | Heartbeat

_STATE = struct.Struct("<IiifHH")
_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_CRC = struct.Struct("<H")

PAYLOAD_SIZE = {
    MsgType.STATE: _STATE.size,
    MsgType.MOTOR_COMMAND: _F32.size,
    MsgType.ARM: _U32.size,
    MsgType.DISARM: 0,
    MsgType.HEARTBEAT: _U32.size,
}
FRAME_SIZE = {t: OVERHEAD + n for t, n in PAYLOAD_SIZE.items()}
"""Whole frame per type [bytes]: STATE 29, MOTOR_COMMAND 13, ARM 13, DISARM 9, HEARTBEAT 13."""


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor
    (check value of ``b"123456789"``: 0x29B1). ``binascii.crc_hqx`` computes it in C."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode_frame(msg_type: int, seq: int, payload: bytes = b"") -> bytes:
    """One frame: header, payload, CRC. Raises ValueError for an impossible frame."""
    if not 0 <= msg_type <= 0xFF:
        raise ValueError(f"message type must fit in a byte, got {msg_type}")
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds MAX_PAYLOAD={MAX_PAYLOAD}")
    head = HEADER.pack(SYNC, PROTOCOL_VERSION, msg_type, seq % SEQ_MODULO, len(payload))
    body = head[2:] + payload
    return head[:2] + body + _CRC.pack(crc16(body))


def encode(msg: Message, seq: int) -> bytes:
    """Encode one message as a frame with sequence number ``seq`` (taken modulo 2^16).

    Raises ValueError for a value the wire cannot carry (out-of-range integer, a state
    with a non-finite force); a MOTOR_COMMAND with a non-finite force is encodable on
    purpose, so the board's rejection of it can be tested.
    """
    if isinstance(msg, DeviceState):
        if not math.isfinite(msg.applied_force):
            raise ValueError(f"applied_force must be finite, got {msg.applied_force!r}")
        try:
            payload = _STATE.pack(
                msg.time_us % (1 << 32),
                msg.trolley_counts,
                msg.swing_counts,
                msg.applied_force,
                msg.applied_cmd_seq % SEQ_MODULO,
                msg.status,
            )
        except struct.error as e:
            raise ValueError(f"state does not fit the wire format: {e}") from e
        return encode_frame(MsgType.STATE, seq, payload)
    if isinstance(msg, MotorCommand):
        return encode_frame(MsgType.MOTOR_COMMAND, seq, _F32.pack(msg.force))
    if isinstance(msg, Arm):
        return encode_frame(MsgType.ARM, seq, _U32.pack(ARM_MAGIC))
    if isinstance(msg, Disarm):
        return encode_frame(MsgType.DISARM, seq)
    if isinstance(msg, Heartbeat):
        return encode_frame(MsgType.HEARTBEAT, seq, _U32.pack(msg.host_time_ms % (1 << 32)))
    raise TypeError(f"not a protocol message: {msg!r}")


# --- decoding ---------------------------------------------------------------------------


class Frame(NamedTuple):
    """A frame whose CRC, version and type/length have been checked."""

    msg_type: int
    seq: int
    payload: bytes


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
    seq_restarts: int = 0  # sender restarted its sequence (followed)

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


DEVICE_TO_HOST = frozenset({MsgType.STATE})
HOST_TO_DEVICE = frozenset({MsgType.MOTOR_COMMAND, MsgType.ARM, MsgType.DISARM, MsgType.HEARTBEAT})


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
    if crc16(memoryview(data)[2:end]) != _CRC.unpack_from(data, end)[0]:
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
            if crc16(memoryview(buf)[2:end]) != _CRC.unpack_from(buf, end)[0]:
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
    further behind is taken as a restart of the sender (``seq_restarts``) and followed.
    """

    def __init__(self, counters: LinkCounters | None = None) -> None:
        self.counters = counters if counters is not None else LinkCounters()
        self.last: int | None = None

    def check(self, seq: int) -> bool:
        c = self.counters
        if self.last is None:
            self.last = seq
            return True
        ahead = (seq - self.last) % SEQ_MODULO
        if 0 < ahead < SEQ_MODULO // 2:
            c.dropped += ahead - 1
            self.last = seq
            return True
        behind = SEQ_MODULO - ahead if ahead else 0
        if behind <= REORDER_WINDOW:
            c.out_of_order += 1
            return False
        c.seq_restarts += 1
        self.last = seq
        return True

    def reset(self) -> None:
        self.last = None


def decode_payload(frame: Frame) -> tuple[Message | None, str]:
    """Payload -> message, with the value checks the CRC cannot make.

    Returns ``(None, reason)`` for a STATE with a non-finite force or an ARM without the
    magic. A MOTOR_COMMAND is returned as sent, non-finite or not: deciding what to do
    with it is the board's job (it applies 0 N and counts it).
    """
    t, p = frame.msg_type, frame.payload
    if t == MsgType.STATE:
        st = DeviceState(*_STATE.unpack(p))
        if not math.isfinite(st.applied_force):
            return None, f"state with non-finite applied force {st.applied_force!r}"
        return st, ""
    if t == MsgType.MOTOR_COMMAND:
        return MotorCommand(_F32.unpack(p)[0]), ""
    if t == MsgType.ARM:
        magic = _U32.unpack(p)[0]
        if magic != ARM_MAGIC:
            return None, f"ARM with magic {magic:#010x}, expected {ARM_MAGIC:#010x}"
        return Arm(), ""
    if t == MsgType.DISARM:
        return Disarm(), ""
    if t == MsgType.HEARTBEAT:
        return Heartbeat(_U32.unpack(p)[0]), ""
    return None, f"no decoder for message type {t:#04x}"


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
