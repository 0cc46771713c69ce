"""The law comparison of ``scripts/compare``: every law x every case, its metrics table,
its Markdown and CSV files and its figures; and the same runs through the ROS nodes in
lock-step, with their largest difference from the pure model (pure but for ``--ros``,
which starts ``scripts/experiment.py`` per run)."""

from __future__ import annotations

import csv
import datetime as _dt
import difflib
import math
import subprocess
import sys
import time
from pathlib import Path

from crane_control.laws import LAWS
from crane_control.metrics import METRIC_KEYS, metrics_of_trajectory
from crane_control.reference import ReferenceSpec
from crane_control.scenarios import CASES, load_case, table1_gains
from crane_control.simulate import simulate

MAX_DT_S = 0.01
"""Largest accepted sample period [s]. The laws are continuous-time designs that the
testbed runs at 1 kHz with the force held between samples; up to 10 ms the metrics stay
close to the 1 kHz ones, beyond that the sampled loop is another system (measured in
docs/laws.md)."""

MAX_DURATION_S = 3600.0
"""Longest accepted run [s] (a pure run takes about a second per 20 s and law)."""


def parse_selection(text: str, valid, what: str) -> tuple[list[str], str]:
    """(the names in a comma-separated ``--laws`` / ``--cases`` value, in order and once
    each, or [] with the reason it is refused). Blanks around names are ignored."""
    names = list(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    if not names:
        return [], f"--{what} {text!r} selects nothing; choose from {', '.join(valid)}"
    for n in names:
        if n not in valid:
            close = [v for v in valid if v.startswith(n)] or difflib.get_close_matches(
                n, list(valid), n=1
            )
            hint = f" (did you mean {close[0]}?)" if close else ""
            return [], f"--{what}: unknown name {n!r}{hint}; choose from {', '.join(valid)}"
    return names, ""


def default_out(root: Path, now: _dt.datetime | None = None) -> Path:
    """A new, empty ``runs/compare-<date-time.microseconds>`` folder, created here.

    Made with ``mkdir(exist_ok=False)``, so two compares started at the same moment never
    share it: the second finds it taken and adds ``-2``, ``-3``, ...
    """
    stamp = f"compare-{(now or _dt.datetime.now()):%Y%m%d-%H%M%S-%f}"
    root.mkdir(parents=True, exist_ok=True)
    k = 1
    while True:
        out = root / (stamp if k == 1 else f"{stamp}-{k}")
        try:
            out.mkdir()
            return out
        except FileExistsError:
            k += 1


def figure_key(case: str, reference: str) -> str:
    """The key of a (case, reference) pair in the results and its figure's name:
    the case for the step reference (the paper's), else ``<case>-<reference>``."""
    return case if reference == "step" else f"{case}-{reference}"


def reference_spec(reference: str, nominal) -> ReferenceSpec:
    """The reference ``reference`` with the node's defaults, shaped for ``nominal``."""
    return ReferenceSpec(
        reference, cable_length=nominal.cable_length, gravity=nominal.gravity
    ).checked()


def run_all(laws, cases, duration: float, dt: float, params_dir: Path, references=("step",)):
    """{figure_key: {law: Trajectory}} and a list of metric rows (case, reference, law)."""
    gains = table1_gains(params_dir)
    trajs: dict[str, dict] = {}
    rows = []
    for case in cases:
        plant, disturbance, nominal, target = load_case(case, params_dir)
        for ref in references:
            key = figure_key(case, ref)
            trajs[key] = {}
            spec = reference_spec(ref, nominal)
            for name in laws:
                law = LAWS[name](gains.get(name) or None, nominal)
                tr = simulate(
                    law,
                    plant,
                    duration,
                    dt,
                    target=target,
                    payload_force=disturbance,
                    reference=spec,
                )
                trajs[key][name] = tr
                m = metrics_of_trajectory(tr)
                rows.append({"case": case, "reference": ref, "law": name, **m})
    return trajs, rows


_DECIMALS = {"_s": 2, "_m": 4, "_deg": 3, "_n": 1, "_n2s": 1}


def _fmt(key: str, v: float) -> str:
    """A metric for the Markdown table: n/a when undefined, fixed decimals per unit."""
    if isinstance(v, float) and math.isnan(v):
        return "n/a"
    for suffix, n in _DECIMALS.items():
        if key.endswith(suffix):
            return f"{round(v, n) + 0.0:.{n}f}"  # + 0.0: no "-0.0000"
    return f"{v:.4g}"


def write_csv(rows, path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["case", "reference", "law", *METRIC_KEYS])
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})


def write_markdown(rows, path: Path, command: str) -> None:
    lines = [
        "# Law comparison (Table I gains; the command says whether through ROS nodes)",
        "",
        f"Command: `{command}`. Metric definitions: `crane_control/crane_control/metrics.py`"
        " (n/a: undefined, e.g. never settled in the 2 % band, or never stopped).",
        "",
    ]
    refs = list(dict.fromkeys(r.get("reference", "step") for r in rows))
    for case, c in CASES.items():
        for ref in refs:
            sub = [r for r in rows if r["case"] == case and r.get("reference", "step") == ref]
            if not sub:
                continue
            lines += [
                f"## {case} ({c.title})" + ("" if ref == "step" else f", reference {ref}"),
                "",
            ]
            lines.append("| law | " + " | ".join(METRIC_KEYS) + " |")
            lines.append("|---|" + "---:|" * len(METRIC_KEYS))
            for r in sub:
                lines.append(
                    f"| {r['law']} | " + " | ".join(_fmt(k, r[k]) for k in METRIC_KEYS) + " |"
                )
            lines.append("")
    path.write_text("\n".join(lines))


def plot_case(case: str, trajs: dict, path: Path, reference: str = "step") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    target = None
    for name, tr in trajs.items():
        axes[0].plot(tr.t, tr.x, label=name, lw=1.2)
        axes[1].plot(tr.t, np.degrees(tr.theta), label=name, lw=1.2)
        axes[2].plot(tr.t, tr.force, label=name, lw=1.0)
        target = tr.target
    if target is not None:
        axes[0].axhline(target, color="k", ls=":", lw=0.8, label="p_d")
    ref = next(iter(trajs.values()), None)
    if reference != "step" and getattr(ref, "reference", None) is not None:
        axes[0].plot(ref.t, ref.reference, color="k", ls="--", lw=0.8, label="p_d(t)")
    axes[0].set_ylabel("x [m]")
    axes[1].set_ylabel("θ [deg]")
    axes[2].set_ylabel("F [N]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="lower right", ncol=3, fontsize=8)
    what = "" if reference == "step" else f", reference {reference}"
    axes[0].set_title(f"{case}: {CASES[case].title}{what} (Table I gains, nominal model)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


ROS_TOLERANCE = 1e-9
"""Largest accepted difference between a lock-step ROS run and the pure model."""


class _LoggedRun:
    """A logged lock-step run with the fields plot_case and the metrics read."""

    def __init__(self, df, target: float) -> None:
        self.t = df["time_s"].to_numpy(float)
        self.x = df["x_m"].to_numpy(float)
        self.x_dot = df["x_dot_mps"].to_numpy(float)
        self.theta = df["theta_rad"].to_numpy(float)
        self.force = df["force_n"].to_numpy(float)
        self.target = target


def run_all_ros(
    laws,
    cases,
    duration: float,
    dt: float,
    out: Path,
    experiment: Path,
    params_dir: Path,
    references=("step",),
):
    """The runs of :func:`run_all` through the ROS nodes in lock-step (``experiment`` is
    scripts/experiment.py; one run folder each under ``out/ros``). The logger keeps steps
    with time_s < its duration, so one extra step makes the log hold the same n + 1
    samples as the pure run. Only the first run looks at the domain for another run's
    nodes (``--graph-window``): the caller holds the domain, and every later run follows
    one of ours, whose nodes have left it."""
    import pandas as pd

    from crane_msgs_py.runtime.childproc import die_with_parent

    trajs: dict[str, dict] = {}
    rows = []
    for case, ref in ((c, r) for c in cases for r in references):
        _, _, _, target = load_case(case, params_dir)
        key = figure_key(case, ref)
        trajs[key] = {}
        extra = []
        if ref != "step":
            ref_file = out / "ros" / f"reference-{ref}.yaml"
            ref_file.parent.mkdir(parents=True, exist_ok=True)
            ref_file.write_text(f"crane_controller:\n  ros__parameters:\n    reference: {ref}\n")
            extra = ["--params", str(ref_file)]
        for name in laws:
            run = out / "ros" / f"{key}-{name}"
            argv = [
                sys.executable,
                str(experiment),
                "--lockstep",
                "--quiet",
                "--law",
                name,
                "--case",
                case,
                "--duration",
                repr(duration + dt),
                "--out",
                str(run),
                *extra,
                *(["--graph-window", "0"] if rows else []),
            ]
            t0 = time.perf_counter()
            r = subprocess.run(
                argv,
                capture_output=True,
                text=True,
                stdin=subprocess.DEVNULL,
                preexec_fn=die_with_parent,  # its nodes die with this script
            )
            if r.returncode != 0:
                print(r.stdout[-3000:], r.stderr[-3000:], file=sys.stderr)
                raise SystemExit(f"scripts/compare --ros: {key}/{name} failed")
            tr = _LoggedRun(pd.read_csv(run / "log.csv"), target)
            print(f"  ros {key:20s} {name:11s} {time.perf_counter() - t0:5.1f} s", flush=True)
            trajs[key][name] = tr
            m = metrics_of_trajectory(tr)
            rows.append({"case": case, "reference": ref, "law": name, **m})
    return trajs, rows


def ros_differences(pure_trajs, pure_rows, ros_trajs, ros_rows) -> dict[str, float]:
    """Largest |ROS - pure| of the metrics and of x, theta, F over all runs."""
    worst = {"metrics": 0.0, "x_m": 0.0, "theta_rad": 0.0, "force_n": 0.0}
    for a, b in zip(pure_rows, ros_rows, strict=True):
        for k in METRIC_KEYS:
            va, vb = a[k], b[k]
            if math.isnan(va) and math.isnan(vb):
                continue
            worst["metrics"] = max(worst["metrics"], abs(va - vb))
    for case, by_law in pure_trajs.items():
        for name, p in by_law.items():
            q = ros_trajs[case][name]
            if len(q.x) != len(p.x):
                return {**worst, "length_mismatch": float(abs(len(q.x) - len(p.x)))}
            worst["x_m"] = max(worst["x_m"], float(abs(q.x - p.x).max()))
            worst["theta_rad"] = max(worst["theta_rad"], float(abs(q.theta - p.theta).max()))
            worst["force_n"] = max(worst["force_n"], float(abs(q.force - p.force).max()))
    return worst


def ros_verdict(diff: dict[str, float]) -> tuple[bool, str]:
    """Whether the ROS runs gave the pure model's numbers (within :data:`ROS_TOLERANCE`,
    the same lengths), and the line that says so."""
    ok = all(v <= ROS_TOLERANCE for v in diff.values()) and "length_mismatch" not in diff
    return ok, (
        "ROS lock-step vs pure model, largest difference: "
        + ", ".join(f"{k} {v:.3g}" for k, v in diff.items())
        + (" -- the same numbers" if ok else f" -- MORE than {ROS_TOLERANCE:g}")
    )
