"""Many closed-loop runs at once: any law on many simulated plants, compiled and parallel.

For tuning and Monte Carlo work (a sweep over payload mass and cable length, say). Each run
is :func:`crane_control.simulate.simulate` from ``start`` without a disturbance -- the
same law functions, the same model, the same loop rules -- compiled by numba
(:mod:`crane_control.compiled`) and spread over the cores;
``test/test_compiled.py`` holds every run equal to the plain ``simulate`` (1e-12). The law
uses its own nominal plant (``law.plant``) whatever the simulated ones are, as on the real
testbed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from crane_control.laws.base import ControlLaw
from crane_control.loop import DEFAULT_MAX_FORCE, TRANSFER_LABEL
from crane_control.reference import STEP, ReferenceSpec, samples
from crane_control.simulate import LOCKSTEP_T0, lockstep_stamp_ns
from crane_sim.model import REST, CraneParams, PlantState, plant_constants


@dataclass
class BatchResult:
    """Final state, a few per-run figures and the last record of a batch, each an array
    of length N (one entry per simulated plant)."""

    x: np.ndarray  # [m] final trolley position
    x_dot: np.ndarray  # [m/s] final trolley velocity
    theta: np.ndarray  # [rad] final swing
    theta_dot: np.ndarray  # [rad/s] final swing rate
    max_swing: np.ndarray  # [rad] max |theta| over the run
    peak_force: np.ndarray  # [N] max |F| sent over the run
    record: dict[str, np.ndarray]  # the law's record after the last update, by label


def simulate_batch(
    law: ControlLaw,
    plants: Sequence[CraneParams],
    duration: float = 20.0,
    dt: float = 1e-3,
    start: PlantState = REST,
    target: float = 0.6,
    max_force: float = DEFAULT_MAX_FORCE,
    reference: ReferenceSpec = STEP,
) -> BatchResult:
    """Run ``law`` (with its gains and nominal plant) from ``start`` on each of ``plants``,
    tracking ``reference`` to ``target`` (:mod:`crane_control.reference`; default the step).

    The law object itself is not changed. Raises ValueError for a law that is not written
    as ``start``/``step`` functions, for invalid plants or settings.
    """
    from crane_control.compiled import kernels, tracking_kernels  # numba: only when asked
    from crane_control.laws.common import CachedLaw
    from crane_control.loop import ControlLoop

    if not isinstance(law, CachedLaw) or not hasattr(type(law).Record, "_fields"):
        raise ValueError(
            f"law '{law.name}' cannot be batched: it is not written as start/step functions"
        )
    loop = ControlLoop(law, target=target, max_force=max_force, reference=reference)  # checks
    pcs = []
    for i, p in enumerate(plants):
        reason = p.validate() if isinstance(p, CraneParams) else "not a CraneParams"
        if reason:
            raise ValueError(f"plant {i}: {reason}")
        pcs.append(plant_constants(p))
    if not pcs:
        raise ValueError("simulate_batch needs at least one plant")
    if not (dt > 0.0 and duration >= 0.0):
        raise ValueError(f"dt must be > 0 s and duration >= 0 s, got {dt!r}, {duration!r}")
    n = round(duration / dt)
    dt_law = (lockstep_stamp_ns(1, dt, LOCKSTEP_T0) - lockstep_stamp_ns(0, dt, LOCKSTEP_T0)) * 1e-9
    if not dt_law <= loop.max_gap:
        raise ValueError(f"dt must be <= max_gap {loop.max_gap:g} s, got {dt!r}")
    dt_ns = lockstep_stamp_ns(1, dt, LOCKSTEP_T0) - lockstep_stamp_ns(0, dt, LOCKSTEP_T0)
    fields = type(law).Record._fields
    final = np.empty((len(pcs), 6))
    rec = np.empty((len(pcs), len(fields)))
    state = tuple(float(v) for v in start)
    c, pcs_a = law.run_constants, np.array(pcs)
    if reference.kind == "step":
        _, batch = kernels(type(law))
        batch(c, loop.target, state, n, dt, dt_law, loop.max_force, pcs_a, final, rec)
    else:
        _, batch_track = tracking_kernels(type(law))
        refs = np.array(samples(reference, state[0], loop.target, n, dt_ns))
        batch_track(c, refs, state, n, dt, dt_law, loop.max_force, pcs_a, final, rec)
    record = {lab: rec[:, i].copy() for i, lab in enumerate(fields)}
    record[TRANSFER_LABEL] = np.zeros(len(pcs))  # no law switch: no transfer bias
    return BatchResult(*(final[:, i].copy() for i in range(6)), record=record)


def plant_grid(
    payload_mass: Sequence[float], cable_length: Sequence[float], base: CraneParams | None = None
) -> list[CraneParams]:
    """One plant per (payload mass [kg], cable length [m]) pair, the rest from ``base``
    (testbed defaults); ValueError with the reason for an invalid pair."""
    base = base or CraneParams()
    mp, ln = list(payload_mass), list(cable_length)
    if len(mp) != len(ln):
        raise ValueError(
            f"payload_mass and cable_length must have equal length, got {len(mp)}, {len(ln)}"
        )
    return [
        base.with_(payload_mass=float(m), cable_length=float(l))
        for m, l in zip(mp, ln, strict=True)
    ]
