"""apdsmc_plus meets its goals on the pure model (docs/laws.md, "apdsmc_plus"): 20 s,
Table I gains where it shares them with APD-SMC, every case, and the controller's nominal
friction 30 % off the plant's."""

import functools

import pytest

from crane_control.laws import LAWS, APDSMCLaw, APDSMCPlusLaw
from crane_control.metrics import metrics_of_trajectory
from crane_control.scenarios import CASES, load_case
from crane_control.simulate import simulate
from crane_control.tools.checkout import PARAMS

SETTLING_CASES = ("nominal", "heavy_payload", "short_cable")
FRICTION = (1.0, 0.7, 1.3)  # the controller's nominal friction / the plant's


@functools.cache
def metrics(law: str, case: str, friction: float = 1.0) -> dict:
    plant, disturbance, nominal, target = load_case(case, PARAMS)
    nominal = nominal.with_(
        friction_coulomb=nominal.friction_coulomb * friction,
        friction_k_rx=nominal.friction_k_rx * friction,
    )
    tr = simulate(
        LAWS[law](None, nominal),
        plant,
        20.0,
        target=target,
        payload_force=disturbance,
        compiled=True,
    )
    return metrics_of_trajectory(tr)


def test_apdsmc_plus_shares_apdsmc_s_gains_with_their_table_i_values():
    shared = {g.name: g.default for g in APDSMCLaw.GAINS}
    own = {g.name: g.default for g in APDSMCPlusLaw.GAINS}
    for name in ("k_p", "k_d", "k_s", "gamma", "alpha", "sigma", "p_hat_limit"):
        assert own[name] == shared[name]


@pytest.mark.parametrize("friction", FRICTION)
@pytest.mark.parametrize("case", SETTLING_CASES)
def test_apdsmc_plus_settles_within_6_s_where_apdsmc_takes_14(case, friction):
    assert metrics("apdsmc_plus", case, friction)["settling_time_s"] <= 6.0
    if friction == 1.0:
        assert metrics("apdsmc", case)["settling_time_s"] > 13.0


@pytest.mark.parametrize("friction", FRICTION)
@pytest.mark.parametrize("case", list(CASES))
def test_apdsmc_plus_ends_within_2_mm_of_the_target_in_every_case(case, friction):
    assert abs(metrics("apdsmc_plus", case, friction)["final_error_m"]) <= 0.002
    if case in ("disturbance", "wind") and friction == 1.0:
        assert abs(metrics("apdsmc", case)["final_error_m"]) > 0.03  # APD-SMC's offset


@pytest.mark.parametrize("friction", FRICTION)
@pytest.mark.parametrize("case", list(CASES))
def test_apdsmc_plus_swings_at_most_10_percent_more_than_apdsmc(case, friction):
    plus = metrics("apdsmc_plus", case, friction)["max_swing_deg"]
    assert plus <= 1.1 * metrics("apdsmc", case, friction)["max_swing_deg"]


def test_without_its_additions_apdsmc_plus_is_apdsmc():
    # int(theta) from the swing state alone changes nothing measurable without a
    # disturbance (the linearised swing equation integrates exactly to it): the
    # positioning gains come from the friction feed-forward and the damping.
    off = {"k_i": 0.0, "k_v": 0.0, "friction_ff": 0.0}
    plain = simulate(APDSMCPlusLaw(off), duration=20.0, compiled=True)
    paper = simulate(APDSMCLaw(), duration=20.0, compiled=True)
    assert abs(plain.x - paper.x).max() < 2e-3
    assert abs(plain.theta - paper.theta).max() < 1e-3
