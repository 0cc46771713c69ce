"""Unit tests of the pure control laws (no ROS): gains, records, signs, integrators."""

from __future__ import annotations

import itertools
import math
import random
import re

import numpy as np
import pytest

from crane_control.laws import LAWS, APDSMCLaw, ECCLaw, LQRLaw, PDLaw, SMCLaw
from crane_control.laws.lqr import care_gains, linearised_model, lqr_gains
from crane_control.loop import ControlLoop
from crane_control.simulate import simulate
from crane_sim.model import REST, CraneParams, PlantState, accelerations, friction, rk4_step

NOMINAL = CraneParams()
FRICTIONLESS = CraneParams(friction_coulomb=0.0, friction_k_rx=0.0)
MOVING = PlantState(0.31, 0.22, 0.07, -0.4)  # [m, m/s, rad, rad/s], a state mid-move
ALL = sorted(LAWS)
UNIT_SUFFIXES = ("_m", "_mps", "_rads", "_kg", "_n", "_ns2pm2")


def started(cls, state=REST, target=0.6, **gains):
    law = cls(gains or None)
    law.reset(state, target)
    return law


# --- gains: schema and validation ---------------------------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_registry_names_match_the_law_names(name):
    assert LAWS[name].name == name


@pytest.mark.parametrize("name", ALL)
def test_default_gains_are_valid(name):
    assert LAWS[name].validate(LAWS[name].default_gains()) == ""


def _scalar_gain_with_positive_lower_bound(cls):
    for g in cls.GAINS:
        if g.type == "double" and g.lo >= 0.0 and g.name != "transfer_tau":
            return g
    raise AssertionError(f"{cls.name} has no non-negative scalar gain")


@pytest.mark.parametrize("name", ALL)
def test_a_negative_gain_is_rejected_with_a_reason_naming_it(name):
    cls = LAWS[name]
    g = _scalar_gain_with_positive_lower_bound(cls)
    reason = cls.validate({g.name: -1.0})
    assert reason.startswith(g.name) and g.unit in reason


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "50", True, None])
def test_non_finite_or_non_numeric_gains_are_rejected(name, bad):
    cls = LAWS[name]
    for g in cls.GAINS:
        if g.type == "bool":
            continue  # True is an option's value; the options' own test is below
        value = [bad] * g.length if g.length else bad
        assert cls.validate({g.name: value}) != "", (g.name, bad)


@pytest.mark.parametrize("name", ALL)
def test_an_unknown_gain_is_rejected(name):
    assert "no gain" in LAWS[name].validate({"k_nonexistent": 1.0})


def test_apdsmc_k_p_zero_and_negative_rejected_integer_accepted():
    assert "k_p must be > 0" in APDSMCLaw.validate({"k_p": 0.0})
    assert "k_p must be > 0" in APDSMCLaw.validate({"k_p": -50.0})
    assert APDSMCLaw.validate({"k_p": 50}) == ""


def test_apdsmc_sigma_must_be_three_positive_elements():
    assert APDSMCLaw.validate({"sigma": [20.0, 20.0]}).startswith("sigma must have 3")
    assert APDSMCLaw.validate({"sigma": 20.0}).startswith("sigma must be a list")
    assert "sigma must be >" in APDSMCLaw.validate({"sigma": [20.0, 0.0, 20.0]})
    assert APDSMCLaw.validate({"sigma": [1.0, 2.0, 3.0]}) == ""


@pytest.mark.parametrize(("cls", "option"), [(APDSMCLaw, "use_sign"), (LQRLaw, "synthesize")])
def test_options_are_booleans_and_the_old_zero_or_one_is_refused_with_a_hint(cls, option):
    assert cls.validate({option: True}) == "" and cls.validate({option: False}) == ""
    for old in (0.0, 1.0, 0.5, 1, "true", None):
        assert cls.validate({option: old}) == (
            f"{option} is a boolean: true or false, got {old!r}"
        ), old
    assert cls.default_gains()[option] is False and cls({option: True}).gains[option] is True


def test_smc_alpha_21_must_not_be_positive():
    # l - alpha_21 cos(theta) must stay away from 0 (decision 3 of SMCLaw)
    assert SMCLaw.validate({"alpha_21": 0.2}) != ""


@pytest.mark.parametrize("name", ALL)
def test_a_rejected_set_gains_raises_and_keeps_the_old_gains_and_force(name):
    law = started(LAWS[name])
    f_before = law.update(MOVING, 0.0)
    before = dict(law.gains)
    g = _scalar_gain_with_positive_lower_bound(LAWS[name])
    with pytest.raises(ValueError, match=g.name):
        law.set_gains({g.name: -1.0})
    assert law.gains == before
    assert law.update(MOVING, 0.0) == f_before


@pytest.mark.parametrize(
    ("cls", "gain", "value"),
    [
        (APDSMCLaw, "k_p", 40.0),
        (APDSMCLaw, "k_s", 3.0),
        (LQRLaw, "k3", -2.0),
        (ECCLaw, "lambda_theta", 4.0),
        (SMCLaw, "lambda_11", 2.0),
        (PDLaw, "k_d", 5.0),
    ],
)
def test_a_valid_gain_change_changes_the_next_force(cls, gain, value):
    law = started(cls)
    f0 = law.update(MOVING, 0.0)
    law.set_gains({gain: value})
    assert law.gains[gain] == value
    assert law.update(MOVING, 0.0) != pytest.approx(f0)


# --- records ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_record_labels_are_unique_snake_case_with_a_unit_and_match_the_record(name):
    law = started(LAWS[name])
    law.update(MOVING, 1e-3)
    labels = law.labels
    assert len(set(labels)) == len(labels)
    for lab in labels:
        assert re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", lab), lab
        assert lab.endswith(UNIT_SUFFIXES), lab
    rec = law.record()
    assert len(rec) == len(labels)
    assert all(isinstance(v, float) and math.isfinite(v) for v in rec)


@pytest.mark.parametrize("name", ALL)
def test_forces_are_finite_over_random_states(name):
    rng = random.Random(7)
    law = started(LAWS[name])
    for _ in range(2000):
        st = PlantState(
            rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-1.2, 1.2), rng.uniform(-5, 5)
        )
        assert math.isfinite(law.update(st, rng.choice([0.0, 1e-3, 5e-3])))


@pytest.mark.parametrize("name", ALL)
def test_at_rest_on_the_target_every_law_applies_zero_force(name):
    at_target = PlantState(0.6, 0.0, 0.0, 0.0)
    law = started(LAWS[name], at_target, 0.6)
    assert law.update(at_target, 0.0) == pytest.approx(0.0, abs=1e-12)
    assert law.update(at_target, 1e-3) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("name", ALL)
def test_update_with_dt_zero_changes_no_state(name):
    law = started(LAWS[name])
    law.update(MOVING, 1e-3)
    f = law.update(MOVING, 0.0)
    rec = law.record()
    assert law.update(MOVING, 0.0) == f and law.record() == rec


# --- APD-SMC ------------------------------------------------------------------------------


def test_apdsmc_first_force_carries_the_initial_condition_of_eq_29():
    # int(s) = e_xi - alpha*theta = x0 - p_d - alpha*theta0 (int(theta)(0) = 0 at rest):
    # at rest with theta0 = 0.05 rad, s = 0 so F = -k_p (x0 - p_d - alpha theta0) - k_s*0.
    x0, th0 = -0.3, 0.05
    law = started(APDSMCLaw, PlantState(x0, 0.0, th0, 0.0), 0.6)
    f = law.update(PlantState(x0, 0.0, th0, 0.0), 0.0)
    rec = dict(zip(law.labels, law.record(), strict=True))
    s = 0.0 - 8.0 * th0
    assert rec["s_mps"] == pytest.approx(s)
    assert rec["int_s_m"] == pytest.approx(x0 - 0.6 - 10.0 * th0)
    assert rec["e_xi_m"] == pytest.approx(x0 - 0.6)
    assert f == pytest.approx(-6.0 * s - 50.0 * (x0 - 0.6 - 10.0 * th0) - 10.0 * math.tanh(s))


def test_apdsmc_int_theta_starts_at_minus_l_theta_dot_plus_x_dot_over_g():
    law = started(APDSMCLaw, MOVING)
    law.update(MOVING, 0.0)
    rec = dict(zip(law.labels, law.record(), strict=True))
    expect = -(0.75 * MOVING.theta_dot + MOVING.x_dot) / 9.81
    assert rec["int_theta_rads"] == pytest.approx(expect, rel=1e-12)


def test_apdsmc_int_theta_is_the_trapezoidal_integral_of_theta():
    law = started(APDSMCLaw)
    dt, th = 1e-3, [0.0, 0.01, 0.03, 0.02, -0.01]
    for k, v in enumerate(th):
        law.update(PlantState(0.0, 0.0, v, 0.0), dt if k else 0.0)
    expect = sum(0.5 * dt * (a + b) for a, b in itertools.pairwise(th))
    assert dict(zip(law.labels, law.record(), strict=True))["int_theta_rads"] == pytest.approx(
        expect, rel=1e-12
    )


def test_with_p_hat_equal_to_p_the_adaptive_term_cancels_the_modelled_drift_of_eq_14():
    # Decision 1: P_hat estimates P = [m_x + m_p, f0rx, k_rx] itself. With P_hat = P the
    # term -omega^T P_hat must equal (gamma + alpha)(m_x + m_p) theta_dot + f_rx, the
    # negative of the left side of (14).
    p = NOMINAL
    P = (p.trolley_mass + p.payload_mass, p.friction_coulomb, p.friction_k_rx)
    zero = started(APDSMCLaw)
    est = started(APDSMCLaw)
    est.set_p_hat(P)
    diff = est.update(MOVING, 0.0) - zero.update(MOVING, 0.0)
    expect = (8.0 + 10.0) * P[0] * MOVING.theta_dot + friction(MOVING.x_dot, p)
    assert diff == pytest.approx(expect, rel=1e-12)


def test_p_hat_update_is_plus_sigma_inverse_omega_s_dt():
    law = started(APDSMCLaw, sigma=[2.0, 4.0, 5.0])
    dt = 1e-3
    law.update(MOVING, dt)
    _, v, th, w = MOVING
    s = v - 8.0 * th - 10.0 * w
    omega = (-(18.0) * w, -math.tanh(v / 0.01), abs(v) * v)
    assert law.p_hat == pytest.approx(
        tuple(dt * om * s / sg for om, sg in zip(omega, (2.0, 4.0, 5.0), strict=True)),
        rel=1e-12,
    )


def test_p_hat_is_bounded_by_p_hat_limit_and_never_nan():
    law = started(APDSMCLaw, sigma=[1e-6] * 3, p_hat_limit=[3.0, 2.0, 1.0])
    rng = random.Random(3)
    for _ in range(500):
        st = PlantState(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-1, 1), 20.0)
        assert math.isfinite(law.update(st, 1e-3))
        assert all(abs(v) <= lim for v, lim in zip(law.p_hat, (3.0, 2.0, 1.0), strict=True))
    law.update(PlantState(0.0, math.nan, 0.0, math.inf), 1e-3)
    assert all(math.isfinite(v) for v in law.p_hat)
    law.set_gains({"p_hat_limit": [0.5, 0.5, 0.5]})  # a tighter bound applies at once
    assert all(abs(v) <= 0.5 for v in law.p_hat)


@pytest.mark.parametrize("cls", [APDSMCLaw, ECCLaw])
def test_a_non_finite_sample_does_not_poison_the_integrators(cls):
    a, b = started(cls), started(cls)
    good = [PlantState(0.01 * k, 0.1, 0.02 * math.sin(k), 0.1) for k in range(5)]
    for k, st in enumerate(good[:3]):
        a.update(st, 1e-3 if k else 0.0)
        b.update(st, 1e-3 if k else 0.0)
    assert not math.isfinite(b.update(PlantState(math.nan, 0.1, math.nan, 0.1), 0.0))
    for st in good[3:]:
        fa, fb = a.update(st, 1e-3), b.update(st, 1e-3)
    assert fb == pytest.approx(fa, rel=1e-12)


def test_use_sign_replaces_tanh_by_sign_in_eq_17():
    tanh_law, sign_law = started(APDSMCLaw), started(APDSMCLaw, use_sign=True)
    s = MOVING.x_dot - 8.0 * MOVING.theta - 10.0 * MOVING.theta_dot
    diff = sign_law.update(MOVING, 0.0) - tanh_law.update(MOVING, 0.0)
    assert diff == pytest.approx(-10.0 * (math.copysign(1.0, s) - math.tanh(s)), rel=1e-12)


@pytest.mark.parametrize("cls", [APDSMCLaw, ECCLaw])
def test_set_target_keeps_the_integrators_and_steps_the_force_by_k_p_times_the_change(cls):
    law = started(cls)
    for k in range(50):
        law.update(PlantState(0.002 * k, 0.1, 0.01, 0.05), 1e-3 if k else 0.0)
    st = PlantState(0.1, 0.1, 0.01, 0.05)
    f_old = law.update(st, 0.0)
    rec_old = dict(zip(law.labels, law.record(), strict=True))
    law.set_target(st, 0.9)
    f_new = law.update(st, 0.0)
    rec_new = dict(zip(law.labels, law.record(), strict=True))
    assert rec_new["int_theta_rads"] == rec_old["int_theta_rads"]
    if cls is APDSMCLaw:
        assert law.p_hat != (0.0, 0.0, 0.0)
        assert [rec_new[k] for k in rec_new if k.startswith("P_hat")] == [
            rec_old[k] for k in rec_old if k.startswith("P_hat")
        ]
    assert f_new - f_old == pytest.approx(law.gains["k_p"] * 0.3, rel=1e-9)


# --- bumpless transfer ----------------------------------------------------------------------


MS = 1_000_000  # [ns]
T0 = 1_000 * MS  # [ns] a first stamp


def _switched_loop(name, **gains):
    """A loop that sent a softer LQR's force at MOVING, then switched to ``name``; that
    last force."""
    loop = ControlLoop(LQRLaw({"k1": 20.0}), target=0.6)
    last = loop.step(MOVING, T0).force
    loop.switch_law(LAWS[name](gains or None))
    return loop, last


@pytest.mark.parametrize("name", ALL)
def test_a_switch_makes_the_first_force_the_last_force_then_the_bias_fades(name):
    loop, last = _switched_loop(name)
    plain = started(LAWS[name], MOVING)  # the new law as a new move, without the loop
    bias0 = loop.transfer_bias
    assert bias0 == pytest.approx(last - plain.update(MOVING, 0.0), abs=1e-12)
    assert bias0 != 0.0
    tau = loop.law.gains["transfer_tau"]
    for k in range(1, 101):
        r = loop.step(MOVING, T0 + k * MS)
        expected = plain.update(MOVING, 1e-3) + bias0 * math.exp(-k * 1e-3 / tau)
        assert r.force_raw == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert loop.transfer_bias == pytest.approx(bias0 * math.exp(-0.1 / tau), rel=1e-9)
    assert loop.labels == (*LAWS[name].labels, "f_transfer_n")
    assert loop.record() == (*loop.law.record(), loop.transfer_bias)


@pytest.mark.parametrize("name", ALL)
def test_a_switch_with_transfer_tau_zero_is_a_plain_start(name):
    loop, _ = _switched_loop(name, transfer_tau=0.0)
    plain = started(LAWS[name], MOVING)
    plain.update(MOVING, 0.0)
    assert loop.transfer_bias == 0.0
    assert loop.step(MOVING, T0 + MS).force_raw == plain.update(MOVING, 1e-3)


def test_a_new_move_clears_the_transfer_bias():
    loop, _ = _switched_loop("pd")
    assert loop.transfer_bias != 0.0
    loop.restart()
    r = loop.step(MOVING, T0 + MS)
    assert loop.transfer_bias == 0.0 and loop.record()[-1] == 0.0
    assert r.force_raw == started(PDLaw, MOVING).update(MOVING, 0.0)


def _switch_run(to, transfer_tau, at=1500):
    """LQR drives from rest; at sample ``at`` (mid-move) the loop switches to ``to``."""

    def before(k, loop):
        if k == at:
            loop.switch_law(LAWS[to]({"transfer_tau": transfer_tau}))

    return simulate(LQRLaw(), NOMINAL, 15.0, before_step=before), at


@pytest.mark.parametrize("to", ["apdsmc", "ecc", "smc"])
def test_a_law_switch_mid_move_is_bumpless_and_still_reaches_the_target(to):
    tr, k = _switch_run(to, 0.5)
    jump = abs(tr.force[k] - tr.force[k - 1])
    naive, _ = _switch_run(to, 0.0)
    naive_jump = abs(naive.force[k] - naive.force[k - 1])
    assert jump < 0.5, jump  # one sample's change of state, not the difference of laws
    assert naive_jump > 5 * jump  # what the transfer bias removes
    assert tr.law == to
    assert abs(tr.x[-1] - 0.6) < 0.02


# --- LQR ----------------------------------------------------------------------------------


def test_care_scalar_case_has_the_closed_form_gain():
    # dz/dt = a z + b u, cost q z^2 + r u^2: X = r (a + sqrt(a^2 + b^2 q / r)) / b^2.
    a, b, q, r = 0.7, 2.0, 3.0, 0.5
    K, X = care_gains([[a]], [[b]], [[q]], [[r]])
    x_exact = r * (a + math.sqrt(a * a + b * b * q / r)) / (b * b)
    assert X[0, 0] == pytest.approx(x_exact, rel=1e-10)
    assert K[0, 0] == pytest.approx(b * x_exact / r, rel=1e-10)


def test_care_double_integrator_has_the_closed_form_gain():
    # x'' = u, Q = diag(q1, q2), R = r: K = [sqrt(q1/r), sqrt(q2/r + 2 sqrt(q1/r))].
    q1, q2, r = 4.0, 1.0, 0.25
    K, _ = care_gains([[0, 1], [0, 0]], [[0], [1]], np.diag([q1, q2]), [[r]])
    k1 = math.sqrt(q1 / r)
    assert K.ravel() == pytest.approx([k1, math.sqrt(q2 / r + 2 * k1)], rel=1e-10)


def test_lqr_gains_solve_the_riccati_equation_and_stabilise_the_linearised_crane():
    Q, R = np.diag([100.0, 10.0, 100.0, 1.0]), 0.1
    k = np.array(lqr_gains(NOMINAL, np.diag(Q), R))
    A, B = linearised_model(NOMINAL)
    _, X = care_gains(A, B, Q, [[R]])
    residual = A.T @ X + X @ A - X @ B @ B.T @ X / R + Q
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(X))
    assert np.all(np.linalg.eigvals(A - B @ k[None, :]).real < 0)
    assert k[2] < 0 and k[3] < 0  # the swing gains take the sign Table I gives them


def test_table_i_lqr_gains_stabilise_the_linearised_crane():
    A, B = linearised_model(NOMINAL)
    K = np.array([[35.0, 20.0, -10.0, -5.4]])
    assert np.all(np.linalg.eigvals(A - B @ K).real < 0)


def test_linearised_model_matches_the_nonlinear_accelerations_near_rest():
    A, B = linearised_model(FRICTIONLESS)
    th, F = 1e-4, 0.3
    a, al = accelerations(0.0, th, 0.0, F, FRICTIONLESS)
    z_dot = A @ np.array([0.0, 0.0, th, 0.0]) + B.ravel() * F
    assert (a, al) == pytest.approx((z_dot[1], z_dot[3]), rel=1e-6)


def test_synthesize_uses_the_riccati_gains_of_the_nominal_plant():
    law = LQRLaw({"synthesize": True, "q_x": 50.0, "r": 0.2})
    expect = lqr_gains(NOMINAL, [50.0, 10.0, 100.0, 1.0], 0.2)
    assert law.effective_gains == pytest.approx(expect, rel=1e-12)
    law.set_plant(CraneParams(payload_mass=2.0))
    assert law.effective_gains != pytest.approx(expect)
    law.set_gains({"synthesize": False})
    assert law.effective_gains == (35.0, 20.0, -10.0, -5.4)


@pytest.mark.parametrize("cls", [LQRLaw, ECCLaw, SMCLaw])
def test_friction_compensation_uses_the_nominal_plant(cls):
    plant = CraneParams(friction_coulomb=2.0, friction_k_rx=-1.0)
    law = cls(None, plant)
    law.reset(MOVING, 0.6)
    law.update(MOVING, 0.0)
    rec = dict(zip(law.labels, law.record(), strict=True))
    assert rec["f_rx_n"] == pytest.approx(friction(MOVING.x_dot, plant), rel=1e-12)


def test_lqr_is_eq_33():
    law = started(LQRLaw)
    x, v, th, w = MOVING
    expect = -35 * (x - 0.6) - 20 * v + 10 * th + 5.4 * w + friction(v, NOMINAL)
    assert law.update(MOVING, 0.0) == pytest.approx(expect, rel=1e-12)


# --- ECC ----------------------------------------------------------------------------------


def test_ecc_is_eq_34_with_int_xi_carrying_the_initial_position():
    st = PlantState(0.2, 0.0, 0.03, 0.1)
    law = started(ECCLaw, st)
    f = law.update(st, 0.0)
    I0 = -(0.75 * 0.1) / 9.81  # int(theta) anchored (decision 2)
    int_xi = 0.2 - 8.0 * I0
    xi = 0.0 - 8.0 * 0.03
    expect = -20.0 * (int_xi - 0.6) - 6.0 * xi + 8.0 * 8.025 * 0.1 + friction(0.0, NOMINAL)
    assert f == pytest.approx(expect, rel=1e-12)


# --- SMC ----------------------------------------------------------------------------------


def _s11(st, target=0.6, l11=1.2, l21=-2.5, a21=-0.3):
    return st.x_dot + l11 * (st.x - target) + a21 * st.theta_dot + l21 * st.theta


def _s11_dot(st, force, plant):
    a, al = accelerations(st.x_dot, st.theta, st.theta_dot, force, plant)
    return a + 1.2 * st.x_dot - 0.3 * al - 2.5 * st.theta_dot


SMC_STATES = [
    MOVING,
    PlantState(-0.4, -0.3, -0.5, 1.2),
    PlantState(0.6, 0.0, 0.9, 0.0),
    PlantState(1.5, 0.8, -1.2, -2.0),
]


@pytest.mark.parametrize("plant", [FRICTIONLESS, NOMINAL], ids=["frictionless", "nominal"])
@pytest.mark.parametrize("st", SMC_STATES)
def test_smc_equivalent_control_gives_s11_dot_equal_minus_k_s_tanh_s11(plant, st):
    law = SMCLaw(None, plant)  # the nominal model is the plant: exact cancellation
    law.reset(st, 0.6)
    F = law.update(st, 0.0)
    assert _s11_dot(st, F, plant) == pytest.approx(-1.3 * math.tanh(_s11(st)), abs=1e-12)


@pytest.mark.parametrize("st", SMC_STATES)
def test_smc_property_holds_by_finite_differences_on_the_integrated_model(st):
    law = SMCLaw(None, FRICTIONLESS)
    law.reset(st, 0.6)
    F = law.update(st, 0.0)
    h = 1e-4  # central difference along the trajectory with F held: error O(h^2)
    fd = (_s11(rk4_step(st, F, h, FRICTIONLESS)) - _s11(rk4_step(st, F, -h, FRICTIONLESS))) / (
        2 * h
    )
    assert fd == pytest.approx(-1.3 * math.tanh(_s11(st)), abs=1e-6)


def smc_as_printed(st, target=0.6, p=NOMINAL, l11=1.2, l21=-2.5, a21=-0.3, ks=1.3):
    """Eq. (36) exactly as printed: +c k_s tanh(s11), no friction compensation."""
    mx, mp, l, g = p.trolley_mass, p.payload_mass, p.cable_length, p.gravity
    sn, cs = math.sin(st.theta), math.cos(st.theta)
    c = (mx + mp * sn * sn) * l / (l - a21 * cs)
    s11 = _s11(st, target, l11, l21, a21)
    return (
        c * ks * math.tanh(s11)
        - mp * sn * (g * cs + l * st.theta_dot**2)
        - c * (l11 * st.x_dot + l21 * st.theta_dot - a21 * g / l * sn)
    )


@pytest.mark.parametrize("st", SMC_STATES)
def test_smc_as_printed_gives_s11_dot_equal_plus_k_s_tanh_s11(st):
    # The sign error of (36): the surface repels.
    F = smc_as_printed(st, p=FRICTIONLESS)
    assert _s11_dot(st, F, FRICTIONLESS) == pytest.approx(1.3 * math.tanh(_s11(st)), abs=1e-12)


def test_smc_differs_from_the_printed_law_only_by_the_reaching_sign_and_friction():
    law = started(SMCLaw, MOVING)
    st = MOVING
    sn, cs = math.sin(st.theta), math.cos(st.theta)
    c = (7.0 + 1.025 * sn * sn) * 0.75 / (0.75 + 0.3 * cs)
    reaching = c * 1.3 * math.tanh(_s11(st))
    expect = smc_as_printed(st) - 2 * reaching + friction(st.x_dot, NOMINAL)
    assert law.update(st, 0.0) == pytest.approx(expect, rel=1e-12)


@pytest.mark.parametrize("name", ALL)
def test_a_reset_at_a_non_finite_state_does_not_stick(name):
    law = started(LAWS[name], PlantState(math.nan, math.inf, math.nan, -math.inf))
    for k in range(3):
        assert math.isfinite(law.update(MOVING, 1e-3 if k else 0.0))
    assert all(math.isfinite(v) for v in law.record())
