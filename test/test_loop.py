"""ControlLoop, the pure per-sample step the controller node runs (no ROS here).

Probe laws make the loop's decisions visible: ``ClockLaw`` commands k * (integrated time),
so its force *is* the sum of the dts the loop handed it.
"""

from __future__ import annotations

import math
import random

import pytest

from crane_control.laws import LAWS
from crane_control.laws.base import ControlLaw, GainSpec
from crane_control.loop import ControlLoop, LoopCounters, validate_loop_setting
from crane_control.simulate import LOCKSTEP_T0, lockstep_stamp_ns, simulate
from crane_sim.model import REST, CraneParams, PlantState, rk4_step

MS = 1_000_000  # [ns]
T0 = 1_000 * MS  # [ns] first stamp of the tests (1 s)
S = PlantState(0.1, 0.2, 0.03, -0.1)


class ClockLaw(ControlLaw):
    """F = rate * (time integrated since the last reset); records every call."""

    name = "clock"
    GAINS = (GainSpec("rate", 1000.0, "N/s", "force per integrated second", 0.0, 1e9),)
    labels = ("dt_s", "elapsed_s")

    def __init__(self, gains=None, plant=None) -> None:
        self.elapsed = 0.0
        self.dts: list[float] = []
        self.resets: list[tuple[PlantState, float]] = []
        self.calls: list[tuple[str, tuple]] = []
        super().__init__(gains, plant)

    def reset(self, state, target):
        self.target = target
        self.elapsed = 0.0
        self.resets.append((state, target))

    def set_target(self, state, target):
        self.calls.append(("set_target", (state, target)))
        self.target = target

    def update(self, state, dt):
        self.dts.append(dt)
        self.elapsed += dt
        return self.gains["rate"] * self.elapsed

    def record(self):
        return (self.dts[-1] if self.dts else 0.0, self.elapsed)


class ScriptedLaw(ClockLaw):
    """Returns the next value of ``outputs`` (an Exception instance is raised)."""

    name = "scripted"

    def __init__(self, outputs) -> None:
        self.outputs = list(outputs)
        super().__init__()

    def update(self, state, dt):
        super().update(state, dt)
        out = self.outputs.pop(0)
        if isinstance(out, Exception):
            raise out
        return out


def feed(loop: ControlLoop, stamps_ms, state=S):
    """Step the loop with stamps given in ms; returns [(force, dt) or None]."""
    out = []
    for t in stamps_ms:
        r = loop.step(state, round(t * MS) if t else 0)
        out.append(None if r is None else (r.force, r.dt))
    return out


# --- dt from stamps ---------------------------------------------------------------------


def test_dt_comes_from_the_stamps_and_the_first_sample_starts_the_move_with_dt_0():
    law = ClockLaw()
    loop = ControlLoop(law, target=0.4)
    out = feed(loop, [1000, 1001, 1003, 1004])
    assert [dt for _, dt in out] == pytest.approx([0.0, 1e-3, 2e-3, 1e-3], abs=1e-15)
    assert law.resets == [(S, 0.4)]
    assert out[-1][0] == pytest.approx(1000.0 * 4e-3)
    assert loop.counters.steps == 4 and loop.counters.restarts == 1


def test_epoch_sized_stamps_keep_nanosecond_resolution():
    # A wall-clock stamp (1.8e9 s) in float seconds has a resolution of ~0.24 us; integer
    # nanoseconds give the exact 1 ms.
    law = ClockLaw()
    loop = ControlLoop(law)
    t = 1_800_000_000 * 1_000_000_000 + 123_456_789
    for k in range(5):
        loop.step(S, t + k * MS)
    assert law.dts[1:] == [1e-3] * 4
    assert (t + MS) * 1e-9 - t * 1e-9 != 1e-3  # what float seconds would have given


def test_zero_duplicate_and_old_stamps_are_dropped_counted_and_never_reach_the_law():
    law = ClockLaw()
    loop = ControlLoop(law)
    out = feed(loop, [1000, 1001, 0, 1001, 1000.5, 900, 1002])
    assert [o is None for o in out] == [False, False, True, True, True, True, False]
    c = loop.counters
    assert (c.zero_stamps, c.duplicate_stamps, c.old_stamps, c.dropped) == (1, 1, 2, 4)
    assert law.dts == pytest.approx([0.0, 1e-3, 1e-3], abs=1e-15)  # from the last accepted
    assert c.steps == 3


def test_a_short_gap_is_integrated_with_its_true_dt_and_a_burst_gives_one_step_each():
    # 5 ms without samples (< max_gap), then the late samples arrive in a burst.
    law = ClockLaw()
    loop = ControlLoop(law, max_gap=0.02)
    out = feed(loop, [1000, 1001, 1002, 1007, 1008, 1009])
    assert len(out) == 6 and all(o is not None for o in out)
    assert law.dts == pytest.approx([0.0, 1e-3, 1e-3, 5e-3, 1e-3, 1e-3], abs=1e-15)
    assert out[-1][0] == pytest.approx(1000.0 * 9e-3)
    assert loop.counters.gaps == 0


def test_a_gap_longer_than_max_gap_is_not_integrated():
    law = ClockLaw()
    loop = ControlLoop(law, max_gap=0.02)
    out = feed(loop, [1000, 1001, 1201, 1202])
    assert law.dts == pytest.approx([0.0, 1e-3, 0.0, 1e-3], abs=1e-15)
    assert out[2][0] == out[1][0]  # the force does not jump after the gap
    assert loop.counters.gaps == 1
    assert len(law.resets) == 1  # a gap keeps the move (no reset), it only skips the time


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_whatever_the_stamps_dt_is_never_negative_nor_above_max_gap(seed):
    rng = random.Random(seed)
    law = ClockLaw()
    loop = ControlLoop(law, max_gap=0.02, resync_after=5)
    t = T0
    for _ in range(3000):
        u = rng.random()
        if u < 0.05:
            stamp = 0
        elif u < 0.15:
            stamp = t  # duplicate
        elif u < 0.25:
            stamp = t - rng.randrange(1, 50 * MS)  # old
        elif u < 0.3:
            stamp = t + rng.randrange(20 * MS, 10_000 * MS)  # big jump ahead
        else:
            stamp = t + rng.randrange(1, 3 * MS)
        r = loop.step(S, stamp)
        if r is not None:
            assert 0.0 <= r.dt <= 0.02
            t = stamp
    assert min(law.dts) >= 0.0 and max(law.dts) <= 0.02
    c = loop.counters
    assert c.steps + c.dropped == 3000  # every sample accounted for, once
    assert c.zero_stamps and c.duplicate_stamps and c.old_stamps and c.gaps


def test_a_sustained_backward_jump_is_a_new_time_base_not_a_dead_controller():
    # The plant restarted (its stamps start again at 1 s), or one stamp came from the future.
    law = ClockLaw()
    loop = ControlLoop(law, resync_after=20)
    feed(loop, [5000, 5001, 5002])
    out = feed(loop, [1000 + k for k in range(25)])
    assert all(o is None for o in out[:19])
    assert out[19] == (0.0, 0.0)  # accepted: a new move, dt = 0
    assert [o[1] for o in out[20:]] == pytest.approx([1e-3] * 5, abs=1e-15)
    assert loop.counters.clock_resets == 1 and loop.counters.old_stamps == 19
    assert len(law.resets) == 2


def test_a_few_old_stamps_are_not_a_new_time_base():
    loop = ControlLoop(ClockLaw(), resync_after=20)
    feed(loop, [5000, 5001])
    out = feed(loop, [1000 + k for k in range(19)] + [5002])
    assert all(o is None for o in out[:19]) and out[19] == pytest.approx((2.0, 1e-3))
    assert loop.counters.clock_resets == 0


# --- non-finite output and law errors --------------------------------------------------


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_law_output_becomes_0_n_counted_once_per_episode(bad):
    law = ScriptedLaw([3.0, bad, bad, 4.0, bad, 5.0])
    loop = ControlLoop(law)
    forces, episodes = [], []
    for k in range(6):
        r = loop.step(S, T0 + k * MS)
        forces.append(r.force)
        episodes.append(r.new_nonfinite_episode)
        assert math.isfinite(r.force)
    assert forces == [3.0, 0.0, 0.0, 4.0, 0.0, 5.0]
    assert episodes == [False, True, False, False, True, False]
    c = loop.counters
    assert (c.nonfinite_forces, c.nonfinite_episodes) == (3, 2)
    # the law's state is suspect after a non-finite output: it restarts at the next sample
    assert len(law.resets) == 1 + 3
    assert law.dts[2] == 0.0 and law.dts[3] == 0.0


def test_an_exception_in_the_law_becomes_0_n_and_is_reported():
    law = ScriptedLaw([2.0, ZeroDivisionError("float division by zero"), 6.0])
    loop = ControlLoop(law)
    forces = [loop.step(S, T0 + k * MS).force for k in range(3)]
    assert forces == [2.0, 0.0, 6.0]
    assert loop.counters.law_errors == 1 and loop.counters.nonfinite_forces == 1
    assert "ZeroDivisionError" in loop.last_error and "scripted" in loop.last_error


def test_with_catch_law_errors_off_a_law_bug_is_a_traceback():
    loop = ControlLoop(ScriptedLaw([RuntimeError("bug")]), catch_law_errors=False)
    with pytest.raises(RuntimeError, match="bug"):
        loop.step(S, T0)


# --- saturation ---------------------------------------------------------------------------


def test_the_force_is_clamped_at_max_force_and_each_saturation_episode_counted_once():
    law = ScriptedLaw([50.0, 150.0, 250.0, -20.0, -300.0, 99.9])
    loop = ControlLoop(law, max_force=100.0)
    rows = []
    for k in range(6):
        r = loop.step(S, T0 + k * MS)
        rows.append((r.force, r.force_raw, r.saturated, r.new_saturation_episode))
    assert rows == [
        (50.0, 50.0, False, False),
        (100.0, 150.0, True, True),
        (100.0, 250.0, True, False),
        (-20.0, -20.0, False, False),
        (-100.0, -300.0, True, True),
        (99.9, 99.9, False, False),
    ]
    c = loop.counters
    assert (c.saturated_steps, c.saturation_episodes) == (3, 2)
    assert loop.last_force == 99.9


def test_a_new_max_force_applies_on_the_next_step():
    loop = ControlLoop(ScriptedLaw([80.0, 80.0]), max_force=100.0)
    assert loop.step(S, T0).force == 80.0
    loop.max_force = 30.0
    assert loop.step(S, T0 + MS).force == 30.0


# --- run-time changes -----------------------------------------------------------------------


def test_restart_clears_the_law_at_the_next_sample_with_dt_0():
    law = ClockLaw()
    loop = ControlLoop(law)
    feed(loop, [1000, 1001, 1002])
    loop.restart()
    out = feed(loop, [1003, 1004])
    assert out == [(0.0, 0.0), pytest.approx((1.0, 1e-3))]
    assert len(law.resets) == 2 and law.resets[1][0] == S


def test_a_new_target_goes_to_the_running_law_with_the_last_state():
    law = ClockLaw()
    loop = ControlLoop(law, target=0.6)
    loop.set_target(0.2)  # before any sample: only stored, the first sample starts there
    assert law.calls == []
    feed(loop, [1000])
    assert law.resets == [(S, 0.2)]
    s2 = S._replace(x=0.15)
    loop.step(s2, 1001 * MS)
    loop.set_target(0.5)
    assert law.calls == [("set_target", (s2, 0.5))] and loop.target == 0.5
    with pytest.raises(ValueError, match="finite"):
        loop.set_target(math.nan)


def test_switch_law_hands_over_at_the_last_state_target_and_force():
    old = ScriptedLaw([12.5])
    loop = ControlLoop(old, target=0.3)
    loop.step(S, T0)
    new = ClockLaw({"rate": 1e6})
    loop.switch_law(new)
    assert new.resets == [(S, 0.3)]  # a new move at the last state, towards the target
    assert loop.transfer_bias == 12.5  # last force - the new law's force there (0 N)
    r = loop.step(S, T0 + 10 * MS)
    assert loop.law is new
    assert r.force == 100.0 and r.saturated  # the new law is clamped like any other
    assert new.dts == [0.0, 0.01]  # the probe at dt = 0, then the time base goes on


def test_a_switch_before_any_sample_just_starts_the_new_law():
    loop = ControlLoop(ClockLaw())
    new = ClockLaw()
    loop.switch_law(new)
    loop.step(S, T0)
    assert new.calls == [] and new.resets == [(S, 0.6)]


def test_a_law_that_fails_to_take_over_is_started_afresh_instead():
    class Fails(ClockLaw):
        failed = False

        def reset(self, state, target):
            if not self.failed:
                self.failed = True
                raise ValueError("cannot take over")
            super().reset(state, target)

    loop = ControlLoop(ClockLaw())
    feed(loop, [1000, 1001])
    new = Fails()
    loop.switch_law(new)
    assert "cannot take over" in loop.last_error and loop.counters.law_errors == 1
    assert feed(loop, [1002]) == [(0.0, 0.0)] and len(new.resets) == 1


def test_the_step_result_is_one_reused_object():
    loop = ControlLoop(ClockLaw())
    assert loop.step(S, T0) is loop.step(S, T0 + MS)


# --- settings ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, value, words",
    [
        ("max_force", 0.0, "> 0"),
        ("max_force", -5.0, "> 0"),
        ("max_force", math.nan, "finite"),
        ("max_force", math.inf, "finite"),
        ("max_force", "100", "number"),
        ("max_force", True, "number"),
        ("max_gap", 0.0, "> 0"),
        ("max_gap", 100.0, "<= 10"),
    ],
)
def test_bad_loop_settings_are_refused_with_a_reason(name, value, words):
    reason = validate_loop_setting(name, value)
    assert name in reason and words in reason
    with pytest.raises(ValueError, match=name):
        ControlLoop(ClockLaw(), **{name: value})


def test_good_loop_settings_pass():
    assert validate_loop_setting("max_force", 100) == ""
    assert validate_loop_setting("max_gap", 0.005) == ""


def test_counters_start_at_zero():
    assert LoopCounters().dropped == 0 and ControlLoop(ClockLaw()).counters == LoopCounters()


# --- simulate() runs the same loop -------------------------------------------------------------


def test_simulate_is_the_loop_stepped_against_the_model_with_lockstep_stamps():
    law_a, law_b = LAWS["pd"](), LAWS["pd"]()
    tr = simulate(law_a, duration=0.5, dt=1e-3)
    loop = ControlLoop(law_b)
    p, s, forces = CraneParams(), REST, []
    for k in range(501):
        f = loop.step(s, lockstep_stamp_ns(k, 1e-3)).force
        forces.append(f)
        s = rk4_step(s, f, 1e-3, p)
    assert list(tr.force) == forces
    assert lockstep_stamp_ns(0, 1e-3) == round(LOCKSTEP_T0 * 1e9)
    assert tr.counters.steps == 501 and tr.counters.dropped == 0


def test_simulate_before_step_changes_the_target_between_two_samples():
    tr = simulate(
        LAWS["pd"](),
        duration=8.0,
        target=0.0,
        before_step=lambda k, loop: loop.set_target(0.3) if k == 500 else None,
    )
    assert tr.target == 0.3
    assert max(abs(tr.x[:500])) == 0.0  # at rest on its target until the change
    # PD without friction compensation stops within f0rx / k_p of the target
    assert abs(tr.x[-1] - 0.3) < 4.4 / 40.0


def test_simulate_lets_a_law_bug_through():
    with pytest.raises(RuntimeError, match="bug"):
        simulate(ScriptedLaw([1.0, RuntimeError("bug")]), duration=0.01)
