"""Robust gain tuning of one law with CMA-ES (the ``cma`` package) (pure).

The problem (:class:`Problem`) is the law, its search space
(:mod:`crane_control.design.space`), the runs every candidate is judged on -- the cases of
:data:`crane_control.scenarios.CASES` (each with its plant and payload force) and the
sampled plants -- and the cost (:mod:`crane_control.design.cost`). :func:`tune` evaluates
the starting gains, then asks CMA-ES for one generation after the other and evaluates each
generation's candidates together (in-process or on a Dask cluster, in order), while the
next generation would still fit into the budget. The result is the best gain set
evaluated, so the tuned cost is never above the starting one. The same seed gives the same
candidates, costs and result wherever they were evaluated.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from crane_control.design.cost import INVALID, robust_cost, run_costs
from crane_control.design.kernel import COLUMNS
from crane_control.design.runs import CaseRun, RunSet, Settings, evaluate, force_row
from crane_control.design.space import SearchSpace
from crane_control.laws import LAWS
from crane_control.metrics import METRIC_KEYS
from crane_sim.model import CraneParams


@dataclass
class Problem:
    """What a candidate is judged on."""

    space: SearchSpace
    nominal: CraneParams
    cases: Sequence[CaseRun]
    plants: Sequence[CraneParams]
    settings: Settings
    weights: dict[str, float]
    forces: np.ndarray = field(init=False)
    index: list[int] = field(init=False)

    def __post_init__(self) -> None:
        rows = [force_row(c.payload_force, self.settings) for c in self.cases]
        rows.append(force_row(None, self.settings))
        self.forces = np.array(rows)
        self.index = [*range(len(self.cases)), *([len(self.cases)] * len(self.plants))]

    @property
    def labels(self) -> list[str]:
        """One name per run: the cases, then ``plant-<i>``."""
        return [c.name for c in self.cases] + [f"plant-{i}" for i in range(len(self.plants))]

    def runset(self, gains) -> RunSet:
        plants = [c.plant for c in self.cases] + list(self.plants)
        return RunSet(
            self.space.law, gains, self.nominal, plants, self.settings, self.forces, self.index
        )

    def cost(self, m: np.ndarray) -> float:
        s = self.settings
        return robust_cost(m, self.weights, s.duration, s.max_force)

    def per_run(self, m: np.ndarray) -> dict[str, dict[str, float | None]]:
        """{run label: its metrics and J_run} (None for undefined values)."""
        s = self.settings
        j = run_costs(m, self.weights, s.duration, s.max_force)
        out = {}
        for label, row, jr in zip(self.labels, m, j, strict=True):
            vals = {k: float(row[COLUMNS.index(k)]) for k in (*METRIC_KEYS, "peak_raw_force_n")}
            vals["cost"] = float(jr)
            out[label] = {k: (None if v != v else v) for k, v in vals.items()}
        return out


def valid(law: str, gains) -> bool:
    return not LAWS[law].validate(gains)


def _evaluate_or_none(rs: RunSet | None):
    return None if rs is None else evaluate(rs)


@dataclass
class Result:
    gains_initial: dict
    gains_tuned: dict
    cost_initial: float
    cost_tuned: float
    metrics_initial: np.ndarray
    metrics_tuned: np.ndarray
    history: list[dict]  # one per evaluation: {"evaluation", "generation", "cost", "best"}
    evaluations: int
    generations: int
    stop: str


def tune(
    problem: Problem,
    budget: int,
    seed: int,
    sigma0: float = 0.5,
    mapper: Callable | None = None,
    progress: Callable[[int, float], None] | None = None,
) -> Result:
    """CMA-ES on ``problem`` with at most ``budget`` evaluations (the first is the start).

    ``mapper(fn, items)`` evaluates in order (default: here); ``progress(n, best)`` after
    each batch of n evaluations. CMA-ES gets the seed ``seed + 1`` (its 0 means "from the
    clock").
    """
    import cma

    mapper = mapper or (lambda fn, items: map(fn, items))
    space = problem.space
    law = space.law
    lo, hi = space.bounds()
    u0 = space.start()
    g0 = space.start_gains()
    if not valid(law, g0):
        raise ValueError(f"the starting gains of {law} are refused: {LAWS[law].validate(g0)}")
    (m0,) = list(mapper(evaluate, [problem.runset(g0)]))
    c0 = problem.cost(m0)
    best = (c0, g0, m0)
    history = [{"evaluation": 1, "generation": 0, "cost": c0, "best": c0}]
    if progress:
        progress(1, c0)
    es = cma.CMAEvolutionStrategy(
        list(u0),
        sigma0,
        {"bounds": [list(lo), list(hi)], "seed": seed + 1, "verbose": -9, "maxiter": 10**6},
    )
    evals, gen = 1, 0
    while not es.stop() and evals + es.popsize <= budget:
        xs = es.ask()
        gains = [space.gains(x) for x in xs]
        ok = [valid(law, g) for g in gains]
        tasks = [problem.runset(g) if k else None for g, k in zip(gains, ok, strict=True)]
        results = list(mapper(_evaluate_or_none, tasks))
        costs = [INVALID if m is None else problem.cost(m) for m in results]
        es.tell(xs, costs)
        gen += 1
        for g, m, c in zip(gains, results, costs, strict=True):
            evals += 1
            if m is not None and c < best[0]:
                best = (c, g, m)
            history.append({"evaluation": evals, "generation": gen, "cost": c, "best": best[0]})
        if progress:
            progress(len(xs), best[0])
    stop = ", ".join(es.stop()) or "budget"
    return Result(g0, best[1], c0, best[0], m0, best[2], history, evals, gen, stop)


def plot_convergence(history: Sequence[dict], path, title: str = "") -> None:
    """Cost of every evaluation and the best so far against the evaluations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [h["evaluation"] for h in history]
    fig, ax = plt.subplots(figsize=(7, 4))
    costs = [min(h["cost"], 1e3) for h in history]
    ax.semilogy(n, costs, ".", ms=3, alpha=0.5, label="candidate (capped at 1e3)")
    ax.semilogy(n, [h["best"] for h in history], "-", lw=1.5, label="best so far")
    ax.set_xlabel("evaluation")
    ax.set_ylabel("robust cost")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
