"""The simulator's pure stepping class: hold, command timeout, disturbance, kick, reset."""

import itertools
import math
import re

import pytest

from crane_sim.model import (
    REST,
    CraneParams,
    PayloadPulse,
    PlantState,
    kick,
    rk4_step,
    simulate_open_loop,
)
from crane_sim.plant import Plant, SampleClock, SettleGate, validate_settings

DT = 1e-3
P = CraneParams()
SWINGING = PlantState(0.05, 0.1, 0.2, -0.3)


def samples(plant, n):
    """n samples from plant.advance(): [(state, effort), ...]."""
    out = []
    for _ in range(n):
        effort = plant.advance()
        out.append((plant.state, effort))
    return out


def test_the_first_sample_is_the_initial_state_with_zero_effort():
    plant = Plant(P, DT, SWINGING)
    plant.command(5.0)
    assert plant.advance() == 0.0
    assert plant.state == SWINGING
    assert plant.t == 0.0 and plant.steps == 0


def test_the_latest_force_is_held_over_each_step_like_the_offline_model():
    plant = Plant(P, DT, SWINGING, command_timeout=0.0)
    plant.advance()
    forces = [3.0] * 5 + [-2.0] * 7 + [0.5] * 4
    efforts, states = [], []
    for f in forces:
        plant.command(f)
        efforts.append(plant.advance())
        states.append(plant.state)
    assert efforts == forces
    assert states == simulate_open_loop(SWINGING, forces, DT, P)[1:]
    assert plant.t == pytest.approx(len(forces) * DT)


def test_a_command_is_held_for_several_steps_without_new_commands():
    plant = Plant(P, DT, REST, command_timeout=0.0)
    plant.advance()
    plant.command(4.0)
    assert [e for _, e in samples(plant, 30)] == [4.0] * 30


def test_no_command_yet_means_zero_force_and_a_timeout():
    plant = Plant(P, DT, REST)
    assert plant.timed_out and plant.command_age is None
    plant.advance()
    assert [e for _, e in samples(plant, 5)] == [0.0] * 5
    assert plant.state == REST


def test_after_command_timeout_the_applied_force_is_zero_until_a_new_command():
    # timeout 10.5 ms at dt = 1 ms: steps starting 0..10 ms after the command apply it
    plant = Plant(P, DT, REST, command_timeout=0.0105)
    plant.advance()
    plant.command(5.0)
    efforts = [e for _, e in samples(plant, 15)]
    assert efforts == [5.0] * 11 + [0.0] * 4
    assert plant.timed_out
    assert plant.command_age == pytest.approx(15 * DT)
    assert plant.held_force == 5.0  # held, but not applied
    plant.command(-1.0)
    assert not plant.timed_out
    assert plant.advance() == -1.0


def test_command_timeout_zero_disables_the_watchdog():
    plant = Plant(P, DT, REST, command_timeout=0.0)
    plant.advance()
    plant.command(2.0)
    assert [e for _, e in samples(plant, 1000)][-1] == 2.0
    assert not plant.timed_out


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_force_is_ignored_counted_and_never_reaches_the_model(bad):
    plant = Plant(P, DT, SWINGING, command_timeout=0.0105)
    plant.advance()
    plant.command(3.0)
    samples(plant, 4)
    assert plant.command(bad) is False
    assert plant.commands_ignored == 1 and plant.commands_received == 1
    assert plant.held_force == 3.0
    got = samples(plant, 10)
    assert [e for _, e in got] == [3.0] * 7 + [0.0] * 3  # the bad one did not refresh it
    expected = simulate_open_loop(SWINGING, [3.0] * 11 + [0.0] * 3, DT, P)[5:]
    assert [s for s, _ in got] == expected
    assert all(math.isfinite(v) for s, _ in got for v in s)


def test_the_disturbance_acts_on_the_steps_inside_its_window():
    pulse = PayloadPulse(start=0.0045, end=0.0095, force=2.0)  # steps 5..9 (t = k dt)
    plant = Plant(P, DT, REST, command_timeout=0.0, disturbance=pulse)
    plant.advance()
    active = []
    for _ in range(15):
        active.append(plant.disturbance_active())
        plant.advance()
    assert active == [5 <= k <= 9 for k in range(15)]
    f_d = [2.0 if 5 <= k <= 9 else 0.0 for k in range(15)]
    assert plant.state == simulate_open_loop(REST, [0.0] * 15, DT, P, f_d)[-1]
    assert plant.state.theta > 0.0  # pushed the payload forward


def test_the_disturbance_window_is_measured_from_the_last_reset():
    pulse = PayloadPulse(start=0.0045, end=0.0095, force=2.0)
    plant = Plant(P, DT, REST, command_timeout=0.0, disturbance=pulse)
    plant.advance()
    first = [s for s, _ in samples(plant, 15)]
    plant.reset()
    assert plant.advance() == 0.0 and plant.state == REST and plant.t == 0.0
    again = [s for s, _ in samples(plant, 15)]
    assert again == first
    assert plant.steps == 15 and plant.steps_total == 30


def test_a_kick_adds_kick_theta_dot_to_the_swing_rate_and_the_next_step_starts_there():
    plant = Plant(P, DT, SWINGING, kick_size=0.1, command_timeout=0.0)
    plant.advance()
    plant.command(1.0)
    samples(plant, 3)
    before = plant.state
    kicked = plant.kick()
    assert kicked == before._replace(theta_dot=before.theta_dot + 0.1)
    assert plant.advance() == 1.0
    assert plant.state == rk4_step(kick(before, 0.1), 1.0, DT, P)
    assert plant.kick(-0.25).theta_dot == pytest.approx(plant.state.theta_dot)
    with pytest.raises(ValueError, match="finite"):
        plant.kick(math.nan)


def test_reset_goes_back_to_the_initial_state_and_restarts_time_but_not_the_watchdog():
    plant = Plant(P, DT, SWINGING, command_timeout=0.0105)
    plant.advance()
    plant.command(5.0)
    samples(plant, 8)
    plant.reset()
    assert plant.state == SWINGING and plant.t == 0.0
    assert plant.advance() == 0.0 and plant.state == SWINGING
    # the command is 8 ms old: three more steps apply it, then the timeout
    assert [e for _, e in samples(plant, 5)] == [5.0] * 3 + [0.0] * 2


def test_a_new_initial_state_takes_effect_at_the_next_reset():
    plant = Plant(P, DT, REST)
    plant.advance()
    plant.initial = SWINGING
    plant.advance()
    assert plant.state == REST
    plant.reset()
    plant.advance()
    assert plant.state == SWINGING


def test_stop_applies_zero_force_for_the_final_sample():
    plant = Plant(P, DT, SWINGING, command_timeout=0.0)
    plant.advance()
    plant.command(7.0)
    samples(plant, 3)
    before = plant.state
    assert plant.stop() == 0.0
    assert plant.state == rk4_step(before, 0.0, DT, P)
    assert plant.advance() == 0.0  # stays at 0 N


def test_live_parameter_changes_apply_from_the_next_step():
    plant = Plant(P, DT, SWINGING, command_timeout=0.0)
    plant.advance()
    plant.set_params(payload_mass=2.05, cable_length=0.6)
    heavy = P.with_(payload_mass=2.05, cable_length=0.6)
    plant.advance()
    assert plant.state == rk4_step(SWINGING, 0.0, DT, heavy)


def test_an_invalid_parameter_change_is_refused_and_the_old_value_kept():
    plant = Plant(P, DT, REST)
    with pytest.raises(
        ValueError, match=re.escape("cable_length must be >= 0.05 and <= 20 m, got 0.0")
    ):
        plant.set_params(cable_length=0.0)
    assert plant.params.cable_length == 0.75


@pytest.mark.parametrize(
    "kwargs, reason",
    [
        ({"dt": 0.0}, "dt must be a finite time > 0 s"),
        ({"dt": math.nan}, "dt must be a finite time > 0 s"),
        ({"command_timeout": -0.1}, "command_timeout must be >= 0 and <= 10 s"),
        ({"initial": PlantState(0.0, 0.0, math.nan, 0.0)}, "initial_theta must be finite"),
        ({"params": CraneParams(cable_length=0.0)}, "cable_length must be >= 0.05 and <= 20 m"),
    ],
)
def test_the_plant_refuses_bad_construction_with_a_reason(kwargs, reason):
    with pytest.raises(ValueError, match=reason):
        Plant(**kwargs)


CURRENT = {"disturbance_start": 8.0, "disturbance_end": 9.0, "mode": "realtime"}


@pytest.mark.parametrize(
    "proposed, reason",
    [
        ({"cable_length": 0.0}, "cable_length must be >= 0.05 and <= 20 m, got 0.0"),
        ({"payload_mass": -1.0}, "payload_mass must be >= 0.01 and <= 1000 kg"),
        ({"rate": 0.0}, "rate must be >= 1 and <= 10000 Hz"),
        ({"rate": 1e9}, "rate must be >= 1 and <= 10000 Hz"),
        ({"rate": math.inf}, "rate must be finite"),
        ({"mode": "fast"}, "mode must be one of realtime, lockstep, got 'fast'"),
        ({"command_timeout": -1.0}, "command_timeout must be >= 0 and <= 10 s"),
        ({"max_catch_up": -1.0}, "max_catch_up must be >= 0 and <= 10 s"),
        ({"initial_theta": math.nan}, "initial_theta must be finite [rad]"),
        ({"disturbance_force": math.inf}, "disturbance_force must be finite [N]"),
        ({"disturbance_start": -1.0}, "disturbance_start must be >= 0 and <= 10000 s"),
        ({"initial_x": 50.0}, "initial_x must be >= -10 and <= 10 m, got 50.0"),
        ({"initial_theta": 4.0}, "initial_theta must be >= -3.14159 and <= 3.14159 rad"),
        (
            {"lockstep_min_subscribers": 101},
            "lockstep_min_subscribers must be an integer >= 0 and <= 100",
        ),
        ({"disturbance_end": 7.0}, "disturbance_end (7 s) must be >= disturbance_start (8 s)"),
        ({"disturbance_start": 20.0}, "disturbance_end (9 s) must be >= disturbance_start"),
        ({"kick_theta_dot": "big"}, "kick_theta_dot must be a number [rad/s]"),
        ({"lockstep_steps": -1}, "lockstep_steps must be an integer >= 0"),
        ({"ticks_per_step": 0}, "ticks_per_step must be an integer >= 1"),
    ],
)
def test_invalid_settings_are_refused_with_a_reason(proposed, reason):
    assert reason in validate_settings(proposed, CURRENT)


@pytest.mark.parametrize(
    "proposed",
    [
        {"cable_length": 0.6, "payload_mass": 2.05},
        {"disturbance_start": 20.0, "disturbance_end": 21.0},  # moved in one request
        {"disturbance_end": 8.0},  # an empty window is allowed
        {"mode": "lockstep", "lockstep_steps": 0, "command_timeout": 0.0},
        {"use_sim_time": True},  # not ours: accepted
    ],
)
def test_valid_settings_pass(proposed):
    assert validate_settings(proposed, CURRENT) == ""


# --- SampleClock: stamps and realtime deadlines --------------------------------------------

MS = 1_000_000  # [ns]


def test_stamps_are_k_dt_from_the_time_base_exactly():
    c = SampleClock(1000.0)
    assert [c.take() for _ in range(5)] == [0, MS, 2 * MS, 3 * MS, 4 * MS]
    c3 = SampleClock(3000.0)  # dt = 333333.33 ns: stamps never drift from k dt
    stamps = [c3.take() for _ in range(3001)]
    assert stamps[3000] == 1_000_000_000
    assert {b - a for a, b in itertools.pairwise(stamps)} == {333_333, 333_334}


def test_realtime_samples_are_due_on_their_deadlines():
    c = SampleClock(1000.0)
    c.start(mono_ns=10 * MS, stamp_ns=500 * MS)
    assert c.due(10 * MS) == 1
    assert c.take() == 500 * MS
    assert c.due(10 * MS + MS // 2) == 0  # half a step later: nothing due
    assert c.due(11 * MS) == 1
    assert c.take() == 501 * MS
    assert c.due(13 * MS + 200_000) == 2  # a late tick: samples 2 and 3
    assert [c.take(), c.take()] == [502 * MS, 503 * MS]
    assert c.overruns == 0 and c.max_late_ns == 1_200_000


def test_a_backlog_is_caught_up_a_few_steps_per_tick_with_unchanged_stamps():
    c = SampleClock(1000.0, max_catch_up_steps=250, steps_per_tick=4)
    c.start(0, 0)
    c.take()
    stamps, ticks = [], 0
    now = 100 * MS + 300_000  # a 100 ms pause: samples 1..100 are due
    while (n := c.due(now)) > 0:
        ticks += 1
        assert n <= 4
        stamps += [c.take() for _ in range(n)]
    assert stamps == [k * MS for k in range(1, 101)]
    assert ticks == 25 and c.overruns == 0 and c.skipped_steps == 0


def test_a_backlog_over_max_catch_up_is_skipped_and_the_stamps_jump_to_the_clock():
    c = SampleClock(1000.0, max_catch_up_steps=250, steps_per_tick=4)
    c.start(mono_ns=0, stamp_ns=1_000 * MS)
    for _ in range(3):
        c.due(c.offset_ns(c.n))
        c.take()
    pause_end = 400 * MS + 500_000  # samples 3..400 due: 398 > 250
    assert c.due(pause_end) == 1
    assert c.overruns == 1 and c.skipped_steps == 397
    assert c.take() == 1_000 * MS + pause_end  # the stamp tracks the clock again
    assert c.due(pause_end + MS - 1) == 0
    assert c.due(pause_end + MS) == 1
    assert c.take() == 1_000 * MS + pause_end + MS  # dt apart again


def test_the_sample_clock_refuses_a_bad_rate_and_an_unstarted_due():
    with pytest.raises(ValueError, match="rate must be a finite rate > 0 Hz"):
        SampleClock(0.0)
    with pytest.raises(RuntimeError, match="before start"):
        SampleClock(1000.0).due(0)


def test_answer_timing_measures_round_trips_and_counts_missed_updates():
    from crane_sim.plant import AnswerTiming

    t = AnswerTiming()
    t.published(0)
    t.answered(150_000)  # 150 us
    t.answered(160_000)  # a second command for the same sample is not a round trip
    t.published(1_000_000)
    t.published(2_000_000)  # the sample at 1 ms was never answered: one missed update
    t.answered(2_400_000)  # 400 us
    s = t.summary()
    assert (s["samples"], s["answers"], s["missed_updates"]) == (3, 2, 1)
    assert s["rtt_p50_us"] == 160.0  # upper edge of the 150-160 us bin
    assert s["rtt_p99_us"] == 410.0


def test_answer_timing_without_answers_reports_nan_not_zero():
    import math

    from crane_sim.plant import AnswerTiming

    assert math.isnan(AnswerTiming().percentile_us(50))


def test_the_match_gate_opens_only_after_the_match_held_for_the_settle_time():
    gate = SettleGate(0.25)
    assert not gate.update(False, 0.0)
    assert not gate.update(True, 1.0)  # matched: the wait begins
    assert not gate.update(True, 1.2)
    assert not gate.update(False, 1.3)  # lost again: start over
    assert not gate.update(True, 1.4)
    assert not gate.update(True, 1.64)
    assert gate.update(True, 1.65)  # held 0.25 s without a break
