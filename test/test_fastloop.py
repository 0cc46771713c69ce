"""The fused APD-SMC kernel gives simulate() bit for bit the Trajectory of the general loop.

``simulate(..., fast=False)`` is the reference: ControlLoop + APDSMCLaw.update + rk4_step,
the path the ROS lock-step tests compare with. Every array is compared with ``==`` on its
bytes (so even the sign of a zero must match), and so are the counters and the state the
law is left in. No timing here: scripts/bench measures the speed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from crane_control import fastloop
from crane_control.laws import LAWS, APDSMCLaw
from crane_control.scenarios import CASES, load_case, table1_gains
from crane_control.simulate import simulate
from crane_sim.model import CraneParams, PayloadPulse, PlantState

from helpers import ROOT

PARAMS = ROOT / "params"
PARAM_CASES = tuple(CASES)  # every case of params/ (testbed.yaml + the case files)
TABLE1 = table1_gains(PARAMS)["apdsmc"]

GAINS = {
    "table1": TABLE1,
    "sign": {**TABLE1, "use_sign": 1.0},  # eq. (17)
    "stiff_fast_adaptation": {"k_p": 200.0, "k_d": 30.0, "sigma": (0.5, 0.5, 0.5)},
    "p_hat_projection": {"sigma": (0.05, 0.05, 0.05), "p_hat_limit": (2.0, 1.0, 0.05)},
    "no_switching_term": {"k_s": 0.0, "gamma": 0.0, "alpha": 0.0},
}

ARRAYS = ("t", "x", "x_dot", "theta", "theta_dot", "force", "force_raw")


def run_both(gains=None, nominal=None, **kw):
    """(fast, reference) Trajectories and the laws they leave behind."""
    law_fast, law_ref = APDSMCLaw(gains, nominal), APDSMCLaw(gains, nominal)
    fast = simulate(law_fast, **kw)
    ref = simulate(law_ref, fast=False, **kw)
    return fast, ref, law_fast, law_ref


def assert_identical(fast, ref, law_fast, law_ref):
    for name in ARRAYS:
        a, b = getattr(fast, name), getattr(ref, name)
        assert a.shape == b.shape and a.dtype == b.dtype, name
        assert np.array_equal(a, b), f"{name} differs first at {np.flatnonzero(a != b)[:3]}"
        assert a.tobytes() == b.tobytes(), f"{name}: the sign of a zero differs"
    assert list(fast.record) == list(ref.record) == list(APDSMCLaw.labels)
    for name in ref.record:
        assert fast.record[name].tobytes() == ref.record[name].tobytes(), name
    assert fast.counters == ref.counters
    assert (fast.target, fast.law) == (ref.target, ref.law)
    # the law is left as the loop leaves it (a caller may read P_hat or run on)
    assert law_fast.p_hat == law_ref.p_hat
    assert (law_fast._int_theta, law_fast._th_prev) == (law_ref._int_theta, law_ref._th_prev)
    assert law_fast.record() == law_ref.record() and law_fast.target == law_ref.target


@pytest.mark.parametrize("gains", GAINS)
@pytest.mark.parametrize("case", PARAM_CASES)
def test_fast_kernel_equals_the_general_loop_on_every_params_case(case, gains):
    plant, disturbance, nominal, target = load_case(case, PARAMS)
    run = run_both(
        GAINS[gains], nominal, plant=plant, duration=20.0, target=target,
        payload_force=disturbance,
    )  # fmt: skip
    assert_identical(*run)


def test_the_cases_exercise_what_the_kernel_must_reproduce():
    """The grid above is not vacuous: the projection clips P_hat, sign(s) switches."""
    fast, *_ = run_both(GAINS["p_hat_projection"], duration=20.0)
    for i, lim in enumerate(GAINS["p_hat_projection"]["p_hat_limit"]):
        assert np.max(np.abs(fast.record[APDSMCLaw.labels[4 + i]])) == lim
    fast, *_ = run_both(GAINS["sign"], duration=20.0)
    assert set(np.unique(np.sign(fast.record["s_mps"]))) >= {-1.0, 1.0}


@pytest.mark.parametrize(
    "max_force",
    [100.0, 25.0, 5.0],  # 25 N clips the first pull (30 N); 5 N is saturated almost throughout
)
def test_saturation_counters_and_clamped_force_are_the_loops(max_force):
    fast, ref, *laws = run_both(duration=20.0, max_force=max_force)
    assert_identical(fast, ref, *laws)
    if max_force < 30.0:
        assert fast.counters.saturated_steps > 0 and fast.counters.saturation_episodes > 0
        assert np.max(np.abs(fast.force)) == max_force


@pytest.mark.parametrize(
    "start, target",
    [
        (PlantState(-0.3, 0.0, 0.0, 0.0), 0.6),
        (PlantState(0.2, 0.0, math.radians(5.0), 0.0), 0.6),
        (PlantState(0.1, 0.2, 0.0, 0.3), -0.4),  # moving start: int(theta) anchored
        (PlantState(0.0, -0.5, math.radians(-20.0), 1.0), 0.0),
    ],
)
def test_fast_kernel_equals_the_general_loop_from_other_starts_and_targets(start, target):
    assert_identical(*run_both(duration=10.0, start=start, target=target))


@pytest.mark.parametrize(
    "kw",
    [
        {"dt": 2e-3, "duration": 10.0},  # 500 Hz
        {"dt": 1e-4, "duration": 0.5},  # 10 kHz
        {"t0": 12345.678, "duration": 2.0},  # epoch-like stamps
        {"duration": 0.0},  # one sample, no step
        {"duration": 1e-3},  # one step
        {"payload_force": PayloadPulse(0.5, 1.5, -3.0), "duration": 4.0},
        {"payload_force": lambda t: 0.2 * math.sin(7.0 * t), "duration": 4.0},
    ],
    ids=["500Hz", "10kHz", "t0", "n0", "n1", "pulse", "callable_disturbance"],
)
def test_fast_kernel_equals_the_general_loop_for_other_run_options(kw):
    assert_identical(*run_both(**kw))


def test_a_different_nominal_plant_in_the_law_is_reproduced():
    nominal = CraneParams(payload_mass=1.5, cable_length=0.9, friction_epsilon=0.02)
    assert_identical(*run_both(None, nominal, plant=CraneParams(), duration=10.0))


def test_a_run_the_kernel_does_not_model_falls_back_to_the_general_loop(monkeypatch):
    """A non-finite force (here from a NaN start) makes the loop send 0 N and restart the
    law: the kernel gives up and simulate() runs the general loop, as fast=False does."""
    calls = []
    real = fastloop.run_apdsmc

    def spy(*args):
        out = real(*args)
        calls.append(out is None)
        return out

    monkeypatch.setattr("crane_control.simulate.run_apdsmc", spy)
    start = PlantState(0.0, 0.0, math.nan, 0.0)
    fast, ref, *_ = run_both(duration=0.2, start=start)
    assert calls == [True]
    assert fast.counters == ref.counters and ref.counters.nonfinite_forces > 0
    for name in ARRAYS:
        assert np.array_equal(getattr(fast, name), getattr(ref, name), equal_nan=True)


def test_the_kernel_runs_only_where_it_reproduces_the_loop(monkeypatch):
    """Other laws, a subclass, a before_step hook: the general loop."""
    calls = []
    monkeypatch.setattr(
        "crane_control.simulate.run_apdsmc", lambda *a: calls.append(1) or fastloop.run_apdsmc(*a)
    )

    class Tweaked(APDSMCLaw):
        pass

    simulate(LAWS["lqr"](), duration=0.1)
    simulate(Tweaked(), duration=0.1)
    simulate(APDSMCLaw(), duration=0.1, before_step=lambda k, loop: None)
    assert calls == []
    simulate(APDSMCLaw(), duration=0.1)
    assert calls == [1]
