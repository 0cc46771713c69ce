"""The compiled path (numba, from the same functions) equals the plain Python path.

``simulate(..., compiled=False)`` is the reference: ControlLoop + the law's ``step`` + the
model's ``rk4``, the path the ROS lock-step tests compare with. ``compiled=True`` and the
batch runner compile those very functions; here every logged quantity of every law is held
equal to 1e-12 (NaN where NaN), with the counters and the state the law is left in. No
timing here: scripts/bench measures the speed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from crane_control.batch import plant_grid, simulate_batch
from crane_control.laws import LAWS, APDSMCLaw
from crane_control.loop import record_labels
from crane_control.scenarios import CASES, load_case, table1_gains
from crane_control.simulate import simulate
from crane_sim.model import CraneParams, PayloadPulse, PlantState

from helpers import ROOT

PARAMS = ROOT / "params"
PARAM_CASES = tuple(CASES)  # every case of params/ (testbed.yaml + the case files)
TABLE1 = table1_gains(PARAMS)
TOL = 1e-12

APDSMC_GAINS = {
    "sign": {**TABLE1["apdsmc"], "use_sign": True},  # eq. (17)
    "p_hat_projection": {"sigma": (0.05, 0.05, 0.05), "p_hat_limit": (2.0, 1.0, 0.05)},
    "stiff_fast_adaptation": {"k_p": 200.0, "k_d": 30.0, "sigma": (0.5, 0.5, 0.5)},
}
ARRAYS = ("t", "x", "x_dot", "theta", "theta_dot", "force", "force_raw")


def run_both(name, gains=None, nominal=None, **kw):
    """(compiled, plain) Trajectories and the laws they leave behind."""
    law_c, law_p = LAWS[name](gains, nominal), LAWS[name](gains, nominal)
    return simulate(law_c, compiled=True, **kw), simulate(law_p, **kw), law_c, law_p


def close(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
        return False
    ok = ~np.isnan(a)
    return bool(np.all(np.abs(a[ok] - b[ok]) <= TOL))


def assert_equal_runs(comp, plain, law_c, law_p):
    for name in ARRAYS:
        assert close(getattr(comp, name), getattr(plain, name)), name
    assert list(comp.record) == list(plain.record) == list(record_labels(law_p))
    for name in plain.record:
        assert close(comp.record[name], plain.record[name]), name
    assert comp.counters == plain.counters
    assert (comp.target, comp.law) == (plain.target, plain.law)
    # the law is left as the loop leaves it (a caller may read P_hat or run on)
    assert close(law_c.internal_state, law_p.internal_state)
    assert close(law_c.record(), law_p.record())
    assert law_c.target == law_p.target


@pytest.mark.parametrize("case", PARAM_CASES)
@pytest.mark.parametrize("name", LAWS)
def test_compiled_equals_plain_for_every_law_on_every_params_case(name, case):
    plant, disturbance, nominal, target = load_case(case, PARAMS)
    run = run_both(
        name, TABLE1.get(name), nominal, plant=plant, duration=20.0, target=target,
        payload_force=disturbance,
    )  # fmt: skip
    assert_equal_runs(*run)


@pytest.mark.parametrize("case", PARAM_CASES)
@pytest.mark.parametrize("gains", APDSMC_GAINS)
def test_compiled_equals_plain_for_apdsmc_sign_projection_and_fast_adaptation(gains, case):
    plant, disturbance, nominal, target = load_case(case, PARAMS)
    run = run_both(
        "apdsmc", APDSMC_GAINS[gains], nominal, plant=plant, duration=20.0, target=target,
        payload_force=disturbance,
    )  # fmt: skip
    assert_equal_runs(*run)


def test_the_cases_exercise_what_the_compiled_path_must_reproduce():
    """The grid above is not vacuous: the projection clips P_hat, sign(s) switches, Case 3
    pushes the payload."""
    comp, *_ = run_both("apdsmc", APDSMC_GAINS["p_hat_projection"], duration=20.0)
    for i, lim in enumerate(APDSMC_GAINS["p_hat_projection"]["p_hat_limit"]):
        assert np.max(np.abs(comp.record[APDSMCLaw.labels[4 + i]])) == lim
    comp, *_ = run_both("apdsmc", APDSMC_GAINS["sign"], duration=20.0)
    assert set(np.unique(np.sign(comp.record["s_mps"]))) >= {-1.0, 1.0}
    _, disturbance, *_ = load_case("disturbance", PARAMS)
    assert disturbance is not None and disturbance(8.05) != 0.0


@pytest.mark.parametrize("max_force", [6.0, 2.0])  # below every law's peak (7.7-30 N)
@pytest.mark.parametrize("name", LAWS)
def test_saturation_and_its_counters_are_the_loops(name, max_force):
    comp, plain, *laws = run_both(name, duration=10.0, max_force=max_force)
    assert_equal_runs(comp, plain, *laws)
    assert comp.counters.saturated_steps > 0 and comp.counters.saturation_episodes > 0
    assert np.max(np.abs(comp.force)) == max_force


@pytest.mark.parametrize("name", LAWS)
def test_a_non_finite_output_sends_zero_and_restarts_the_law_as_the_loop_does(name):
    """A NaN start: the law's output is not finite, the loop sends 0 N and restarts the
    law on every following sample (the state stays NaN)."""
    comp, plain, *laws = run_both(name, duration=0.05, start=PlantState(0.0, 0.0, math.nan, 0.0))
    assert_equal_runs(comp, plain, *laws)
    assert plain.counters.nonfinite_forces == 51 and plain.counters.restarts == 51


@pytest.mark.parametrize(
    "kw",
    [
        {"start": PlantState(0.1, 0.2, 0.0, 0.3), "target": -0.4},  # moving start
        {"start": PlantState(0.0, -0.5, math.radians(-20.0), 1.0), "target": 0.0},
        {"dt": 2e-3, "duration": 5.0},  # 500 Hz
        {"t0": 12345.678, "duration": 2.0},  # epoch-like stamps
        {"duration": 0.0},  # one sample, no step
        {"payload_force": PayloadPulse(0.5, 1.5, -3.0), "duration": 4.0},
        {"payload_force": lambda t: 0.2 * math.sin(7.0 * t), "duration": 4.0},
        {"nominal": CraneParams(payload_mass=1.5, cable_length=0.9, friction_epsilon=0.02)},
    ],
    ids=["moving", "swinging", "500Hz", "t0", "n0", "pulse", "callable", "nominal"],
)
@pytest.mark.parametrize("name", LAWS)
def test_compiled_equals_plain_for_other_run_options(name, kw):
    kw = dict(kw)
    nominal = kw.pop("nominal", None)
    assert_equal_runs(*run_both(name, None, nominal, **{"duration": 5.0, **kw}))


def test_the_compiled_path_runs_only_where_it_reproduces_the_loop():
    """A subclass that changes how the law runs, or a before_step hook: the plain loop."""
    calls = []

    class Tweaked(APDSMCLaw):
        def reset(self, state, target):
            super().reset(state, target)
            calls.append(1)

    simulate(Tweaked(), duration=0.01, compiled=True)
    assert calls == [1]
    seen = []
    simulate(LAWS["pd"](), duration=0.01, compiled=True, before_step=lambda k, lp: seen.append(k))
    assert seen == list(range(11))


def test_the_kernel_compiles_one_signature_whatever_number_types_it_is_given():
    """Ints where floats are meant (plant, target, force limit, start) reuse the kernel
    compiled for floats: numba compiles one signature per law, not one per caller."""
    from crane_control.compiled import tracking_kernels

    simulate(LAWS["pd"](), duration=0.01, compiled=True)
    ints = {"target": 1, "max_force": 10, "start": PlantState(0, 0, 0, 0)}
    plant = CraneParams(payload_mass=1, cable_length=1)
    comp = simulate(LAWS["pd"](), plant=plant, duration=0.5, compiled=True, **ints)
    plain = simulate(LAWS["pd"](), plant=plant, duration=0.5, **ints)
    res = simulate_batch(LAWS["pd"](), [plant], duration=0.5, **ints)
    assert close(comp.x, plain.x) and close(res.x[0], plain.x[-1])
    track, _ = tracking_kernels(type(LAWS["pd"]()))
    assert len(track.kernel.signatures) == 1


# --- the batch runner -----------------------------------------------------------------------

MASSES = (1.025, 2.05, 0.6)
LENGTHS = (0.75, 0.6, 1.1)


@pytest.mark.parametrize(
    "name, max_force", [(n, 100.0) for n in LAWS] + [("apdsmc", 5.0), ("smc", 3.0)]
)
def test_each_batch_run_equals_the_plain_closed_loop(name, max_force):
    plants = plant_grid(MASSES, LENGTHS)
    law = LAWS[name](TABLE1.get(name))
    res = simulate_batch(law, plants, duration=8.0, max_force=max_force)
    for i, plant in enumerate(plants):
        tr = simulate(LAWS[name](TABLE1.get(name)), plant=plant, duration=8.0, max_force=max_force)
        assert close(
            [res.x[i], res.x_dot[i], res.theta[i], res.theta_dot[i]],
            [tr.x[-1], tr.x_dot[-1], tr.theta[-1], tr.theta_dot[-1]],
        )
        assert close(res.max_swing[i], np.abs(tr.theta).max())
        assert close(res.peak_force[i], np.abs(tr.force).max())
        assert list(res.record) == list(tr.record)
        for lab in tr.record:
            assert close(res.record[lab][i], tr.record[lab][-1]), lab


def test_the_batch_brings_every_plant_near_the_target():
    res = simulate_batch(LAWS["apdsmc"](), plant_grid(MASSES, LENGTHS), duration=12.0)
    assert np.all(np.abs(res.x - 0.6) < 0.02)


@pytest.mark.parametrize(
    "plants, kw, reason",
    [
        ([], {}, "at least one plant"),
        ([CraneParams(), "heavy"], {}, "plant 1: not a CraneParams"),
        ([CraneParams()], {"dt": 0.0}, "dt must be > 0"),
        ([CraneParams()], {"dt": 0.05}, "dt must be <= max_gap"),
        ([CraneParams()], {"max_force": -1.0}, "max_force must be > 0"),
    ],
)
def test_bad_batch_input_is_refused_with_a_reason(plants, kw, reason):
    with pytest.raises(ValueError, match=reason):
        simulate_batch(LAWS["pd"](), plants, duration=0.01, **kw)


def test_plant_grid_refuses_unequal_or_invalid_pairs():
    with pytest.raises(ValueError, match="equal length"):
        plant_grid([1.0, 2.0], [0.7])
    with pytest.raises(ValueError, match="payload_mass must be >= "):
        plant_grid([-2.0], [0.7])
