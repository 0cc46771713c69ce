"""Wire format between the hardware driver and the testbed's motion board: the messages,
their frames, and how a checked frame's payload becomes a message.

Pure Python (``struct``, ``binascii``; no rclpy, no I/O), shared by the driver node
(``crane_control.driver_node``, the host) and the device emulator
(``crane_sim.fake_testbed``, the device), so both ends encode and decode with the same
code. It lives in ``crane_sim`` because the dependencies run one way,
``crane_control -> crane_sim -> crane_msgs_py`` (``docs/decisions.md``). The byte-by-byte
specification is ``docs/testbed-protocol.md``; this module and
:mod:`crane_sim.testbed_link` implement it.

Frame (little-endian, no padding)::

    offset size field
    0      2    sync       0xA5 0x5A
    2      1    version    PROTOCOL_VERSION (1)
    3      1    type       MsgType
    4      2    seq        u16, +1 per frame the sender sends (all types), wraps
    6      1    length     payload bytes, <= MAX_PAYLOAD
    7      n    payload    per type, see the message classes
    7+n    2    crc        CRC-16/CCITT-FALSE over bytes 2 .. 7+n-1 (version .. payload)

Finding frames in a byte stream or in datagrams, and checking them (CRC, header, sequence)
before anything is delivered, is :mod:`crane_sim.testbed_link`'s.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass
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
CRC_STRUCT = struct.Struct("<H")  # the checksum after the payload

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
    return head[:2] + body + CRC_STRUCT.pack(crc16(body))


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


class Frame(NamedTuple):
    """A frame whose CRC, version and type/length have been checked."""

    msg_type: int
    seq: int
    payload: bytes


DEVICE_TO_HOST = frozenset({MsgType.STATE})
HOST_TO_DEVICE = frozenset({MsgType.MOTOR_COMMAND, MsgType.ARM, MsgType.DISARM, MsgType.HEARTBEAT})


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
