"""The robust cost of a gain set: one number over many runs (pure).

Each run (a plant and its payload force) gets

``J_run = w_settling * T_s / 10 s + w_swing * max|theta| / 5 deg + w_error * |e_final| / 2 cm
+ w_effort * int F^2 dt / 1000 N^2 s``

(the scales are the goals of ``scripts/robustness``, so each term is about 1 at its goal),
with a run that never settles counted as settling at twice the run length. The constraint
"the law asks no more than ``max_force``" (its largest finite output before saturation; the
force sent is clamped anyway) adds ``w_force * (1 + excess / max_force)`` when violated,
and a run whose state leaves the finite numbers costs :data:`DIVERGED`. The gain set's cost
is ``(1 - w_worst) * mean(J_run) + w_worst * max(J_run)``: good on average and on the worst
plant. Gains the law refuses (its own cross-gain rules) cost :data:`INVALID`.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping

import numpy as np

from crane_control.design.kernel import COLUMNS

DEFAULT_WEIGHTS: dict[str, float] = {
    "settling": 1.0,
    "swing": 1.0,
    "error": 1.0,
    "effort": 0.1,
    "force": 10.0,
    "worst": 0.5,
}
"""The weights (``--weights settling=2,effort=0``); ``worst`` must be within [0, 1]."""

SCALES = {"settling": 10.0, "swing": 5.0, "error": 0.02, "effort": 1000.0}
"""What each term is divided by: s, deg, m, N^2 s."""

DIVERGED = 1e3
INVALID = 1e4


def parse_weights(text: str | None) -> dict[str, float]:
    """``name=value,...`` laid over :data:`DEFAULT_WEIGHTS`; ValueError with one line."""
    w = dict(DEFAULT_WEIGHTS)
    if not text:
        return w
    for item in text.split(","):
        name, eq, val = item.partition("=")
        name = name.strip()
        if name not in w or not eq:
            close = difflib.get_close_matches(name, list(w), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise ValueError(
                f"--weights {item!r}: expected NAME=value with NAME one of {', '.join(w)}{hint}"
            )
        try:
            v = float(val)
        except ValueError:
            raise ValueError(f"--weights {item!r}: {val!r} is not a number") from None
        if not (math.isfinite(v) and v >= 0.0) or (name == "worst" and v > 1.0):
            raise ValueError(f"--weights {item!r}: must be >= 0 (worst: within [0, 1])")
        w[name] = v
    return w


def run_costs(m: np.ndarray, w: Mapping[str, float], duration: float, max_force: float):
    """J_run for each metrics row of ``m`` (:data:`~crane_control.design.kernel.COLUMNS`)."""
    col = {k: m[:, COLUMNS.index(k)] for k in COLUMNS}
    settle = np.where(np.isnan(col["settling_time_s"]), 2.0 * duration, col["settling_time_s"])
    j = (
        w["settling"] * settle / SCALES["settling"]
        + w["swing"] * col["max_swing_deg"] / SCALES["swing"]
        + w["error"] * np.abs(col["final_error_m"]) / SCALES["error"]
        + w["effort"] * col["effort_n2s"] / SCALES["effort"]
    )
    excess = col["peak_raw_force_n"] - max_force
    j = j + np.where(excess > 0.0, w["force"] * (1.0 + excess / max_force), 0.0)
    bad = (col["diverged"] != 0.0) | ~np.isfinite(j)
    return np.where(bad, DIVERGED, j)


def robust_cost(m: np.ndarray, w: Mapping[str, float], duration: float, max_force: float):
    """The gain set's cost over the runs of ``m``."""
    j = run_costs(m, w, duration, max_force)
    return float((1.0 - w["worst"]) * j.mean() + w["worst"] * j.max())
