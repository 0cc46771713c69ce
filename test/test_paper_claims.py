"""The paper's Section IV claims, checked in closed loop on the simulated testbed (no ROS).

Every law runs with the Table I gains and the *nominal* plant as its model; the simulator
runs the case's plant. Where a claim does not hold in simulation the test states what is
true instead, and docs/laws.md says why (see "Which claims hold").
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from crane_control.laws import LAWS, PAPER_LAWS, APDSMCLaw, ControlLaw, ECCLaw
from crane_control.metrics import metrics_of_trajectory
from crane_control.scenarios import CASES as SCENARIOS
from crane_control.simulate import simulate
from crane_sim.model import (
    REST,
    CraneParams,
    PayloadPulse,
    PlantState,
    case3_disturbance,
    wind_disturbance,
)

NOMINAL = CraneParams()
TARGET = 0.6  # p_d [m]
TOL = 0.02  # [m] acceptance: 0.6 m +- 2 cm (DESIGN.md: Coulomb friction dead band)
DURATION = 20.0  # [s]

CASES = {
    # name: (simulated plant, payload disturbance) -- the laws keep NOMINAL
    name: (CraneParams(**case.plant_changes), case.disturbance)
    for name, case in SCENARIOS.items()
}

STARTS = {
    "rest_at_0": REST,
    "rest_at_-0.3": PlantState(-0.3, 0.0, 0.0, 0.0),
    "at_0.2_swinging_5deg": PlantState(0.2, 0.0, math.radians(5.0), 0.0),
    "moving": PlantState(0.1, 0.2, 0.0, 0.3),
}


@functools.cache
def run(law: str, case: str = "nominal", start: str = "rest_at_0"):
    plant, disturbance = CASES[case]
    tr = simulate(
        LAWS[law](None, NOMINAL),
        plant,
        DURATION,
        start=STARTS[start],
        target=TARGET,
        payload_force=disturbance,
    )
    return tr, metrics_of_trajectory(tr)


# --- positioning --------------------------------------------------------------------------


@pytest.mark.parametrize("start", STARTS)
@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_law_brings_the_trolley_to_0_6_m_within_2_cm(law, start):
    tr, m = run(law, "nominal", start)
    assert abs(m["final_error_m"]) < TOL, m
    assert abs(tr.x_dot[-1]) < 0.01
    assert m["max_swing_deg"] < 20.0


@pytest.mark.parametrize("law", ["lqr", "ecc", "smc"])
def test_laws_with_friction_compensation_end_within_a_millimetre(law):
    for start in STARTS:
        assert abs(run(law, "nominal", start)[1]["final_error_m"]) < 1e-3


def test_apdsmc_ends_a_few_millimetres_beyond_the_target_friction_dead_band():
    # DESIGN.md: k_p acts on int(s) = e_xi - alpha*theta, so the trolley stops (creeps)
    # within about f0rx/k_p of p_d. Measured: +6.5 mm from rest.
    err = run("apdsmc")[1]["final_error_m"]
    assert 0.0 < err < 0.015


def test_apdsmc_int_theta_anchor_makes_a_moving_start_reach_the_target():
    # Decision 3 of APDSMCLaw: with int(theta)(0) = 0 instead of -(l th' + x')/g the
    # trolley comes to rest near p_d + gamma (l th'(0) + x'(0))/g.
    st = STARTS["moving"]
    offset = 8.0 * (0.75 * st.theta_dot + st.x_dot) / 9.81  # 0.35 m

    class Unanchored(APDSMCLaw):
        @staticmethod
        def start(state, target, c):
            return (0.0, *APDSMCLaw.start(state, target, c)[1:])  # int(theta)(0) = 0

    tr = simulate(Unanchored(), NOMINAL, DURATION, start=st, target=TARGET)
    assert tr.x[-1] - TARGET == pytest.approx(offset, abs=0.03)
    assert abs(run("apdsmc", "nominal", "moving")[1]["final_error_m"]) < TOL


# --- nominal plant: swing ------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("other", [law for law in PAPER_LAWS if law != "apdsmc"])
def test_apdsmc_has_a_smaller_maximum_swing_than_the_other_paper_laws(case, other):
    # The paper's claim (Figs. 3-6), on every case: it holds.
    assert run("apdsmc", case)[1]["max_swing_deg"] < run(other, case)[1]["max_swing_deg"]


def test_apdsmc_leaves_almost_no_residual_swing():
    m = run("apdsmc")[1]
    assert m["residual_swing_deg"] < 0.5
    tr = run("apdsmc")[0]
    assert np.max(np.abs(np.degrees(tr.theta[tr.t >= 10.0]))) < 0.05


def test_residual_swing_is_small_for_every_paper_law_not_only_apdsmc():
    # What is true instead of the paper's contrast (residual swing for LQR and ECC): on the
    # model all four paper laws leave well under 1 deg once the trolley has stopped.
    for law in PAPER_LAWS:
        assert run(law)[1]["residual_swing_deg"] < 1.0, law


def test_the_pd_baseline_without_friction_compensation_leaves_a_residual_swing():
    # Its swing forces (|k_theta theta| < f0rx) cannot move the trolley through the
    # Coulomb friction, so nothing damps the pendulum but the slow creep.
    assert run("pd")[1]["residual_swing_deg"] > 2.0


def test_arrival_in_about_6_s_holds_for_lqr_and_smc_not_for_apdsmc():
    # Paper: "all the four controllers can push the trolley to reach the destination in
    # about 6 s". With the 2 % band (12 mm) LQR and SMC settle in < 6 s; APD-SMC
    # overshoots by ~4 cm and creeps back through its friction dead band (~14 s).
    assert run("lqr")[1]["settling_time_s"] < 6.0
    assert run("smc")[1]["settling_time_s"] < 6.0
    m = run("apdsmc")[1]
    assert m["settling_time_s"] > 6.0
    assert 0.02 < m["overshoot_m"] < 0.06


# --- Cases 1 and 2: robustness to the plant ------------------------------------------------


@pytest.mark.parametrize("case", ["heavy_payload", "short_cable"])
def test_apdsmc_positioning_and_swing_barely_change_with_payload_or_cable(case):
    nom, m = run("apdsmc")[1], run("apdsmc", case)[1]
    assert abs(m["final_error_m"]) < TOL
    assert abs(m["final_error_m"] - nom["final_error_m"]) < 0.002
    assert abs(m["max_swing_deg"] - nom["max_swing_deg"]) < 0.1 * nom["max_swing_deg"]
    assert m["residual_swing_deg"] < 0.5


@pytest.mark.parametrize("case", ["heavy_payload", "short_cable"])
@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_law_still_reaches_the_target_in_cases_1_and_2(law, case):
    assert abs(run(law, case)[1]["final_error_m"]) < TOL


# --- Case 3: the knock on the payload; wind: the steady push ------------------------------


@pytest.mark.parametrize("case", ["disturbance", "wind"])
def test_apdsmc_swing_stays_small_under_the_case_3_knock_and_the_wind(case):
    tr, _ = run("apdsmc", case)
    after = np.abs(np.degrees(tr.theta[tr.t >= 8.0]))
    assert after.max() < 2.0
    assert after[tr.t[tr.t >= 8.0] >= 15.0].max() < 0.1


def test_apdsmc_cuts_the_1_degree_knock_of_case_3_to_a_fraction_of_a_degree():
    # The knock would set the payload of a held trolley swinging at 1 deg (test_model);
    # APD-SMC moves the trolley with the swing (alpha theta_dot in s) and the swing
    # about the vertical stays near 0.2 deg.
    tr, _ = run("apdsmc", "disturbance")
    knock = np.degrees(tr.theta[(tr.t >= 8.0) & (tr.t < 9.0)])
    assert 0.1 < np.ptp(knock) / 2.0 < 0.5


@pytest.mark.parametrize(("law", "gain"), [("apdsmc", 8.0), ("ecc", 8.0)])
def test_wind_shifts_the_final_position_of_the_int_theta_laws(law, gain):
    # A horizontal push f_d on the payload enters the linearised swing equation as
    # l th'' + x'' + g th = f_d/m_p, so int(theta) gains int f_d dt/(m_p g) =
    # tan(1 deg) * 1 s, and a law at rest at x = p_d + gain * int(theta) ends that far
    # beyond p_d: 14 cm for gamma = lambda_theta = 8.
    d = wind_disturbance()
    predicted = gain * d.force * (d.end - d.start) / (NOMINAL.payload_mass * NOMINAL.gravity)
    m = run(law, "wind")[1]
    assert m["final_error_m"] == pytest.approx(predicted, abs=0.01)
    assert m["final_error_m"] > 0.1


@pytest.mark.parametrize(("law", "gain"), [("apdsmc", 8.0), ("ecc", 8.0)])
def test_the_case_3_knock_shifts_the_final_position_of_the_int_theta_laws(law, gain):
    # Does NOT hold: the paper says the disturbance is "rapidly suppressed and
    # eliminated". The knock's impulse J enters int(theta) as J/(m_p g) just as the
    # wind's does: about 3.8 cm past p_d (about 4.4 cm predicted; the friction dead
    # band takes some of it).
    d = case3_disturbance()
    impulse = d.force * (d.end - d.start) * 2.0 / math.pi
    predicted = gain * impulse / (NOMINAL.payload_mass * NOMINAL.gravity)
    m = run(law, "disturbance")[1]
    assert m["final_error_m"] == pytest.approx(predicted, abs=0.01)
    assert m["final_error_m"] > 0.03


@pytest.mark.parametrize("case", ["disturbance", "wind"])
@pytest.mark.parametrize("law", ["lqr", "smc"])
def test_laws_without_int_theta_reject_the_knock_and_the_wind(law, case):
    assert abs(run(law, case)[1]["final_error_m"]) < 1e-3


def test_apdsmc_rejects_a_push_with_no_net_impulse():
    # The same 1 deg force, but pushed 0.5 s and pulled back 0.5 s: int(theta) is not
    # shifted and the trolley returns to where it stops without any disturbance.
    push = PayloadPulse(8.0, 8.5, wind_disturbance().force)
    pull = PayloadPulse(8.5, 9.0, -wind_disturbance().force)
    tr = simulate(
        APDSMCLaw(), NOMINAL, DURATION, target=TARGET, payload_force=lambda t: push(t) + pull(t)
    )
    assert abs(tr.x[-1] - run("apdsmc")[0].x[-1]) < 0.005
    assert abs(tr.x[-1] - TARGET) < TOL


# --- the estimates and the SMC as printed ---------------------------------------------------


def test_p_hat_moves_little_and_not_all_toward_p_with_table_i_gains():
    # Paper: "all the estimations converge in about 6 s". In simulation P_hat stops
    # changing once the trolley stops (s -> 0), after having moved very little (sigma^-1
    # = 0.05): P_hat_1 moves toward P_1 = m_x + m_p > 0, P_hat_2 *away* from f0rx = 4.4 N.
    # The update (18) is driven by s, which is not an error that vanishes along the
    # desired motion but the velocity of int(s): moving toward the target makes s > 0,
    # so the friction regressor -tanh(x_dot/eps) pulls P_hat_2 negative (extra damping).
    tr, _ = run("apdsmc")
    p1, p2 = tr.record["P_hat_1_kg"], tr.record["P_hat_2_n"]
    assert 0.0 < p1[-1] < 0.1 * 8.025
    assert p2[-1] < 0.0
    late = tr.t >= 8.0
    assert np.ptp(p1[late]) < 0.02 * abs(p1[-1]) and np.ptp(p2[late]) < 0.05 * abs(p2[-1])


def test_the_smc_as_printed_does_not_reach_the_target():
    # Eq. (36) exactly as printed: +c k_s tanh(s11), no friction compensation.
    from test_laws import smc_as_printed

    class PrintedSMC(ControlLaw):
        name = "smc_as_printed"

        def reset(self, state, target):
            self.target = target

        def update(self, state, dt):
            return smc_as_printed(state, self.target)

        def record(self):
            return ()

    tr = simulate(PrintedSMC(), NOMINAL, DURATION, target=TARGET)
    assert abs(tr.x[-1] - TARGET) > 1.0  # it runs away from the target
    assert abs(run("smc")[1]["final_error_m"]) < 1e-3  # the corrected law does not


def test_ecc_and_apdsmc_share_the_int_theta_structure():
    # Guard for the Case 3 explanation above: both laws come to rest where their
    # int-theta term says, x = p_d + gain * int(theta).
    for law, label in (("apdsmc", "int_theta_rads"), ("ecc", "int_theta_rads")):
        tr, _ = run(law, "disturbance")
        gain = 8.0
        assert tr.x[-1] == pytest.approx(TARGET + gain * tr.record[label][-1], abs=0.01)
    assert ECCLaw().gains["lambda_theta"] == APDSMCLaw().gains["gamma"] == 8.0


def test_sign_instead_of_tanh_chatters_at_the_sample_rate():
    # Eq. (17) vs (19): why the paper moves to tanh. With sign(s) at 1 kHz the force
    # switches by 2 k_s = 20 N between samples once s is near 0; the trolley then dithers
    # in the Coulomb friction and ends short of the target (measured -6.6 cm), which is
    # what this suite's use_sign = 1 is for: the chattering comparison, not positioning.
    tanh_run = run("apdsmc")[0]
    sign_run = simulate(APDSMCLaw({"use_sign": True}), NOMINAL, DURATION, target=TARGET)
    late = tanh_run.t >= 10.0
    tv_tanh = np.sum(np.abs(np.diff(tanh_run.force[late])))
    tv_sign = np.sum(np.abs(np.diff(sign_run.force[late])))
    assert tv_sign > 1000 * tv_tanh
    assert np.ptp(sign_run.force[late]) > 15.0
    assert abs(sign_run.x[-1] - TARGET) > TOL > abs(tanh_run.x[-1] - TARGET)
