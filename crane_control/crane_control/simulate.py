"""Closed-loop runs on the pure model: the same loop the controller node runs.

Sample k is stamped ``t0 + k dt`` in integer nanoseconds, the law sees it through
:class:`~crane_control.loop.ControlLoop`, and the force it returns is held over the RK4 step
from k to k+1 — exactly the lock-step exchange of the simulator and controller nodes, so a
lock-step ROS run reproduces these numbers (the node tests check that to 1e-12).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from crane_control.laws.base import ControlLaw
from crane_control.laws.common import CachedLaw
from crane_control.loop import DEFAULT_MAX_FORCE, TRANSFER_LABEL, ControlLoop, LoopCounters
from crane_control.reference import STEP, ReferenceSpec, samples
from crane_sim.model import REST, CraneParams, PlantState, plant_constants, rk4

LOCKSTEP_T0 = 1.0
"""Stamp of the first sample [s]. Not 0: a zero stamp means "unset header" to receivers."""


def lockstep_stamp_ns(k: int, dt: float, t0: float = LOCKSTEP_T0) -> int:
    """Stamp of sample ``k`` [ns]: ``t0 + k dt`` computed in integer nanoseconds, so every
    party of a lock-step run (simulator, controller, tests) gets the same integer."""
    return round(t0 * 1e9) + k * round(dt * 1e9)


@dataclass
class Trajectory:
    """A closed-loop run, one entry per sample (``n = duration / dt + 1``), SI units."""

    t: np.ndarray  # [s] time since the first sample
    x: np.ndarray  # [m]
    x_dot: np.ndarray  # [m/s]
    theta: np.ndarray  # [rad]
    theta_dot: np.ndarray  # [rad/s]
    force: np.ndarray  # [N] command computed from sample k (applied from k to k+1)
    record: dict[str, np.ndarray]  # the loop's record after each update (law + bias)
    target: float  # [m] p_d at the end of the run
    law: str  # name of the law at the end of the run
    counters: LoopCounters = field(default_factory=LoopCounters)  # the loop's counts
    force_raw: np.ndarray | None = None  # [N] law output before saturation
    reference: np.ndarray | None = None  # [m] p_d(t) the law tracked at each sample


def simulate(
    law: ControlLaw,
    plant: CraneParams | None = None,
    duration: float = 20.0,
    dt: float = 1e-3,
    start: PlantState = REST,
    target: float = 0.6,
    max_force: float = DEFAULT_MAX_FORCE,
    payload_force: Callable[[float], float] | None = None,
    t0: float = LOCKSTEP_T0,
    before_step: Callable[[int, ControlLoop], None] | None = None,
    compiled: bool = False,
    reference: ReferenceSpec = STEP,
) -> Trajectory:
    """Run ``law`` against the model for ``duration`` [s].

    Parameters
    ----------
    law : ControlLaw
        The law to run (it is reset by the first sample).
    plant : CraneParams, optional
        The simulated crane (default: the testbed). The law keeps its own nominal plant.
    duration, dt : float
        Run length and sample period [s].
    start : PlantState
        Initial state.
    target : float
        p_d [m].
    max_force : float
        Saturation [N].
    payload_force : callable, optional
        ``payload_force(t)``: a horizontal disturbance on the payload [N], ``t`` in
        seconds since the start (Case 3: :func:`crane_sim.model.case3_disturbance`).
    t0 : float
        Stamp of the first sample [s].
    before_step : callable, optional
        ``before_step(k, loop)`` runs before sample k is handed to the loop: change the
        target (``loop.set_target``), switch the law or restart there, as a parameter
        set between two lock-step samples does in the node.
    compiled : bool
        Run the law's and the model's own functions compiled by numba
        (:mod:`crane_control.compiled`): the same Trajectory to 1e-12, many times faster
        once compiled, at a compile cost once per law and process (docs/performance.md).
        It applies to a law written as ``start``/``step`` functions, without
        ``before_step``, with a sample period the loop integrates (``dt <= max_gap``);
        elsewhere the plain loop runs.
    reference : ReferenceSpec
        The path p_d(t) from the start position to ``target`` (:mod:`crane_control.reference`;
        default: the step). The law tracks it through the loop, the compiled path takes
        the same samples (:func:`crane_control.reference.samples`).

    A law that raises propagates its exception (``catch_law_errors=False``), so a law bug
    is a traceback here, not a silent 0 N. If ``before_step`` switches the law, ``record``
    holds NaN for the samples whose law has other labels than the first one.
    """
    plant = plant if plant is not None else CraneParams()
    n = round(duration / dt)
    loop = ControlLoop(
        law, target=target, max_force=max_force, catch_law_errors=False, reference=reference
    )
    stamp0_ns = lockstep_stamp_ns(0, dt, t0)
    dt_ns = lockstep_stamp_ns(1, dt, t0) - stamp0_ns
    if compiled and before_step is None and _compilable(law, loop, dt_ns):
        return _run_compiled(law, loop, plant, n, dt, dt_ns, start, payload_force)
    refs: list[float] = []
    labels = loop.labels
    nan_rec = (math.nan,) * len(labels)
    # Lists of tuples, converted once at the end: a numpy row assignment per step costs
    # more than the law.
    rows: list[tuple[float, ...]] = []
    recs: list[tuple[float, ...]] = []
    add_row, add_rec = rows.append, recs.append
    step = loop.step
    pc = plant_constants(plant)
    s = start
    for k in range(n + 1):
        if before_step is not None:
            before_step(k, loop)
        r = step(s, stamp0_ns + k * dt_ns)
        if r is None:
            f = f_raw = 0.0
        else:
            f, f_raw = r.force, r.force_raw
        add_row((s.x, s.x_dot, s.theta, s.theta_dot, f, f_raw))
        add_rec(loop.record() if loop.labels == labels else nan_rec)
        refs.append(loop.reference_position)
        if k < n:
            f_d = payload_force(k * dt) if payload_force is not None else 0.0
            s = PlantState(*rk4(s, f, f_d, dt, pc))
    xs = np.array(rows, dtype=float)
    rec = np.array(recs, dtype=float).reshape(n + 1, len(labels))
    record = {lab: rec[:, i] for i, lab in enumerate(labels)}
    return _trajectory(loop, dt, xs, xs[:, 4], xs[:, 5], record, np.array(refs))


def _compilable(law: ControlLaw, loop: ControlLoop, dt_ns: int) -> bool:
    """Whether the compiled closed loop reproduces the plain one for this run."""
    cls = type(law)
    return (
        isinstance(law, CachedLaw)
        and hasattr(cls.Record, "_fields")
        and cls.update is CachedLaw.update  # a subclass that changes how the law runs
        and cls.reset is CachedLaw.reset  # is run by the plain loop
        and 0 < dt_ns * 1e-9 <= loop.max_gap
    )


def _run_compiled(law, loop, plant, n, dt, dt_ns, start, payload_force) -> Trajectory:
    """``simulate`` through :func:`crane_control.compiled.kernels`; leaves the law and
    the loop's counters as the plain loop would."""
    from crane_control.compiled import tracking_kernels  # numba: only when asked for

    run, _ = tracking_kernels(type(law))
    f_d = np.zeros(max(n, 1))
    if payload_force is not None:
        for k in range(n):
            f_d[k] = payload_force(k * dt)
    traj = np.empty((n + 1, 6))
    rec = np.empty((n + 1, len(law.Record._fields)))
    c = law.run_constants
    state = (float(start[0]), float(start[1]), float(start[2]), float(start[3]))
    refs = np.array(samples(loop.reference, state[0], loop.target, n, dt_ns))
    pc = plant_constants(plant)
    _, z, r, _, _, _ = run(c, refs, state, n, dt, dt_ns * 1e-9, loop.max_force, pc, f_d, traj, rec)
    law.restore(float(refs[-1]), z, r)
    loop.counters = _counters(traj[:, 4], traj[:, 5])
    record = {lab: rec[:, i] for i, lab in enumerate(law.Record._fields)}
    record[TRANSFER_LABEL] = np.zeros(n + 1)  # no law switch: no transfer bias
    return _trajectory(loop, dt, traj, traj[:, 5], traj[:, 4], record, refs)


def _counters(raw: np.ndarray, force: np.ndarray) -> LoopCounters:
    """The counters :class:`ControlLoop` keeps, for a lock-step run with these outputs."""
    bad = ~np.isfinite(raw)
    sat = ~bad & (force != raw)

    def episodes(flags: np.ndarray) -> int:
        return int(np.count_nonzero(flags[1:] & ~flags[:-1]) + (flags.size > 0 and flags[0]))

    return LoopCounters(
        steps=raw.size,
        nonfinite_forces=int(np.count_nonzero(bad)),
        nonfinite_episodes=episodes(bad),
        saturated_steps=int(np.count_nonzero(sat)),
        saturation_episodes=episodes(sat),
        restarts=1 + int(np.count_nonzero(bad[:-1])),
    )


def _trajectory(
    loop: ControlLoop,
    dt: float,
    columns: np.ndarray,
    force: np.ndarray,
    force_raw: np.ndarray,
    record: dict[str, np.ndarray],
    reference: np.ndarray,
) -> Trajectory:
    """A Trajectory from the per-sample ``columns`` (x, x_dot, theta, theta_dot first)."""
    return Trajectory(
        t=np.arange(columns.shape[0]) * dt,
        x=columns[:, 0],
        x_dot=columns[:, 1],
        theta=columns[:, 2],
        theta_dot=columns[:, 3],
        force=force,
        record=record,
        target=loop.target,
        law=loop.law.name,
        counters=loop.counters,
        force_raw=force_raw,
        reference=reference,
    )
