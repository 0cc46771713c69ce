"""controller_state with several records per message: the one codec writes and reads them.

The controller may send its records in batches (``record_batch``); every consumer reads
them through :meth:`RecordDecoder.records` (every record) or :meth:`RecordDecoder.decode`
(the newest). Checked against rclpy's own serialiser, so ``ros2 topic echo`` shows the
labels beside the values.
"""

from __future__ import annotations

import struct

import pytest

from crane_msgs_py.controller_state import (
    CONTROLLER_STATE_HEADER,
    RecordDecoder,
    RecordEncoder,
    decode_record,
    decode_records,
)

APDSMC = (*CONTROLLER_STATE_HEADER, "s_mps", "int_s_m", "P_hat_1_kg")
ODD = ("a", "bb", "ccc", "dddd", "eeeee")


def recs(labels, n, k=0):
    return [tuple(1.0 / (i + 3) + j * 1e3 + k for i in range(len(labels))) for j in range(n)]


def flat(records):
    return [v for r in records for v in r]


@pytest.mark.parametrize("labels", [APDSMC, ODD, ("one",)])
@pytest.mark.parametrize("n", [1, 2, 10, 37])
def test_a_batch_decodes_into_its_records_in_order(labels, n):
    rs = recs(labels, n)
    buf = RecordEncoder(labels).encode_many(flat(rs), n)
    d = RecordDecoder()
    got_labels, got = d.records(buf)
    assert got_labels == labels and list(got) == rs
    assert d.decode(buf) == (labels, rs[-1])  # the newest record
    assert decode_records(buf) == [dict(zip(labels, r, strict=True)) for r in rs]
    assert decode_record(buf) == dict(zip(labels, rs[-1], strict=True))


def test_one_record_batch_is_byte_for_byte_the_one_record_form():
    enc = RecordEncoder(APDSMC)
    (r,) = recs(APDSMC, 1)
    assert enc.encode_many(r, 1) == enc.encode(r)


def test_the_decoder_follows_batch_sizes_and_label_sets_changing():
    d = RecordDecoder()
    a, b = RecordEncoder(APDSMC), RecordEncoder(ODD)
    for labels, enc, n, k in [
        (APDSMC, a, 10, 1),
        (APDSMC, a, 10, 2),
        (APDSMC, a, 3, 3),
        (ODD, b, 10, 4),
        (APDSMC, a, 1, 5),
        (APDSMC, a, 10, 6),
    ]:
        rs = recs(labels, n, k)
        assert d.records(enc.encode_many(flat(rs), n)) == (labels, tuple(rs))


def test_a_wrong_number_of_values_for_a_batch_is_refused():
    enc = RecordEncoder(ODD)
    with pytest.raises(ValueError, match="3 records of 5 labels but 14 values"):
        enc.encode_many([0.0] * 14, 3)
    with pytest.raises(ValueError):
        enc.encode_many([], 0)


def test_sizes_that_do_not_make_whole_records_read_as_one_record():
    # 2 labels claiming 3 records each but 5 values: one (malformed) record, as before
    buf = bytearray(RecordEncoder(("a", "b")).encode_many([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 3))
    data_count = buf.rindex(struct.pack("<I", 6))
    buf[data_count : data_count + 4] = struct.pack("<I", 5)
    labels, got = RecordDecoder().records(bytes(buf[:-8]))
    assert labels == ("a", "b") and got == ((1.0, 2.0, 3.0, 4.0, 5.0),)


@pytest.mark.parametrize("n", [2, 10])
def test_rclpy_reads_a_batch_with_every_label_beside_its_values(n):
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    rs = recs(ODD, n)
    buf = RecordEncoder(ODD).encode_many(flat(rs), n)
    msg = deserialize_message(buf, Float64MultiArray)
    assert [(d.label, d.size) for d in msg.layout.dim] == [(lab, n) for lab in ODD]
    assert list(msg.data) == flat(rs)
    assert RecordDecoder().records(serialize_message(msg)) == (ODD, tuple(rs))
