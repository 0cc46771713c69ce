"""Reading a run's log.csv, computing its metrics and drawing the paper-style figure.

No rclpy: used by ``scripts/experiment`` after the nodes have stopped, and by tests.
Plots use matplotlib's Agg backend (PNG, no screen needed).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from crane_control import metrics as _metrics


def load_log(path: str | Path):
    """log.csv -> pandas DataFrame (columns as the logger wrote them, SI units)."""
    import pandas as pd

    return pd.read_csv(path)


_PART = re.compile(r"log\.part(\d+)\.csv")


def log_parts(folder: str | Path) -> list[Path]:
    """The run's log files in the order the logger wrote them: ``log.csv``, then
    ``log.part2.csv``, ``log.part3.csv``, ... (a law switch to a law with other record
    entries continues in the next part)."""
    folder = Path(folder)
    numbered = sorted(
        (int(m.group(1)), p) for p in folder.iterdir() if (m := _PART.fullmatch(p.name))
    )
    first = folder / "log.csv"
    return ([first] if first.is_file() else []) + [p for _, p in numbered]


def load_run_log(folder: str | Path):
    """The whole run's log, every part in order, as one DataFrame; and the files read.

    Parts are concatenated on the columns every part has (time, state, target, force,
    ``law``...), in the first part's order: a column only some laws log (APD-SMC's P̂) is
    left out when the run switched to a law without it, since one law's entry is not
    another's. ``time_s`` counts from the run's first record in every part.
    """
    import pandas as pd

    files = log_parts(folder)
    if not files:
        raise FileNotFoundError(f"no log.csv in {folder}")
    frames = [pd.read_csv(f) for f in files]
    common = [c for c in frames[0].columns if all(c in f.columns for f in frames[1:])]
    df = pd.concat([f[common] for f in frames], ignore_index=True)
    return df, files


def run_metrics(df, target: float | None = None) -> dict[str, float]:
    """The metrics of :mod:`crane_control.metrics` for a logged run."""
    if target is None:
        target = float(df["target_m"].iloc[-1])
    return _metrics.compute_metrics(
        t=df["time_s"].to_numpy(float),
        x=df["x_m"].to_numpy(float),
        x_dot=df["x_dot_mps"].to_numpy(float),
        theta=df["theta_rad"].to_numpy(float),
        force=df["force_n"].to_numpy(float),
        target=target,
    )


def write_metrics(m: dict[str, float], path: str | Path) -> None:
    """metrics.json; non-finite values (e.g. a run that never settles) become null."""
    clean = {k: (float(v) if math.isfinite(float(v)) else None) for k, v in m.items()}
    Path(path).write_text(json.dumps(clean, indent=2) + "\n")


def plot_run(df, path: str | Path, title: str = "") -> None:
    """x, θ [deg], F and (if the law logs them) the estimates P̂ against time, like the
    paper's Figs. 3-9."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = df["time_s"].to_numpy(float)
    est = [c for c in df.columns if c.startswith("P_hat")]
    rows = 4 if est else 3
    fig, ax = plt.subplots(rows, 1, sharex=True, figsize=(8, 2.2 * rows), layout="constrained")
    target = df["target_m"].to_numpy(float)
    ax[0].plot(t, df["x_m"], label="x")
    ax[0].plot(t, target, "k--", lw=0.8, label="$p_d$")
    ax[0].set_ylabel("x [m]")
    ax[0].legend(loc="lower right")
    ax[1].plot(t, np.degrees(df["theta_rad"].to_numpy(float)))
    ax[1].set_ylabel("θ [deg]")
    ax[2].plot(t, df["force_n"])
    ax[2].set_ylabel("F [N]")
    if est:
        for c in est:
            ax[3].plot(t, df[c], label=_estimate_label(c))
        ax[3].set_ylabel("estimates")
        ax[3].legend(loc="best", fontsize="small")
    ax[-1].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


_UNIT_TEXT = {"kg": "kg", "n": "N", "ns2pm2": "N s²/m²"}


def _estimate_label(column: str) -> str:
    """``P_hat_2_n`` -> ``P̂2 [N]``."""
    parts = column.split("_")  # P, hat, index, unit
    if len(parts) == 4:
        return f"P̂{parts[2]} [{_UNIT_TEXT.get(parts[3], parts[3])}]"
    return column


def summary_lines(m: dict[str, float]) -> list[str]:
    """A short printed summary of the metrics (degrees in print, as the README says)."""

    def f(key: str, fmt: str) -> str:
        v = m.get(key)
        return "n/a" if v is None or not math.isfinite(v) else format(v, fmt)

    return [
        f"settling time (2 %)   {f('settling_time_s', '.2f')} s",
        f"overshoot             {f('overshoot_m', '.4f')} m",
        f"final error           {f('final_error_m', '+.4f')} m",
        f"max swing             {f('max_swing_deg', '.2f')} deg",
        f"residual swing        {f('residual_swing_deg', '.3f')} deg",
        f"peak |F|              {f('peak_force_n', '.1f')} N",
        f"effort ∫F² dt         {f('effort_n2s', '.0f')} N² s",
    ]
