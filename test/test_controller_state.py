"""The controller_state codec (crane_msgs_py.controller_state): one encoder, one decoder.

The controller publishes what :class:`RecordEncoder` writes and the logger (and every test
that reads records) decodes with :class:`RecordDecoder`. Checked here against the wire
format written out from its definition (a small CDR writer below, both byte orders,
dirty padding) and against rclpy's own serialiser.
"""

from __future__ import annotations

import math
import struct

import pytest

from crane_control.laws import LAWS
from crane_msgs_py.cdr import joint_state_stamp
from crane_msgs_py.controller_state import (
    CONTROLLER_STATE_HEADER,
    RecordDecoder,
    RecordEncoder,
    check_labels,
    decode_record,
    record_dict,
)

HEADER = CONTROLLER_STATE_HEADER
APDSMC = (*HEADER, "s_mps", "int_s_m", "P_hat_1_kg", "P_hat_2_n", "P_hat_3_ns2pm2")
LQR = HEADER


def cdr_float64_multiarray(labels, values, endian="<", pad=b"\x00") -> bytes:
    """std_msgs/Float64MultiArray in plain CDR, written from the format's definition."""
    out = bytearray(b"\x00\x01\x00\x00" if endian == "<" else b"\x00\x00\x00\x00")

    def align(n):
        while (len(out) - 4) % n:
            out.extend(pad)

    out += struct.pack(endian + "I", len(labels))
    for lab in labels:
        b = lab.encode() + b"\x00"
        align(4)
        out += struct.pack(endian + "I", len(b)) + b
        align(4)
        out += struct.pack(endian + "II", 1, 1)
    align(4)
    out += struct.pack(endian + "I", 0)
    out += struct.pack(endian + "I", len(values))
    align(8)
    out += struct.pack(f"{endian}{len(values)}d", *values)
    return bytes(out)


def cdr_joint_state_head(sec: int, nanosec: int, endian="<") -> bytes:
    """The start of a serialised JointState: encapsulation, header.stamp, frame_id ''."""
    rep = b"\x00\x01\x00\x00" if endian == "<" else b"\x00\x00\x00\x00"
    return rep + struct.pack(endian + "iII", sec, nanosec, 1) + b"\x00" + b"\x00" * 3


def values_for(labels, k: int = 0) -> tuple[float, ...]:
    return tuple(1.0 / (i + 3) + i * 1e9 + k for i in range(len(labels)))


def same_bits(a, b) -> bool:
    return struct.pack(f"{len(a)}d", *a) == struct.pack(f"{len(b)}d", *b)


LABEL_SETS = {
    "apdsmc": APDSMC,
    "lqr": LQR,
    "one": ("stamp_s",),
    "odd_lengths": ("a", "bb", "ccc", "dddd", "eeeee"),
    **{f"law_{name}": HEADER + tuple(cls.labels) for name, cls in sorted(LAWS.items())},
}


# --- encoder -------------------------------------------------------------------------------


@pytest.mark.parametrize("labels", LABEL_SETS.values(), ids=LABEL_SETS.keys())
def test_the_encoder_writes_the_wire_format_and_the_decoder_reads_it_back(labels):
    enc, dec = RecordEncoder(labels), RecordDecoder()
    for k in range(3):
        vals = list(values_for(labels, k))
        vals[0] = (math.nan, math.inf, -0.0)[k]
        buf = enc.encode(vals)
        assert buf == cdr_float64_multiarray(labels, vals)
        got_labels, got = dec.decode(buf)
        assert got_labels == labels and same_bits(got, vals)


@pytest.mark.parametrize("labels", [APDSMC, LQR, LABEL_SETS["odd_lengths"]])
def test_the_encoder_writes_what_rclpy_serialises_and_rclpy_reads_it(labels):
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

    vals = values_for(labels)
    msg = Float64MultiArray(
        layout=MultiArrayLayout(
            dim=[MultiArrayDimension(label=lab, size=1, stride=1) for lab in labels],
            data_offset=0,
        ),
        data=list(vals),
    )
    buf, theirs = RecordEncoder(labels).encode(vals), serialize_message(msg)
    # rclpy leaves the alignment padding uninitialised: compare every other byte
    pads = {
        i
        for i, (a, b) in enumerate(
            zip(
                cdr_float64_multiarray(labels, vals, pad=b"\x00"),
                cdr_float64_multiarray(labels, vals, pad=b"\xff"),
                strict=True,
            )
        )
        if a != b
    }
    assert len(buf) == len(theirs)
    assert [i for i in range(len(buf)) if buf[i] != theirs[i] and i not in pads] == []
    back = deserialize_message(buf, Float64MultiArray)
    assert tuple(d.label for d in back.layout.dim) == labels and tuple(back.data) == vals


def test_a_wrong_number_of_values_is_a_value_error_naming_both_counts():
    enc = RecordEncoder(APDSMC)
    with pytest.raises(ValueError, match=f"{len(APDSMC)} labels but {len(APDSMC) - 1} values"):
        enc.encode(values_for(APDSMC)[:-1])


# --- the one label rule ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "labels, words",
    [
        (("a", "a"), "appears twice"),
        (("bad label",), "snake_case"),
        (("bad,name",), "snake_case"),
        (("",), "snake_case"),
        (("θ_rad",), "snake_case"),  # not ASCII: no CSV column name as it is
        (("1x",), "starts with a digit"),
    ],
)
def test_labels_that_cannot_name_a_column_are_refused_by_the_encoder(labels, words):
    assert words in check_labels(labels)
    with pytest.raises(ValueError, match=words):
        RecordEncoder(labels)


def test_snake_case_labels_with_units_are_accepted():
    assert check_labels((*APDSMC, "P_hat_3_ns2pm2_2", "_private")) == ""


# --- decoder -------------------------------------------------------------------------------


@pytest.mark.parametrize("endian", ["<", ">"])
@pytest.mark.parametrize("labels", [APDSMC, LQR, ("stamp_s",), ("a", "bb", "ccc", "dddd")])
def test_the_decoder_reads_either_byte_order_exactly(labels, endian):
    vals = values_for(labels)
    assert RecordDecoder().decode(cdr_float64_multiarray(labels, vals, endian)) == (labels, vals)


def test_the_decoder_reuses_the_layout_and_ignores_uninitialised_padding():
    d = RecordDecoder()
    l1, _ = d.decode(cdr_float64_multiarray(APDSMC, values_for(APDSMC, 1), pad=b"\x00"))
    l2, v2 = d.decode(cdr_float64_multiarray(APDSMC, values_for(APDSMC, 2), pad=b"\xa5"))
    assert l2 is l1  # the cached labels: the run log compares them by identity first
    assert v2 == values_for(APDSMC, 2)
    l3, v3 = d.decode(cdr_float64_multiarray(LQR, values_for(LQR, 3)))
    assert l3 == LQR and v3 == values_for(LQR, 3)
    # Same length, one label changed (x_m -> y_m): must not be taken for the cached layout.
    other = tuple("y_m" if x == "x_m" else x for x in LQR)
    l4, _ = d.decode(cdr_float64_multiarray(other, values_for(LQR, 4)))
    assert l4 == other


@pytest.mark.parametrize(
    "buf",
    [
        b"",
        b"\x00\x01",
        b"\x00\x07\x00\x00" + bytes(16),  # not plain CDR
        cdr_float64_multiarray(APDSMC, values_for(APDSMC))[:-5],  # truncated data
        cdr_float64_multiarray(APDSMC, values_for(APDSMC))[:30],  # truncated labels
        b"\x00\x01\x00\x00" + struct.pack("<I", 10**9),  # absurd dimension count
    ],
    ids=["empty", "short", "xcdr2", "cut_data", "cut_labels", "huge_count"],
)
def test_the_decoder_rejects_broken_messages_with_a_reason(buf):
    with pytest.raises(ValueError):
        RecordDecoder().decode(buf)


def test_a_record_reads_as_a_dict_and_a_count_mismatch_is_refused():
    buf = RecordEncoder(APDSMC).encode(values_for(APDSMC))
    assert decode_record(buf) == dict(zip(APDSMC, values_for(APDSMC), strict=True))
    with pytest.raises(ValueError, match="2 labels but 1 values"):
        record_dict(("a", "b"), (1.0,))
    with pytest.raises(ValueError, match="labels but"):
        decode_record(cdr_float64_multiarray(("a", "b"), (1.0,)))


@pytest.mark.parametrize("labels", [APDSMC, LQR])
def test_the_decoder_reads_what_rclpy_serialises(labels):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

    d = RecordDecoder()
    for k in (0, 1, 999):
        vals = values_for(labels, k)
        msg = Float64MultiArray(
            layout=MultiArrayLayout(
                dim=[MultiArrayDimension(label=lab, size=1, stride=1) for lab in labels]
            ),
            data=list(vals),
        )
        assert d.decode(serialize_message(msg)) == (labels, vals)


# --- joint_states stamps ----------------------------------------------------------------------


@pytest.mark.parametrize("endian", ["<", ">"])
def test_joint_state_stamp_is_the_same_float_as_stamp_to_seconds(endian):
    sec, ns = 1_700_000_123, 456_789_012
    assert joint_state_stamp(cdr_joint_state_head(sec, ns, endian)) == sec + ns * 1e-9


def test_joint_state_stamp_reads_what_rclpy_serialises():
    from rclpy.serialization import serialize_message

    from crane_msgs_py.convert import JointStateWriter, stamp_to_seconds

    jw = JointStateWriter()
    for ns in (1, 10**9 + 7, 1_700_000_000 * 10**9 + 123_456_789):
        js = jw.write(ns, 1.0, 2.0, 3.0, 4.0, 5.0)
        assert joint_state_stamp(serialize_message(js)) == stamp_to_seconds(js.header.stamp)
    with pytest.raises(ValueError, match="no stamp"):
        joint_state_stamp(b"\x00\x01\x00\x00\x01")
