"""The metric definitions of crane_control.metrics, on synthetic signals with known answers."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pandas as pd
import pytest

from crane_control.laws import APDSMCLaw
from crane_control.metrics import (
    METRIC_KEYS,
    compute_metrics,
    jsonable,
    metrics_of_trajectory,
)
from crane_control.simulate import simulate

DT = 1e-3
T = np.arange(0.0, 20.0 + DT / 2, DT)


def metrics(x, theta=None, force=None, x_dot=None, target=0.6, t=T, **kw):
    zeros = np.zeros_like(t)
    return compute_metrics(
        t,
        x,
        np.gradient(x, t) if x_dot is None else x_dot,
        zeros if theta is None else theta,
        zeros if force is None else force,
        target,
        **kw,
    )


def test_keys_are_exactly_the_documented_ones():
    assert tuple(metrics(0.6 * (1 - np.exp(-T))).keys()) == METRIC_KEYS
    assert METRIC_KEYS == (
        "settling_time_s",
        "overshoot_m",
        "final_error_m",
        "max_swing_deg",
        "residual_swing_deg",
        "peak_force_n",
        "effort_n2s",
    )


def test_first_order_response_settles_at_tau_ln_50_without_overshoot():
    tau, pd_ = 1.3, 0.6
    m = metrics(pd_ * (1 - np.exp(-T / tau)))
    assert m["settling_time_s"] == pytest.approx(tau * math.log(50.0), abs=DT)
    assert m["overshoot_m"] == 0.0
    assert m["final_error_m"] == pytest.approx(-pd_ * math.exp(-20.0 / tau), rel=1e-9)


def test_second_order_overshoot_is_exp_minus_pi_zeta_over_sqrt_one_minus_zeta_squared():
    zeta, wn, x0, pd_ = 0.3, 2.0, 0.1, 0.6
    wd = wn * math.sqrt(1 - zeta**2)
    e = np.exp(-zeta * wn * T) * (np.cos(wd * T) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * T))
    m = metrics(pd_ - (pd_ - x0) * e)
    expect = (pd_ - x0) * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert m["overshoot_m"] == pytest.approx(expect, rel=1e-5)
    # Settling: the envelope (pd - x0) e^{-zeta wn t} / sqrt(1 - zeta^2) bounds the error;
    # the last exit from the 2 % band lies before the envelope enters it.
    t_env = -math.log(0.02 * math.sqrt(1 - zeta**2)) / (zeta * wn)
    assert 0.8 * t_env < m["settling_time_s"] <= t_env + DT


def test_overshoot_follows_the_direction_of_the_move():
    # Moving from 1.0 down to 0.6, through to 0.5 at 5 s, back to 0.6 at 7 s: 0.1 m.
    x = np.interp(T, [0.0, 5.0, 7.0, 20.0], [1.0, 0.5, 0.6, 0.6])
    assert metrics(x)["overshoot_m"] == pytest.approx(0.1, rel=1e-9)
    # The same path mirrored (from 0.2 up through 0.7): 0.1 m; a path that stops short
    # of the target has no overshoot, however far it is from p_d.
    assert metrics(1.2 - x)["overshoot_m"] == pytest.approx(0.1, rel=1e-9)
    assert metrics(np.interp(T, [0.0, 5.0], [0.0, 0.4]))["overshoot_m"] == 0.0
    assert metrics(np.full_like(T, 0.6) + 0.01 * np.sin(T), target=0.6)[
        "overshoot_m"
    ] == pytest.approx(0.01, rel=1e-6)  # zero-length move: max |x - p_d|


def test_settling_is_zero_inside_the_band_and_nan_when_never_settled():
    assert metrics(np.full_like(T, 0.6))["settling_time_s"] == 0.0
    assert math.isnan(metrics(np.where(T < 19.0, 0.0, 0.3))["settling_time_s"])
    # The band is 2 % of |p_d - x0|: 12 mm for a 0.6 m move; 11 mm is inside.
    x = np.where(T < 5.0, 0.0, 0.611)
    assert metrics(x)["settling_time_s"] == pytest.approx(5.0, abs=DT)
    assert math.isnan(metrics(np.where(T < 5.0, 0.0, 0.613))["settling_time_s"])


def test_max_and_residual_swing_of_a_swing_that_outlasts_the_trolley():
    # The trolley moves at 0.1 m/s until t = 6 s, then stands; the swing is 4 deg while it
    # moves and 0.3 deg after.
    x_dot = np.where(T < 6.0, 0.1, 0.0)
    x = np.minimum(T, 6.0) * 0.1
    amp = np.where(T < 6.0, math.radians(4.0), math.radians(0.3))
    theta = amp * np.sin(2 * math.pi * T / 1.6)
    m = metrics(x, theta=theta, x_dot=x_dot)
    assert m["max_swing_deg"] == pytest.approx(4.0, rel=1e-4)
    assert m["residual_swing_deg"] == pytest.approx(0.3, rel=1e-4)


def test_residual_swing_is_nan_when_the_trolley_never_stops():
    x_dot = np.full_like(T, 0.05)
    assert math.isnan(metrics(0.05 * T, x_dot=x_dot)["residual_swing_deg"])


def test_residual_swing_waits_until_the_trolley_stays_slower_than_1_cm_per_s():
    # Stops at 3 s, moves again at 7-8 s (faster than 1 cm/s), stops for good at 8 s.
    x_dot = np.where((T < 3.0) | ((T >= 7.0) & (T < 8.0)), 0.02, 0.005)
    theta = np.radians(np.where(T < 7.5, 2.0, 0.5)) * np.ones_like(T)
    m = metrics(np.cumsum(x_dot) * DT, theta=theta, x_dot=x_dot)
    assert m["residual_swing_deg"] == pytest.approx(0.5)


def test_peak_force_is_the_largest_magnitude():
    f = 3.0 * np.sin(T) - 0.5
    assert metrics(0.6 + 0 * T, force=f)["peak_force_n"] == pytest.approx(3.5, rel=1e-5)


def test_effort_of_a_constant_force_is_f_squared_t():
    m = metrics(0.6 + 0 * T, force=np.full_like(T, -4.0))
    assert m["effort_n2s"] == pytest.approx(16.0 * 20.0, rel=1e-12)


def test_effort_is_the_zero_order_hold_integral_of_f_squared():
    # F = c t held over each interval: sum (c t_k)^2 dt = c^2 T^3/3 - c^2 T^2 dt/2 + O(dt^2).
    c = 0.5
    m = metrics(0.6 + 0 * T, force=c * T)
    exact = c * c * 20.0**3 / 3.0
    assert m["effort_n2s"] == pytest.approx(exact - c * c * 20.0**2 * DT / 2, rel=1e-6)
    assert m["effort_n2s"] < exact  # the last sample's force is not applied


def test_non_uniform_sampling_uses_the_true_intervals():
    t = np.array([0.0, 0.5, 2.0, 2.1])
    f = np.array([2.0, 1.0, 3.0, 100.0])
    m = compute_metrics(t, np.zeros(4), np.zeros(4), np.zeros(4), f, 0.0)
    assert m["effort_n2s"] == pytest.approx(4 * 0.5 + 1 * 1.5 + 9 * 0.1)


@pytest.mark.parametrize(
    ("t", "x", "msg"),
    [
        (np.array([0.0, 1.0]), np.zeros(3), "equal lengths"),
        (np.array([0.0, 0.0, 1.0]), np.zeros(3), "strictly increasing"),
        (np.array([0.0, 1.0, 2.0]), np.array([0.0, np.nan, 0.0]), "finite"),
        (np.array([]), np.array([]), "at least one"),
    ],
)
def test_bad_input_is_rejected_with_a_reason(t, x, msg):
    with pytest.raises(ValueError, match=msg):
        compute_metrics(t, x, np.zeros_like(x), np.zeros_like(x), np.zeros_like(x), 0.6)


def test_jsonable_turns_undefined_into_null():
    m = metrics(np.where(T < 19.0, 0.0, 0.3))
    text = json.dumps(jsonable(m))
    assert json.loads(text)["settling_time_s"] is None
    assert "NaN" not in text


def test_a_trajectory_and_its_csv_give_the_same_metrics():
    tr = simulate(APDSMCLaw(), duration=8.0)
    direct = metrics_of_trajectory(tr)
    df = pd.DataFrame(
        {
            "time_s": tr.t,
            "x_m": tr.x,
            "x_dot_mps": tr.x_dot,
            "theta_rad": tr.theta,
            "force_n": tr.force,
        }
    )
    buf = io.StringIO()
    df.to_csv(buf, index=False, float_format="%.17g")
    back = pd.read_csv(io.StringIO(buf.getvalue()))
    from_csv = compute_metrics(
        back.time_s, back.x_m, back.x_dot_mps, back.theta_rad, back.force_n, tr.target
    )
    for k in METRIC_KEYS:
        assert from_csv[k] == pytest.approx(direct[k], rel=1e-12, nan_ok=True), k
    assert direct["max_swing_deg"] == pytest.approx(np.degrees(np.abs(tr.theta)).max())
