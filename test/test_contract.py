"""The topic contract: joint-state validation and conversions (controller_state: its own file)."""

import math

import pytest

from crane_msgs_py import JOINT_NAMES, CraneState, find_joints, state_from_arrays
from crane_msgs_py.convert import (
    JointStateWriter,
    crane_state_from_joint_state,
    joint_state_from_crane_state,
    seconds_to_stamp,
    stamp_to_seconds,
)

NAMES = ["trolley", "payload_swing"]


def test_the_contract_names_the_joints_trolley_and_payload_swing():
    assert JOINT_NAMES == ("trolley", "payload_swing")


def test_a_valid_sample_becomes_a_crane_state():
    s, why = state_from_arrays(1.5, NAMES, [0.3, 0.02], [0.1, -0.2], [4.0, 0.0])
    assert why == ""
    assert s == CraneState(1.5, 0.3, 0.1, 0.02, -0.2, 4.0)


def test_reordered_joints_are_matched_by_name():
    s, why = state_from_arrays(0.0, ["payload_swing", "trolley"], [0.02, 0.3], [-0.2, 0.1])
    assert why == ""
    assert (s.x, s.theta, s.x_dot, s.theta_dot) == (0.3, 0.02, 0.1, -0.2)


def test_extra_joints_are_ignored():
    s, why = state_from_arrays(
        0.0, ["hoist", "trolley", "payload_swing"], [9.0, 0.3, 0.02], [9.0, 0.1, -0.2]
    )
    assert why == "" and s.x == 0.3 and s.theta == 0.02


def test_effort_may_be_empty_then_force_reads_zero():
    s, why = state_from_arrays(0.0, NAMES, [0.0, 0.0], [0.0, 0.0], [])
    assert why == "" and s.force == 0.0


@pytest.mark.parametrize(
    "names, expect",
    [
        (["trolley"], "missing joint [payload_swing]"),
        (["swing", "cart"], "missing joints [trolley, payload_swing]"),
        ([], "missing joints"),
        (["trolley", "trolley", "payload_swing"], "appears twice"),
    ],
)
def test_missing_or_unknown_joints_are_rejected_with_expected_and_received(names, expect):
    n = len(names)
    s, why = state_from_arrays(0.0, names, [0.0] * n, [0.0] * n)
    assert s is None
    assert expect in why
    if "missing" in expect:
        assert "expected joints [trolley, payload_swing]" in why
        assert "received [" + ", ".join(names) + "]" in why


@pytest.mark.parametrize(
    "pos, vel, eff, expect",
    [
        ([0.0], [0.0, 0.0], [], "position has 1"),
        ([0.0, 0.0], [0.0, 0.0, 0.0], [], "velocity has 3"),
        ([0.0, 0.0], [0.0, 0.0], [1.0], "effort has 1 entries"),
    ],
)
def test_mismatched_array_lengths_are_rejected(pos, vel, eff, expect):
    s, why = state_from_arrays(0.0, NAMES, pos, vel, eff)
    assert s is None and expect in why


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("where", ["x", "theta", "x_dot", "theta_dot", "force", "stamp"])
def test_non_finite_values_are_rejected_and_named(bad, where):
    pos, vel, eff, stamp = [0.1, 0.2], [0.3, 0.4], [1.0, 0.0], 2.0
    if where == "x":
        pos[0] = bad
    elif where == "theta":
        pos[1] = bad
    elif where == "x_dot":
        vel[0] = bad
    elif where == "theta_dot":
        vel[1] = bad
    elif where == "force":
        eff[0] = bad
    else:
        stamp = bad
    s, why = state_from_arrays(stamp, NAMES, pos, vel, eff)
    assert s is None
    assert why.startswith("non-finite value")
    assert repr(bad) in why


def test_find_joints_fast_path_and_by_name():
    assert find_joints(NAMES)[0] == (0, 1)
    assert find_joints(["a", "payload_swing", "trolley"])[0] == (2, 1)


def test_joint_state_round_trip_keeps_every_value():
    st = CraneState(12.345678901, 0.6, -0.01, 0.0174, 0.2, -3.5)
    s, why = crane_state_from_joint_state(joint_state_from_crane_state(st))
    assert why == ""
    assert s.stamp == pytest.approx(st.stamp, abs=1e-9)
    assert s[1:] == st[1:]


def test_joint_state_writer_reuses_its_message_and_stamps_exactly():
    w = JointStateWriter()
    m = w.write(1_000_000_001, 0.1, 0.2, 0.3, 0.4, 5.0)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1, 1)
    assert list(m.name) == NAMES
    assert list(m.position) == [0.1, 0.3] and list(m.velocity) == [0.2, 0.4]
    assert list(m.effort) == [5.0, 0.0]
    assert w.write(2, 0, 0, 0, 0, 0) is m


def test_stamps_convert_both_ways_and_refuse_negative_time():
    assert stamp_to_seconds(seconds_to_stamp(3.25)) == 3.25
    with pytest.raises(ValueError, match="finite time >= 0"):
        seconds_to_stamp(-1.0)


@pytest.mark.parametrize(
    "pos, vel, expect",
    [
        ([0.0, 1e300], [0.0, 0.0], "implausible payload_swing.position"),
        ([0.0, -3.2], [0.0, 0.0], "implausible payload_swing.position"),
        ([2e3, 0.0], [0.0, 0.0], "implausible trolley.position"),
        ([0.0, 0.0], [5e3, 0.0], "implausible velocity"),
        ([0.0, 0.0], [0.0, -1e4], "implausible velocity"),
    ],
)
def test_finite_but_absurd_values_are_rejected_as_implausible(pos, vel, expect):
    s, why = state_from_arrays(1.0, NAMES, pos, vel)
    assert s is None and expect in why


def test_a_large_but_physical_sample_is_accepted():
    s, why = state_from_arrays(1.0, NAMES, [-5.0, 3.0], [2.0, -20.0])
    assert why == "" and s.theta == 3.0
