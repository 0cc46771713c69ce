"""Performance metrics of a positioning run, defined once and used everywhere.

Pure (numpy only). :func:`compute_metrics` takes plain arrays, so the same numbers come out
of a :class:`~crane_control.simulate.Trajectory`, a logged ``log.csv`` and a ROS run:

>>> m = metrics_of_trajectory(traj)                                   # doctest: +SKIP
>>> m = compute_metrics(df.time_s, df.x_m, df.x_dot_mps, df.theta_rad,
...                     df.force_n, target=0.6)                       # doctest: +SKIP

Definitions (``x0 = x[0]``, ``p_d = target``, ``D = |p_d - x0|`` the move distance; all
arrays sampled at the same instants ``t``, ``force[k]`` the command computed from sample k
and held until sample k+1, as the controller applies it):

``settling_time_s``
    2 % band on x: the time, measured from ``t[0]``, of the first sample after which
    ``|x - p_d| <= band`` holds for every later sample, with ``band = 0.02 D`` (floored at
    ``min_band``, 1 mm, so a zero-length move still has a band). 0 if x never leaves the
    band; NaN if the last sample is outside it (the run never settled).
``overshoot_m``
    How far x went beyond p_d in the direction of the move:
    ``max(0, max_k (x_k - p_d) * sign(p_d - x0))`` [m]; for a zero-length move,
    ``max_k |x_k - p_d|``.
``final_error_m``
    ``x[-1] - p_d`` [m], signed (negative: short of the target when moving towards +x).
``max_swing_deg``
    ``max_k |theta_k|`` over the whole run [deg].
``residual_swing_deg``
    ``max |theta|`` [deg] after the trolley has stopped: from the first sample after which
    ``|x_dot| <= v_stop`` (1 cm/s) for the rest of the run. NaN if the trolley is still
    moving faster than v_stop at the last sample (it never stopped).
``peak_force_n``
    ``max_k |force_k|`` [N].
``effort_n2s``
    ``integral F^2 dt`` [N^2 s] with F held over each sample interval (zero-order hold):
    ``sum_k force_k^2 (t_{k+1} - t_k)``; the last sample's force is not applied within
    the record and does not count.

NaN marks an undefined value; :func:`jsonable` turns it into ``None`` for JSON.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

METRIC_KEYS: tuple[str, ...] = (
    "settling_time_s",
    "overshoot_m",
    "final_error_m",
    "max_swing_deg",
    "residual_swing_deg",
    "peak_force_n",
    "effort_n2s",
)
"""The metrics, in the order of tables and CSV columns."""

SETTLING_FRACTION = 0.02
"""Settling band as a fraction of the move distance."""
MIN_BAND = 1e-3
"""[m] smallest settling band (for very short or zero moves)."""
V_STOP = 0.01
"""[m/s] the trolley has stopped once |x_dot| stays at or below this."""


def _first_index_after_last_violation(ok: np.ndarray) -> int | None:
    """Index of the first sample from which ``ok`` holds to the end; None if ok[-1] fails."""
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return 0 if bad.size == 0 else int(bad[-1]) + 1


def settling_index(x, target: float, fraction: float = SETTLING_FRACTION, min_band=MIN_BAND):
    """Index of the first sample after which x stays within the settling band, or None."""
    x = np.asarray(x, dtype=float)
    band = max(fraction * abs(target - x[0]), min_band)
    return _first_index_after_last_violation(np.abs(x - target) <= band)


def stop_index(x_dot, v_stop: float = V_STOP):
    """Index of the first sample after which |x_dot| <= v_stop to the end, or None."""
    return _first_index_after_last_violation(np.abs(np.asarray(x_dot, dtype=float)) <= v_stop)


def compute_metrics(
    t,
    x,
    x_dot,
    theta,
    force,
    target: float,
    *,
    fraction: float = SETTLING_FRACTION,
    min_band: float = MIN_BAND,
    v_stop: float = V_STOP,
) -> dict[str, float]:
    """The metrics of the module docstring, keys :data:`METRIC_KEYS`, SI units and deg.

    Parameters
    ----------
    t : array_like
        Sample times [s], strictly increasing.
    x, x_dot : array_like
        Trolley position [m] and velocity [m/s].
    theta : array_like
        Payload swing [rad].
    force : array_like
        Force command [N] computed at each sample (held to the next).
    target : float
        p_d [m].

    Raises
    ------
    ValueError
        If the arrays are empty, of different lengths, not finite, or t is not strictly
        increasing.
    """
    arrs = [np.asarray(a, dtype=float).ravel() for a in (t, x, x_dot, theta, force)]
    t, x, x_dot, theta, force = arrs
    n = t.size
    if n == 0:
        raise ValueError("metrics need at least one sample")
    if any(a.size != n for a in arrs):
        raise ValueError(
            f"t, x, x_dot, theta, force must have equal lengths, got {[a.size for a in arrs]}"
        )
    if not all(np.all(np.isfinite(a)) for a in arrs) or not math.isfinite(target):
        raise ValueError("metrics need finite samples and target")
    if n > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError("t must be strictly increasing")

    k_settle = settling_index(x, target, fraction, min_band)
    settling = math.nan if k_settle is None else float(t[k_settle] - t[0])

    direction = math.copysign(1.0, target - x[0]) if target != x[0] else 0.0
    if direction:
        overshoot = max(0.0, float(np.max((x - target) * direction)))
    else:
        overshoot = float(np.max(np.abs(x - target)))

    swing = np.degrees(np.abs(theta))
    k_stop = stop_index(x_dot, v_stop)
    residual = math.nan if k_stop is None else float(np.max(swing[k_stop:]))

    effort = float(np.sum(force[:-1] ** 2 * np.diff(t))) if n > 1 else 0.0
    return {
        "settling_time_s": settling,
        "overshoot_m": overshoot,
        "final_error_m": float(x[-1] - target),
        "max_swing_deg": float(np.max(swing)),
        "residual_swing_deg": residual,
        "peak_force_n": float(np.max(np.abs(force))),
        "effort_n2s": effort,
    }


def metrics_of_trajectory(traj, **kwargs) -> dict[str, float]:
    """:func:`compute_metrics` of a :class:`~crane_control.simulate.Trajectory`."""
    return compute_metrics(
        traj.t, traj.x, traj.x_dot, traj.theta, traj.force, traj.target, **kwargs
    )


def jsonable(metrics: Mapping[str, float]) -> dict[str, float | None]:
    """The metrics with NaN (undefined) as None, for ``json.dump``."""
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in metrics.items()}
