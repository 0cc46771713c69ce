"""One batch of closed-loop runs as plain, picklable data, and its evaluation (pure).

A :class:`RunSet` is what the design tools send to a worker: the law (by registry name),
its gains and nominal plant, the simulated plants, and the payload force of each run as
one row per distinct disturbance. :func:`evaluate` runs it on the compiled metrics kernel
(:mod:`crane_control.design.kernel`) and returns one row of
:data:`~crane_control.design.kernel.COLUMNS` per plant. The law keeps its nominal plant
whatever the simulated ones are, as on the real testbed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from crane_control.laws import LAWS
from crane_control.loop import DEFAULT_MAX_FORCE
from crane_control.metrics import MIN_BAND, SETTLING_FRACTION, V_STOP
from crane_control.scenarios import CASES, load_case
from crane_control.simulate import LOCKSTEP_T0, lockstep_stamp_ns
from crane_sim.model import REST, CraneParams, plant_constants


@dataclass(frozen=True)
class Settings:
    """What every run of a design study shares."""

    duration: float = 20.0  # [s]
    dt: float = 1e-3  # [s]
    target: float = 0.6  # [m] p_d
    max_force: float = DEFAULT_MAX_FORCE  # [N]
    start: tuple[float, float, float, float] = tuple(REST)  # x, x_dot, theta, theta_dot

    @property
    def steps(self) -> int:
        return round(self.duration / self.dt)


@dataclass(frozen=True)
class RunSet:
    """Runs of one law with one set of gains: run i simulates ``plants[i]`` with the
    payload force row ``forces[force_index[i]]`` (an empty ``forces`` means none)."""

    law: str
    gains: Mapping[str, object]
    nominal: CraneParams
    plants: Sequence[CraneParams]
    settings: Settings = field(default_factory=Settings)
    forces: np.ndarray | None = None  # (rows, steps) [N]
    force_index: Sequence[int] | None = None


def force_row(payload_force: Callable[[float], float] | None, s: Settings) -> np.ndarray:
    """The payload force [N] over each step k (evaluated at k dt, as ``simulate`` does)."""
    row = np.zeros(max(s.steps, 1))
    if payload_force is not None:
        for k in range(s.steps):
            row[k] = payload_force(k * s.dt)
    return row


def evaluate(rs: RunSet) -> np.ndarray:
    """One metrics row (:data:`~crane_control.design.kernel.COLUMNS`) per plant of ``rs``.

    Raises ValueError for an unknown law, invalid gains, plants or settings.
    """
    from crane_control.design.kernel import COLUMNS, metrics_kernel
    from crane_control.laws.common import CachedLaw
    from crane_control.loop import ControlLoop

    if rs.law not in LAWS:
        raise ValueError(f"unknown law {rs.law!r}")
    law = LAWS[rs.law](dict(rs.gains) or None, rs.nominal)
    if not isinstance(law, CachedLaw) or not hasattr(type(law).Record, "_fields"):
        raise ValueError(f"law '{law.name}' cannot be batched: not written as start/step")
    s = rs.settings
    loop = ControlLoop(law, target=s.target, max_force=s.max_force)  # validates them
    pcs = []
    for i, p in enumerate(rs.plants):
        reason = p.validate()
        if reason:
            raise ValueError(f"plant {i}: {reason}")
        pcs.append(plant_constants(p))
    out = np.empty((len(pcs), len(COLUMNS)))
    if not pcs:
        return out
    if not (s.dt > 0.0 and s.duration >= s.dt):
        raise ValueError(f"need dt > 0 and duration >= dt, got {s.dt!r}, {s.duration!r}")
    n = s.steps
    dt_law = (lockstep_stamp_ns(1, s.dt, LOCKSTEP_T0) - lockstep_stamp_ns(0, s.dt)) * 1e-9
    if not dt_law <= loop.max_gap:
        raise ValueError(f"dt must be <= max_gap {loop.max_gap:g} s, got {s.dt!r}")
    if rs.forces is None or len(rs.forces) == 0:
        forces, idx = np.zeros((1, max(n, 1))), np.zeros(len(pcs), dtype=np.int64)
    else:
        forces = np.ascontiguousarray(rs.forces, dtype=float)
        idx = np.asarray(rs.force_index, dtype=np.int64)
        if idx.shape != (len(pcs),) or forces.shape[1] < n or idx.min() < 0:
            raise ValueError("forces / force_index do not match the plants and steps")
    start = tuple(float(v) for v in s.start)
    band = max(SETTLING_FRACTION * abs(loop.target - start[0]), MIN_BAND)
    batch = metrics_kernel(type(law))
    batch(
        law.run_constants,
        loop.target,
        start,
        n,
        s.dt,
        dt_law,
        loop.max_force,
        np.array(pcs),
        forces,
        idx,
        band,
        V_STOP,
        out,
    )
    return out


@dataclass(frozen=True)
class CaseRun:
    """What one case of :data:`crane_control.scenarios.CASES` runs: its simulated plant,
    the payload force over the run, the nominal plant and the target."""

    name: str
    plant: CraneParams
    payload_force: Callable[[float], float] | None
    nominal: CraneParams
    target: float


def case_runs(params_dir, names: Sequence[str] | None = None) -> list[CaseRun]:
    """The cases of the registry (all, in its order, or ``names``), from the parameter
    files in ``params_dir`` (the files the nodes load)."""
    runs = []
    for name in names if names is not None else list(CASES):
        plant, disturbance, nominal, target = load_case(name, params_dir)[:4]
        runs.append(CaseRun(name, plant, disturbance, nominal, float(target)))
    return runs
