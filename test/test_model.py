"""The crane model of paper eqs. (1)-(3): analytic checks of the integrator and physics."""

import math
import re
from dataclasses import fields

import pytest

from crane_sim.model import (
    PARAM_RANGES,
    PARAM_UNITS,
    REST,
    CraneParams,
    PayloadPulse,
    PlantState,
    accelerations,
    case3_disturbance,
    energy,
    friction,
    kick,
    rk4_step,
    small_angle_period,
    validate_params,
    wind_disturbance,
)

DT = 1e-3
FRICTIONLESS = CraneParams(friction_coulomb=0.0, friction_k_rx=0.0)


def run(state, p, seconds, force=0.0, f_d=0.0):
    for _ in range(round(seconds / DT)):
        state = rk4_step(state, force, DT, p, f_d)
    return state


def test_testbed_defaults_are_the_papers_section_iv():
    p = CraneParams()
    assert (p.trolley_mass, p.payload_mass, p.cable_length) == (7.0, 1.025, 0.75)
    assert (p.friction_coulomb, p.friction_epsilon, p.friction_k_rx) == (4.4, 0.01, -0.5)
    assert p.gravity == 9.81


def test_friction_is_eq_3():
    p = CraneParams()
    v = 0.3
    assert friction(v, p) == pytest.approx(4.4 * math.tanh(v / 0.01) + 0.5 * v * v)
    assert friction(-v, p) == pytest.approx(-friction(v, p))
    assert friction(0.0, p) == 0.0


def test_a_force_step_from_rest_first_accelerates_the_trolley_by_f_over_m_x():
    # The payload hangs back: at theta = 0 it carries none of the force at first.
    p = FRICTIONLESS
    a, alpha = accelerations(0.0, 0.0, 0.0, 10.0, p)
    assert a == pytest.approx(10.0 / p.trolley_mass, rel=1e-12)
    assert alpha == pytest.approx(-a / p.cable_length, rel=1e-12)


def test_the_swing_equation_uses_x_ddot_not_x_dot():
    # Paper eq. (2) prints x_dot; with x_dot it would swing a payload at constant speed.
    p = FRICTIONLESS
    _, alpha = accelerations(1.0, 0.0, 0.0, 0.0, p)
    assert alpha == 0.0


def test_small_angle_swing_period_with_a_free_trolley():
    p = FRICTIONLESS
    s = PlantState(0.0, 0.0, math.radians(0.5), 0.0)
    # time two successive downward zero crossings of theta
    t, crossings, prev = 0.0, [], s.theta
    while len(crossings) < 3:
        s = rk4_step(s, 0.0, DT, p)
        t += DT
        if prev > 0.0 >= s.theta:
            crossings.append(t - DT * s.theta / (s.theta - prev))
        prev = s.theta
    period = crossings[2] - crossings[1]
    expected = 2 * math.pi * math.sqrt(0.75 / 9.81) * math.sqrt(7.0 / 8.025)
    assert small_angle_period(p) == pytest.approx(expected, rel=1e-12)
    assert period == pytest.approx(expected, rel=2e-5)


def test_energy_is_conserved_without_force_and_friction():
    p = FRICTIONLESS
    s0 = PlantState(0.0, 0.4, math.radians(20.0), -0.5)
    e0 = energy(s0, p)
    s = run(s0, p, 10.0)
    assert abs(energy(s, p) - e0) / e0 < 1e-8


def test_friction_dissipates_energy():
    s0 = PlantState(0.0, 0.5, 0.0, 0.0)
    assert energy(run(s0, CraneParams(), 1.0), CraneParams()) < energy(s0, CraneParams())


def test_momentum_is_conserved_without_friction():
    # No external horizontal force: (m_x+m_p) x_dot + m_p l cos(th) th_dot is constant.
    p = FRICTIONLESS
    s = PlantState(0.0, 0.1, 0.3, 0.0)

    def momentum(st):
        return 8.025 * st.x_dot + 1.025 * 0.75 * math.cos(st.theta) * st.theta_dot

    m0 = momentum(s)
    assert momentum(run(s, p, 5.0)) == pytest.approx(m0, abs=1e-10)


def test_at_rest_with_no_force_nothing_moves():
    assert run(REST, CraneParams(), 1.0) == REST


def test_below_f0rx_the_tanh_friction_lets_the_trolley_creep_at_eps_atanh_f_over_f0():
    # eq. (3) has no true stiction: a force under f0rx balances friction at a creep speed
    # x_dot = eps * atanh(F / f0rx) (the quadratic term is negligible at mm/s).
    # The start excites a lightly damped swing that modulates x_dot: average over 10 s.
    p = CraneParams()
    s0 = run(REST, p, 2.0, force=3.0)
    s1 = run(s0, p, 10.0, force=3.0)
    assert (s1.x - s0.x) / 10.0 == pytest.approx(0.01 * math.atanh(3.0 / 4.4), rel=2e-3)


def test_wind_holds_the_payload_at_one_degree():
    d = wind_disturbance()
    assert d(7.999) == 0.0 and d(9.0) == 0.0 and d(8.5) > 0.0
    p = CraneParams()
    assert math.degrees(math.atan(d.force / (p.payload_mass * p.gravity))) == pytest.approx(1.0)


@pytest.mark.parametrize("cable_length", [0.6, 0.75, 1.5])
def test_the_case3_knock_sets_a_held_payload_swinging_at_one_degree(cable_length):
    # The trolley held still (a very heavy trolley), no friction: after the knock the
    # payload swings freely; its amplitude is what knock_force was designed for.
    p = CraneParams(trolley_mass=1000.0, cable_length=cable_length, friction_coulomb=0.0)
    p = p.with_(friction_k_rx=0.0)
    d = case3_disturbance(p)
    assert d(7.999) == 0.0 and d(8.1) == 0.0 and d(8.05) == pytest.approx(d.force)
    s, dt, peak = REST, 1e-4, 0.0  # at rest until the knock at 8 s
    for k in range(round(3.0 / dt)):
        t = 8.0 + k * dt
        s = rk4_step(s, 0.0, dt, p, d(t))
        if t > 8.1:
            peak = max(peak, abs(s.theta))
    assert math.degrees(peak) == pytest.approx(1.0, rel=2e-3)


def test_a_half_sine_pulse_is_a_half_sine_and_a_constant_one_constant():
    half = PayloadPulse(1.0, 3.0, 2.0, "half_sine")
    assert half(2.0) == pytest.approx(2.0) and half(1.5) == pytest.approx(
        2.0 * math.sin(math.pi / 4)
    )
    assert PayloadPulse(1.0, 3.0, 2.0)(1.5) == 2.0


def test_a_kick_changes_only_the_swing_rate():
    assert kick(REST, 0.2) == PlantState(0.0, 0.0, 0.0, 0.2)


@pytest.mark.parametrize(
    "field, value, reason",
    [
        ("cable_length", 0.0, "cable_length must be >= 0.05 and <= 20 m, got 0.0"),
        ("cable_length", -0.2, "cable_length must be >= 0.05 and <= 20 m, got -0.2"),
        ("payload_mass", 0.0, "payload_mass must be >= 0.01 and <= 1000 kg"),
        ("trolley_mass", -1.0, "trolley_mass must be >= 0.1 and <= 1000 kg"),
        ("trolley_mass", 1e-300, "trolley_mass must be >= 0.1 and <= 1000 kg, got 1e-300"),
        ("trolley_mass", 1e300, "trolley_mass must be >= 0.1 and <= 1000 kg, got 1e+300"),
        ("gravity", 1e-300, "gravity must be >= 0.1 and <= 30 m/s^2"),
        ("friction_epsilon", 0.0, "friction_epsilon must be >= 0.001 and <= 10 m/s"),
        ("friction_coulomb", -1.0, "friction_coulomb must be >= 0 and <= 1000 N"),
        ("friction_k_rx", 1e6, "friction_k_rx must be >= -1000 and <= 1000 N s^2/m^2"),
        ("gravity", math.nan, "gravity must be finite"),
        ("payload_mass", "heavy", "payload_mass must be a number"),
    ],
)
def test_invalid_parameters_are_refused_with_a_reason(field, value, reason):
    assert reason in validate_params({field: value})
    with pytest.raises(ValueError, match=re.escape(reason.split(",")[0])):
        CraneParams().with_(**{field: value})


def test_valid_parameters_pass():
    assert CraneParams().validate() == ""
    assert CraneParams().with_(payload_mass=2.05).payload_mass == 2.05


def test_every_physical_parameter_has_a_range_in_its_unit_that_holds_the_testbed():
    assert set(PARAM_RANGES) == set(PARAM_UNITS) == {f.name for f in fields(CraneParams)}
    testbed = CraneParams()
    for name, (lo, hi) in PARAM_RANGES.items():
        assert lo < hi and lo <= getattr(testbed, name) <= hi, name
        assert validate_params({name: lo}) == validate_params({name: hi}) == ""  # inclusive


@pytest.mark.parametrize(
    "state, force, f_d",
    [
        (PlantState(0.1, 0.3, 0.2, -0.4), 12.0, 0.0),
        (PlantState(-0.2, -0.05, -1.2, 2.0), -30.0, 0.7),
        (REST, 5.0, 0.0),
    ],
)
def test_rk4_is_fourth_order(state, force, f_d):
    """The one integrator: the local error of a step falls as dt^5 (halving dt divides it
    by ~32), measured against 1000 steps of dt/1000."""
    p = CraneParams(payload_mass=2.05)

    def error(h):
        fine = state
        for _ in range(1000):
            fine = rk4_step(fine, force, h / 1000, p, f_d)
        return max(
            abs(u - w) for u, w in zip(rk4_step(state, force, h, p, f_d), fine, strict=True)
        )

    assert 20.0 < error(0.04) / error(0.02) < 45.0
