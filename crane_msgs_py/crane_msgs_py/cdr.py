"""Plain CDR (XCDR1), the wire form of ROS 2 messages, as far as the contract needs it.

Pure Python (``struct``): no rclpy, no message packages. A serialised message starts with a
4-byte encapsulation header (``00 01``: little-endian, ``00 00``: big-endian, then two
option bytes); every field is aligned to its own size, counted from the byte after that
header. Strings are a uint32 length that includes the NUL, the bytes, the NUL; sequences a
uint32 count, then the elements.
"""

from __future__ import annotations

import struct

CDR_LE = b"\x00\x01\x00\x00"
"""Encapsulation header of a little-endian plain-CDR message (what the encoders write)."""

HEADER_LEN = 4
"""Bytes of the encapsulation header; alignment counts from the byte after it."""


def endian(buf: bytes) -> str:
    """struct byte-order prefix (``<`` or ``>``) of a serialised message.

    Raises ValueError for a buffer too short for the header or another encapsulation.
    """
    if len(buf) < HEADER_LEN:
        raise ValueError(f"message of {len(buf)} bytes is too short for a CDR header")
    rep = buf[:2]
    if rep == CDR_LE[:2]:
        return "<"
    if rep == b"\x00\x00":
        return ">"
    raise ValueError(f"unsupported CDR encapsulation 0x{rep.hex()} (expected plain CDR)")


def aligned(pos: int, n: int) -> int:
    """The first position at or after ``pos`` aligned to ``n`` bytes (CDR alignment)."""
    return HEADER_LEN + -(-(pos - HEADER_LEN) // n) * n


def joint_state_stamp(buf: bytes) -> float:
    """``header.stamp`` of a serialised sensor_msgs/JointState in seconds [s].

    Computed as ``sec + nanosec * 1e-9``, exactly like
    :func:`crane_msgs_py.convert.stamp_to_seconds`, so it compares equal (bit for bit) to
    the ``stamp_s`` the controller puts in the record answering this sample. Reads only
    the stamp, which is why the logger can count every plant sample cheaply.
    """
    e = endian(buf)
    if len(buf) < 12:
        raise ValueError(f"JointState of {len(buf)} bytes has no stamp")
    sec, nanosec = struct.unpack_from(e + "iI", buf, HEADER_LEN)
    return sec + nanosec * 1e-9


_F64_LE = struct.Struct("<4sd")
_F64 = {"<": struct.Struct("<d"), ">": struct.Struct(">d")}


def float64_message(value: float) -> bytes:
    """The bytes of a std_msgs/Float64 holding ``value`` (little-endian plain CDR: the
    header, then the double), for ``publish`` as they are: rclpy's own serialisation of
    this message costs 3.6 µs, these bytes 0.1 µs (docs/performance.md)."""
    return _F64_LE.pack(CDR_LE, value)


def float64_value(buf: bytes) -> float:
    """``data`` of a serialised std_msgs/Float64 (either byte order). Raises ValueError for
    bytes that are not one."""
    e = endian(buf)
    if len(buf) < HEADER_LEN + 8:
        raise ValueError(f"Float64 of {len(buf)} bytes has no value")
    return _F64[e].unpack_from(buf, HEADER_LEN)[0]
