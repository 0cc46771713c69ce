"""Property tests at the input boundaries (hypothesis, unit tier, 2,000 derandomised cases
each: the profile is in conftest.py): joint_states -> state, the testbed link's decoders,
the control loop, the CSV writer (docs/testing.md, "Property tests"). The defect they found
keeps its explicit regression test in test_testbed_protocol.py."""

from __future__ import annotations

import io
import math
import struct

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_control.csvlog.columns import Layout, format_rows
from crane_control.laws import LAWS
from crane_control.loop import ControlLoop
from crane_msgs_py.controller_state import CONTROLLER_STATE_HEADER, check_labels
from crane_msgs_py.state import JOINT_NAMES, state_from_arrays
from crane_sim import testbed_protocol as wire
from crane_sim.model import CraneParams, PlantState
from crane_sim.testbed_link import LinkCounters, Receiver, StreamDecoder, decode_datagram

pytestmark = pytest.mark.unit

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
SMALL_FLOAT = st.floats(-10.0, 10.0)

# --- joint_states -> state ----------------------------------------------------------------

NAMES = st.lists(st.sampled_from([*JOINT_NAMES, "", "other", "Trolley", "payload"]), max_size=5)


@given(
    stamp=ANY_FLOAT,
    names=NAMES,
    position=st.lists(ANY_FLOAT, max_size=5),
    velocity=st.lists(ANY_FLOAT, max_size=5),
    effort=st.lists(ANY_FLOAT, max_size=5),
)
def test_any_joint_state_gives_a_finite_state_or_a_reason(
    stamp, names, position, velocity, effort
):
    state, reason = state_from_arrays(stamp, names, position, velocity, effort)
    if state is None:
        assert isinstance(reason, str) and reason
    else:
        assert reason == ""
        assert all(math.isfinite(v) for v in state)


@settings(max_examples=200)
@given(
    stamp=st.floats(0.0, 1e9),
    order=st.permutations(range(2)),
    values=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
)
def test_a_plausible_joint_state_in_any_joint_order_is_accepted(stamp, order, values):
    names = [JOINT_NAMES[i] for i in order]
    pos = [values[0], values[1]]
    vel = [values[2], values[3]]
    state, reason = state_from_arrays(
        stamp, names, [pos[i] for i in order], [vel[i] for i in order]
    )
    assert reason == "" and state is not None


# --- the testbed link's decoders ------------------------------------------------------------

STATES = st.integers(0, 2**31 - 1).map(
    # what the decoder sees of a payload is its bytes: one drawn integer spreads into all
    lambda k: wire.DeviceState(
        k, (k * 7) % 2**32 - 2**31, -k, float(k % 4099) - 2049.0, k % 3, k % 65536
    )
)


def _frames(states, first_seq=0) -> list[bytes]:
    return [wire.encode(s, first_seq + i) for i, s in enumerate(states)]


def _mangle(frame: bytes, how: int, pos: int, bit: int) -> bytes:
    """0 intact, 1 one bit flipped, 2 truncated, 3 dropped, 4 doubled."""
    if how == 1:
        b = bytearray(frame)
        b[pos % len(b)] ^= 1 << bit
        return bytes(b)
    if how == 2:
        return frame[: pos % len(frame)]
    if how == 3:
        return b""
    if how == 4:
        return frame + frame
    return frame


@settings(max_examples=300)
@given(data=st.binary(max_size=200), chunk=st.integers(1, 64))
def test_any_bytes_on_the_stream_never_raise(data, chunk):
    dec = StreamDecoder(wire.DEVICE_TO_HOST)
    for i in range(0, len(data), chunk):
        for f in dec.feed(data[i : i + chunk]):
            assert f.msg_type in wire.DEVICE_TO_HOST
    assert dec.buffered <= wire.OVERHEAD + wire.MAX_PAYLOAD


@given(
    garbage=st.binary(max_size=100),
    states=st.lists(STATES, min_size=4, max_size=7),
    mangles=st.lists(st.tuples(st.integers(0, 4), st.integers(0, 99), st.integers(0, 7)),
                     min_size=4, max_size=4),
    chunk=st.integers(1, 97),
)  # fmt: skip
def test_a_mangled_stream_delivers_every_intact_frame_and_resyncs(garbage, states, mangles, chunk):
    frames = _frames(states)
    # the last three frames stay intact: after them every earlier byte has been decided
    sent = [_mangle(f, *m) for f, m in zip(frames[:-3], mangles, strict=False)] + frames[-3:]
    stream = garbage + b"".join(sent)
    dec = StreamDecoder(wire.DEVICE_TO_HOST)
    got = []
    for i in range(0, len(stream), chunk):
        got += dec.feed(stream[i : i + chunk])
    seqs = [f.seq for f in got]
    intact = [i for i, (f, s) in enumerate(zip(frames, sent, strict=True)) if s.startswith(f)]
    for i in intact:  # resynchronised: every intact frame, in order, whatever came before
        assert i in seqs
    for f in got:  # nothing but real frames (CRC16 catches every 1-bit flip)
        assert wire.decode_payload(f)[0] == states[f.seq]
    assert seqs == sorted(seqs) or any(m[0] == 4 for m in mangles)


DATAGRAMS = st.one_of(
    st.binary(max_size=60),
    st.tuples(STATES, st.integers(0, 4), st.integers(0, 99), st.integers(0, 7)).map(
        lambda a: _mangle(wire.encode(a[0], 7), *a[1:])
    ),
)


@given(data=DATAGRAMS)
def test_any_datagram_is_its_frame_or_one_counted_rejection(data):
    c = LinkCounters()
    f = decode_datagram(data, wire.DEVICE_TO_HOST, c)
    assert (f is None) == (c.rejected == 1)
    if f is not None:  # a datagram is delivered only as exactly one whole, checked frame
        assert wire.encode(wire.decode_payload(f)[0], f.seq) == data


@settings(max_examples=500)
@given(
    start=st.integers(0, 2**16 - 1),
    n=st.integers(1, 300),
    fates=st.lists(st.tuples(st.integers(0, 3), st.integers(1, 400)), max_size=40),
)
def test_drops_duplicates_and_replays_from_any_depth_never_deliver_an_older_frame(start, n, fates):
    """A datagram receiver fed the sender's frames with some dropped, doubled or followed by
    an old one replayed delivers strictly newer frames only (sequence numbers wrap)."""
    sent = [wire.encode(wire.DeviceState(k, 0, 0, 0.0, 0, 0), start + k) for k in range(n)]
    fate = dict(enumerate(fates))
    rx = Receiver(wire.DEVICE_TO_HOST, stream=False)
    got = []
    for k, data in enumerate(sent):
        how, back = fate.get(k % 37, (0, 0)) if k % 5 == 0 else (0, 0)
        feed = {0: [data], 1: [], 2: [data, data], 3: [data, sent[max(0, k - back)]]}[how]
        for d in feed:
            got += [r.msg.time_us for r in rx.feed(d)]
    assert got == sorted(set(got))


# --- the control loop ---------------------------------------------------------------------

PLANT = CraneParams()
_LAWS: dict = {}


def _law(name: str):
    """One instance per law for every case (LQR's synthesis would dominate the test)."""
    if name not in _LAWS:
        cls = LAWS[name]
        _LAWS[name] = cls(cls.default_gains(), PLANT)
    return _LAWS[name]


STEP = st.tuples(
    st.one_of(st.integers(-5, 5), st.integers(1, 2**62)),  # stamp, or a delta from the last
    st.booleans(),  # True: the integer is a delta [µs], else an absolute stamp [ns]
    st.one_of(
        st.builds(PlantState, SMALL_FLOAT, SMALL_FLOAT, st.floats(-3.0, 3.0), SMALL_FLOAT),
        st.builds(PlantState, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT),
    ),
)


@given(
    law=st.sampled_from(sorted(LAWS)),
    max_force=st.floats(1e-3, 1e3),
    max_gap=st.floats(1e-4, 1.0),
    steps=st.lists(STEP, max_size=8),
)
def test_any_stamps_and_states_give_a_finite_force_within_max_force(
    law, max_force, max_gap, steps
):
    loop = ControlLoop(_law(law), 0.6, max_force, max_gap)  # restarts the law's state
    stamp = 1
    for value, is_delta, state in steps:
        stamp = stamp + value * 1000 if is_delta else value
        c = loop.counters
        before = (c.restarts, c.gaps, c.clock_resets)
        r = loop.step(state, stamp)
        if r is None:
            continue
        assert math.isfinite(r.force) and abs(r.force) <= max_force
        assert 0.0 <= r.dt <= max_gap
        if r.dt == 0.0:  # not integrated: only a (re)start or a gap may do that
            assert (c.restarts, c.gaps, c.clock_resets) != before or (
                loop.counters.nonfinite_forces
            )


# --- the CSV writer -----------------------------------------------------------------------

# labels that collide with the fixed columns (time_s, law, the header) and their prefixes
LABEL = st.sampled_from(
    ["time_s", "law", "seq", "x_m", "law_x_m", "law_law", "law_law_2", "s_mps", "p", "a1", "z_"]
)
LAW_NAME = st.sampled_from(["apdsmc", "lqr", "ecc", "smc", "pd", "my_law_2"])


@given(
    labels=st.lists(LABEL, unique=True, max_size=5),
    rows=st.lists(st.tuples(ANY_FLOAT, st.integers(0, 2**53), st.integers(0, 2**53),
                            st.lists(ANY_FLOAT, min_size=1, max_size=8)),
                  min_size=1, max_size=3),
    law=LAW_NAME,
)  # fmt: skip
def test_any_label_set_and_records_read_back_with_pandas_to_the_same_values(labels, rows, law):
    header = CONTROLLER_STATE_HEADER
    reason = check_labels(header + tuple(labels))
    if reason:  # a label set the contract refuses: refused whole, with the reason
        with pytest.raises(ValueError, match="appears twice"):
            Layout(header + tuple(labels), header)
        return
    lay = Layout(header + tuple(labels), header)
    n = lay.n_values
    records = []
    for time_s, seq, samples, vals in rows:
        values = [vals[i % len(vals)] for i in range(n)]
        values[lay.seq_index] = seq
        values[lay.samples_index] = samples  # both counters are integers (RunLog checks)
        records.append(lay.row(time_s, tuple(values), law))
    text = lay.header_line + format_rows(lay, records)
    df = pd.read_csv(io.StringIO(text))  # as a user reads it: no options
    assert tuple(df.columns) == lay.columns
    assert len(df) == len(records)
    got = df.to_numpy(dtype=object)
    for rec, row in zip(records, got, strict=True):
        for col, want, have in zip(lay.columns, rec, row, strict=True):
            if isinstance(want, float) and math.isnan(want):
                assert math.isnan(have), col
            else:
                assert have == want, (col, want, have)


def test_struct_sizes_the_properties_rely_on():
    assert len(wire.encode(wire.DeviceState(0, 0, 0, 0.0, 0, 0), 0)) == wire.OVERHEAD + 20
    assert struct.calcsize("<IiifHH") == 20
