"""The raw JointState codec: the controller reads and the simulator writes exactly what rclpy
serialises (unit tier: rclpy's serialiser, no rclpy.init)."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from crane_msgs_py.joint_state_cdr import JointStateBytes, JointStateReader
from crane_msgs_py.topics import JOINT_NAMES


def typed(sec, nanosec, names, position, velocity, effort, frame_id=""):
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
    m.header.frame_id = frame_id
    m.name, m.position, m.velocity, m.effort = list(names), position, velocity, effort
    return m


def serialise(m) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(m)


def same(a, b) -> bool:
    """Equal tuples of floats, NaN equal to NaN."""
    return len(a) == len(b) and all(
        x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=False)
    )


@pytest.mark.parametrize("frame_id", ["", "a", "base_link", "äbc"])
@pytest.mark.parametrize("effort", [(), (12.5, 0.0)], ids=["no_effort", "effort"])
def test_the_simulators_bytes_are_what_rclpy_writes_and_reads(frame_id, effort):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    ours = JointStateBytes(JOINT_NAMES, frame_id).write(
        1_700_000_000, 123_456_789, (0.1, -0.02), (0.3, 0.4), effort
    )
    m = typed(1_700_000_000, 123_456_789, JOINT_NAMES, [0.1, -0.02], [0.3, 0.4], list(effort),
              frame_id)  # fmt: skip
    assert deserialize_message(ours, JointState) == m  # (rclpy's bytes: uninitialised padding)
    assert JointStateReader().read(ours) == JointStateReader().read(serialise(m))


def test_the_writer_refuses_a_value_count_that_does_not_match_the_names():
    w = JointStateBytes(JOINT_NAMES)
    with pytest.raises(ValueError, match="2 joints but 1 positions"):
        w.write(0, 0, (0.1,), (0.0, 0.0))


# ROS strings: UTF-8 (a lone surrogate has no encoding: rclpy cannot serialise it), no NUL
TEXT = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=12)
NAMES = st.lists(TEXT, max_size=4)
VALUES = st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4)


@given(
    sec=st.integers(-(2**31), 2**31 - 1),
    nanosec=st.integers(0, 2**32 - 1),
    names=NAMES,
    position=VALUES,
    velocity=VALUES,
    effort=VALUES,
    frame_id=TEXT,
)
def test_the_reader_gives_what_rclpy_serialised_for_any_joint_state(
    sec, nanosec, names, position, velocity, effort, frame_id
):
    buf = serialise(typed(sec, nanosec, names, position, velocity, effort, frame_id))
    got = JointStateReader().read(buf)
    assert got[:3] == (sec, nanosec, tuple(names))
    assert same(got[3], position) and same(got[4], velocity) and same(got[5], effort)


def test_either_byte_order_reads_the_same():
    def message(e: str) -> bytes:
        out = (b"\x00\x01" if e == "<" else b"\x00\x00") + b"\x00\x00"
        out += struct.pack(e + "iII", 7, 8, 1) + b"\x00" + bytes(3)  # frame_id ""
        out += struct.pack(e + "I", 1) + struct.pack(e + "I", 2) + b"a\x00" + bytes(2)
        for vals in ((1.5,), (-2.5,), ()):
            out += struct.pack(e + "I", len(vals))
            out += bytes(-(len(out) - 4) % 8)
            out += struct.pack(f"{e}{len(vals)}d", *vals)
        return out

    assert JointStateReader().read(message(">")) == JointStateReader().read(message("<"))
    assert JointStateReader().read(message(">")) == (7, 8, ("a",), (1.5,), (-2.5,), ())


def test_the_name_list_is_decoded_once_and_again_when_it_changes():
    r = JointStateReader()
    a = r.read(serialise(typed(1, 0, JOINT_NAMES, [0.0, 0.0], [0.0, 0.0], [])))[2]
    b = r.read(serialise(typed(2, 0, JOINT_NAMES, [1.0, 1.0], [1.0, 1.0], [])))[2]
    c = r.read(serialise(typed(3, 0, ["payload_swing", "trolley"], [0.0] * 2, [0.0] * 2, [])))[2]
    assert a is b and c == ("payload_swing", "trolley")


GOOD = serialise(typed(5, 6, JOINT_NAMES, [0.1, 0.2], [0.3, 0.4], [1.0, 0.0]))


@pytest.mark.parametrize(
    "buf",
    [
        b"",
        b"\x00\x01",
        b"\x00\x07\x00\x00" + GOOD[4:],  # not plain CDR
        GOOD[:12],  # no frame_id
        GOOD[:-1],  # a value cut
        GOOD[:40],  # a name cut
        GOOD[:20] + struct.pack("<I", 10**9) + GOOD[24:],  # absurd name count
        GOOD[:12] + struct.pack("<I", 0) + GOOD[16:],  # a string without its NUL
    ],
    ids=["empty", "short", "xcdr2", "no_frame", "cut_value", "cut_name", "huge_count", "no_nul"],
)
def test_bytes_that_are_not_a_joint_state_are_a_value_error(buf):
    with pytest.raises(ValueError):
        JointStateReader().read(buf)


@given(cut=st.integers(0, len(GOOD) - 1), junk=st.binary(max_size=8))
def test_any_cut_or_garbled_tail_is_a_value_error_or_a_full_read_never_a_crash(cut, junk):
    try:
        got = JointStateReader().read(GOOD[:cut] + junk)
    except ValueError:
        return
    assert len(got) == 6  # the junk happened to complete a message


_STREAM_MESSAGES = [
    typed(1, 2, JOINT_NAMES, [0.1, 0.2], [0.3, 0.4], []),
    typed(3, 4, JOINT_NAMES, [-0.1, 0.0], [1.0, 2.0], [5.0, 0.0]),
    typed(5, 6, ["payload_swing", "trolley"], [0.5, 0.6], [0.7, 0.8], []),
    typed(7, 8, JOINT_NAMES, [0.1, 0.2], [0.3, 0.4], [], frame_id="base"),
    typed(9, 10, JOINT_NAMES, [0.1], [0.3, 0.4], []),
    typed(11, 12, ["a", "b", "trolley"], [1.0, 2.0, 3.0], [4.0, 5.0, 6.0], []),
]


@given(
    order=st.lists(
        st.tuples(st.integers(0, len(_STREAM_MESSAGES)), st.floats(allow_nan=False)), max_size=30
    )
)
def test_a_reader_that_kept_a_layout_reads_every_message_as_a_fresh_reader_does(order):
    # index len(_STREAM_MESSAGES): a garbled message (its full read fails) in the stream
    r = JointStateReader()
    for i, value in order:
        if i == len(_STREAM_MESSAGES):
            with pytest.raises(ValueError):
                r.read(GOOD[:40])
            continue
        m = _STREAM_MESSAGES[i]
        m.position = [value, *list(m.position)[1:]]
        buf = serialise(m)
        assert r.read(buf) == JointStateReader().read(buf)
        assert r.read(buf) == JointStateReader().read(buf)  # once more, by the kept layout


@pytest.mark.parametrize("value", [0.0, -12.5, 1e-300, math.inf, math.nan])
def test_the_force_bytes_are_what_rclpy_reads_and_writes(value):
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64

    from crane_msgs_py.cdr import float64_message, float64_value

    back = deserialize_message(float64_message(value), Float64).data
    theirs = float64_value(serialise(Float64(data=value)))
    for got in (back, theirs):
        assert got == value or (math.isnan(got) and math.isnan(value))


@pytest.mark.parametrize(
    "buf", [b"", b"\x00\x01\x00\x00" + bytes(7), b"\x00\x09\x00\x00" + bytes(8)]
)
def test_bytes_that_are_no_float64_are_a_value_error(buf):
    from crane_msgs_py.cdr import float64_value

    with pytest.raises(ValueError):
        float64_value(buf)
