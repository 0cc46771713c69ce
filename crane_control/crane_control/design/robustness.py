"""The robustness study of ``scripts/robustness``: laws x plants, its CSV, heatmaps and
summary (pure; matplotlib only for the figures).

Every law keeps its gains and its nominal model while the simulated plant varies, as on
the real testbed. Rows are written to the CSV chunk by chunk as they come back, in the
order of the study (law, then plant), so an interrupted study leaves a valid CSV of the
rows done so far and the same seed gives the same file wherever the runs were done.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from crane_control.design.runs import RunSet, Settings, evaluate
from crane_control.metrics import METRIC_KEYS
from crane_sim.model import CraneParams

CHUNK = 100
"""Plants per task: small enough for a smooth progress bar and a prompt Ctrl-C, large
enough that the kernel call dominates."""

GOALS: dict[str, float] = {"settling_time_s": 10.0, "final_error_m": 0.02, "max_swing_deg": 5.0}
"""The goals of the summary: settled (2 % band) within 10 s, |final error| <= 2 cm, max
swing <= 5 deg."""

HEATMAP_METRICS: tuple[str, ...] = ("max_swing_deg", "settling_time_s", "final_error_m")
"""The metrics drawn per law (final error as its magnitude)."""


def chunks(
    laws: Sequence[str],
    gains: Mapping[str, Mapping],
    nominal: CraneParams,
    plants: Sequence[CraneParams],
    settings: Settings,
    size: int = CHUNK,
) -> list[RunSet]:
    """The study as tasks: per law, the plants in slices of ``size``."""
    return [
        RunSet(law, dict(gains.get(law) or {}), nominal, list(plants[i : i + size]), settings)
        for law in laws
        for i in range(0, len(plants), size)
    ]


def within_goals(row: Mapping[str, float], goals: Mapping[str, float] = GOALS) -> dict[str, bool]:
    """Which goals a row meets (an undefined value, NaN, meets none)."""

    def le(v: float, lim: float) -> bool:
        return not math.isnan(v) and v <= lim

    return {
        "settling_time_s": le(row["settling_time_s"], goals["settling_time_s"]),
        "final_error_m": le(abs(row["final_error_m"]), goals["final_error_m"]),
        "max_swing_deg": le(row["max_swing_deg"], goals["max_swing_deg"]),
    }


class CsvRows:
    """``robustness.csv``: header first, then rows appended and flushed chunk by chunk."""

    def __init__(self, path: Path, varied: Sequence[str]) -> None:
        self.columns = ["law", *varied, *METRIC_KEYS]
        self.varied = list(varied)
        self.f = open(path, "w", newline="")
        self.w = csv.writer(self.f)
        self.w.writerow(self.columns)
        self.f.flush()

    def add(self, law: str, plants: Sequence[CraneParams], metrics: np.ndarray) -> list[dict]:
        rows = []
        for p, m in zip(plants, metrics, strict=True):
            row = {"law": law, **{k: getattr(p, k) for k in self.varied}}
            row.update({k: float(m[j]) for j, k in enumerate(METRIC_KEYS)})
            rows.append(row)
        self.w.writerows([[_cell(r[c]) for c in self.columns] for r in rows])
        self.f.flush()
        return rows

    def close(self) -> None:
        self.f.close()


def _cell(v: object) -> str:
    return repr(v) if isinstance(v, float) else str(v)


def run_study(tasks: Sequence[RunSet], out: CsvRows, mapper, progress=None) -> list[dict]:
    """Evaluate ``tasks`` with ``mapper(fn, items)`` (in order) and append their rows to
    ``out``; ``progress.update(n)`` after each task. Returns every row."""
    rows: list[dict] = []
    for rs, metrics in zip(tasks, mapper(evaluate, tasks), strict=True):
        rows += out.add(rs.law, rs.plants, metrics)
        if progress is not None:
            progress.update(len(rs.plants))
    return rows


def summary_markdown(
    rows: Iterable[Mapping], laws: Sequence[str], command: str, goals: Mapping[str, float] = GOALS
) -> str:
    """``summary.md``: per law, the share of plants within each goal and all of them."""
    lines = [
        "# Robustness summary",
        "",
        f"Command: `{command}`. Share of the plants where the law meets: settling (2 % band)"
        f" <= {goals['settling_time_s']:g} s, |final error| <= {100 * goals['final_error_m']:g}"
        f" cm, max swing <= {goals['max_swing_deg']:g} deg; worst values over the plants"
        " (n/a: never settled or diverged on some plant).",
        "",
        "| law | plants | settling | final error | swing | all three | worst settling s |"
        " worst abs(error) m | worst swing deg |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    by_law: dict[str, list] = {law: [] for law in laws}
    for r in rows:
        by_law.setdefault(r["law"], []).append(r)
    for law, rs in by_law.items():
        if not rs:
            continue
        ok = [within_goals(r, goals) for r in rs]
        share = {k: sum(o[k] for o in ok) / len(rs) for k in GOALS}
        every = sum(all(o.values()) for o in ok) / len(rs)

        def worst(key: str, rs=rs) -> str:
            vals = [abs(r[key]) for r in rs]
            return "n/a" if any(math.isnan(v) for v in vals) else f"{max(vals):.3g}"

        lines.append(
            f"| {law} | {len(rs)} | {share['settling_time_s']:.0%} | "
            f"{share['final_error_m']:.0%} | {share['max_swing_deg']:.0%} | {every:.0%} | "
            f"{worst('settling_time_s')} | {worst('final_error_m')} | {worst('max_swing_deg')} |"
        )
    return "\n".join(lines) + "\n"


def heatmap_grid(rows: Sequence[Mapping], law: str, axes: Sequence, metric: str) -> np.ndarray:
    """The metric of ``law`` over the first two grid axes (rows: the second axis), the worst
    (largest magnitude; NaN if any is NaN) over any further axes."""
    a0, a1 = axes[0], axes[1]
    idx0 = {v: i for i, v in enumerate(a0.values)}
    idx1 = {v: i for i, v in enumerate(a1.values)}
    grid = np.full((len(a1.values), len(a0.values)), -np.inf)
    for r in rows:
        if r["law"] != law:
            continue
        i, j = idx1[r[a1.name]], idx0[r[a0.name]]
        v = abs(r[metric])
        grid[i, j] = np.nan if (math.isnan(v) or math.isnan(grid[i, j])) else max(grid[i, j], v)
    grid[np.isneginf(grid)] = np.nan
    return grid


_LABELS = {
    "max_swing_deg": ("max swing [deg]", "viridis"),
    "settling_time_s": ("settling time (2 %) [s]", "magma"),
    "final_error_m": ("|final error| [m]", "cividis"),
}


def plot_heatmaps(rows, laws, axes, out: Path, title: str = "") -> list[Path]:
    """One PNG per law and metric of :data:`HEATMAP_METRICS` and one overview
    (``heatmaps.png``, laws x metrics); grey: undefined (never settled, or diverged)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a0, a1 = axes[0], axes[1]
    ext = [*_edges(a0.values), *_edges(a1.values)]  # cells centred on the grid values
    paths = []
    grids = {(law, m): heatmap_grid(rows, law, axes, m) for law in laws for m in HEATMAP_METRICS}

    def draw(ax, law, m):
        label, cmap = _LABELS[m]
        cm = plt.get_cmap(cmap).with_extremes(bad="0.75")
        g = grids[(law, m)]
        im = ax.imshow(
            g, origin="lower", aspect="auto", extent=ext, cmap=cm, interpolation="nearest"
        )
        ax.set_xlabel(a0.name)
        ax.set_ylabel(a1.name)
        ax.set_title(f"{law}: {label}", fontsize=9)
        return im, label

    for law in laws:
        for m in HEATMAP_METRICS:
            fig, ax = plt.subplots(figsize=(5.5, 4))
            im, label = draw(ax, law, m)
            fig.colorbar(im, ax=ax, label=label)
            fig.tight_layout()
            p = out / f"heatmap-{law}-{m}.png"
            fig.savefig(p, dpi=100)
            plt.close(fig)
            paths.append(p)
    fig, axs = plt.subplots(
        len(laws),
        len(HEATMAP_METRICS),
        squeeze=False,
        figsize=(4.2 * len(HEATMAP_METRICS), 3.0 * len(laws)),
    )
    for i, law in enumerate(laws):
        for j, m in enumerate(HEATMAP_METRICS):
            im, label = draw(axs[i][j], law, m)
            fig.colorbar(im, ax=axs[i][j])
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    p = out / "heatmaps.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return [*paths, p]


def _edges(values) -> tuple[float, float]:
    """The outer edges of cells centred on evenly spaced ``values``."""
    h = (values[-1] - values[0]) / (2 * (len(values) - 1)) if len(values) > 1 else 0.5
    return values[0] - h, values[-1] + h
