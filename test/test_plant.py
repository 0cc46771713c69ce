"""The simulator's pure stepping class: hold, command timeout, disturbance, kick, reset."""

import math
import re

import pytest

from crane_sim.model import (
    PARAM_UNITS,
    REST,
    CraneParams,
    PayloadPulse,
    PlantState,
    kick,
    rk4_step,
    simulate_open_loop,
)
from crane_sim.plant import Plant
from crane_sim.settings import SETTINGS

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


def node_defaults(**changes):
    """The crane_sim node's parameter values at start (its tables' defaults), changed."""
    values = {s.name: s.default for s in SETTINGS}
    values.update({name: float(getattr(P, name)) for name in PARAM_UNITS})
    values.update(changes)
    return values


def test_the_plant_of_the_node_defaults_is_the_nominal_testbed_at_rest_at_1_khz():
    plant = Plant.from_settings(node_defaults())
    assert (plant.params, plant.dt, plant.initial, plant.command_timeout) == (P, DT, REST, 0.05)
    assert (plant.disturbance, plant.kick_size) == (PayloadPulse(8.0, 9.0, 0.0), 0.1)
    with pytest.raises(ValueError, match=re.escape("cable_length must be >= 0.05")):
        Plant.from_settings(node_defaults(cable_length=0.0))


def test_live_settings_reach_the_plant_and_a_new_initial_state_waits_for_the_reset():
    values = node_defaults()
    plant = Plant.from_settings(values)
    changed = {"payload_mass": 2.05, "initial_x": 0.2, "disturbance_force": 0.5}
    changed |= {"command_timeout": 0.0, "kick_theta_dot": -0.2}
    values.update(changed)
    plant.apply_settings(changed, values)
    assert plant.params == P.with_(payload_mass=2.05)
    assert plant.disturbance == PayloadPulse(8.0, 9.0, 0.5)
    assert (plant.command_timeout, plant.kick_size) == (0.0, -0.2)
    assert plant.state == REST and plant.initial == PlantState(0.2, 0.0, 0.0, 0.0)
    plant.reset()
    assert plant.state == PlantState(0.2, 0.0, 0.0, 0.0)
