"""Closed-loop runs on the pure model: the same loop the controller node runs.

Sample k is stamped ``t0 + k dt`` in integer nanoseconds, the law sees it through
:class:`~crane_control.loop.ControlLoop`, and the force it returns is held over the RK4 step
from k to k+1 — exactly the lock-step exchange of the simulator and controller nodes, so a
lock-step ROS run reproduces these numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from crane_control.laws.base import ControlLaw
from crane_control.loop import ControlLoop
from crane_sim.model import REST, CraneParams, PlantState, rk4_step

LOCKSTEP_T0 = 1.0
"""Stamp of the first sample [s]. Not 0: a zero stamp means "unset header" to receivers."""


@dataclass
class Trajectory:
    """A closed-loop run, one entry per sample (``n = duration / dt + 1``), SI units."""

    t: np.ndarray  # [s] time since the first sample
    x: np.ndarray  # [m]
    x_dot: np.ndarray  # [m/s]
    theta: np.ndarray  # [rad]
    theta_dot: np.ndarray  # [rad/s]
    force: np.ndarray  # [N] command computed from sample k (applied from k to k+1)
    record: dict[str, np.ndarray]  # the law's internal record after each update
    target: float  # [m]
    law: str


def simulate(
    law: ControlLaw,
    plant: CraneParams | None = None,
    duration: float = 20.0,
    dt: float = 1e-3,
    start: PlantState = REST,
    target: float = 0.6,
    max_force: float = 100.0,
    payload_force: Callable[[float], float] | None = None,
    t0: float = LOCKSTEP_T0,
) -> Trajectory:
    """Run ``law`` against the model for ``duration`` [s].

    ``payload_force(t)`` is an optional horizontal disturbance on the payload [N], ``t``
    in seconds since the start (Case 3: :func:`crane_sim.model.case3_disturbance`).
    """
    plant = plant if plant is not None else CraneParams()
    n = round(duration / dt)
    dt_ns = round(dt * 1e9)
    t0_ns = round(t0 * 1e9)
    loop = ControlLoop(law, target=target, max_force=max_force)
    xs = np.empty((n + 1, 5))
    rec = np.full((n + 1, len(law.labels)), np.nan)
    s = start
    for k in range(n + 1):
        r = loop.step(s, t0_ns + k * dt_ns)
        f = r.force if r is not None else 0.0
        xs[k] = (s.x, s.x_dot, s.theta, s.theta_dot, f)
        rec[k] = law.record()
        if k < n:
            f_d = payload_force(k * dt) if payload_force is not None else 0.0
            s = rk4_step(s, f, dt, plant, f_d)
    return Trajectory(
        t=np.arange(n + 1) * dt,
        x=xs[:, 0],
        x_dot=xs[:, 1],
        theta=xs[:, 2],
        theta_dot=xs[:, 3],
        force=xs[:, 4],
        record={lab: rec[:, i] for i, lab in enumerate(law.labels)},
        target=target,
        law=law.name,
    )
