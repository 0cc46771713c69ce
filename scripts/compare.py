"""Every control law x {nominal, Case 1, Case 2, Case 3} on the pure model: metrics and figures.

Run through the wrapper (it sets up the environment first)::

    scripts/compare                      # -> runs/compare-<date-time>/
    scripts/compare --out /tmp/cmp --duration 20

Writes ``metrics.csv`` (one row per law and case), ``metrics.md`` (the same as Markdown
tables, one per case) and ``compare-<case>.png`` (x, theta in degrees and F against time,
all laws overlaid). The plant, the controller's nominal model, the target and the gains come
from the parameter files in ``params/`` (testbed.yaml, table1.yaml and the case files), the
same files the ROS nodes load, so the two cannot drift apart. Table I gains are never changed
between cases; the laws keep the nominal plant while the simulated plant changes.

``--ros`` runs the same laws and cases through the real nodes instead: for each one,
``scripts/experiment.py --lockstep`` (simulator, controller and logger as three processes,
the simulator waiting for each force), then the metrics of the logged CSV. It also runs the
pure model and reports the largest difference of any metric and of the trajectories: the two
paths must agree (lock-step makes the ROS run load-independent), and the command exits 1 if
they differ by more than 1e-9. Each ROS run takes the run length at ~2 kHz plus a few
seconds of start-up.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import difflib
import math
import sys
import time
from pathlib import Path

import yaml

from crane_control.laws import LAWS
from crane_control.metrics import METRIC_KEYS, metrics_of_trajectory
from crane_control.simulate import simulate
from crane_sim.model import PARAM_UNITS, CraneParams, PayloadPulse

ROOT = Path(__file__).resolve().parent.parent
PARAMS = ROOT / "params"

CASES: dict[str, tuple[str | None, str]] = {
    "nominal": (None, "nominal testbed"),
    "heavy_payload": ("case1_heavy_payload.yaml", "Case 1: payload 2.05 kg"),
    "short_cable": ("case2_short_cable.yaml", "Case 2: cable 0.6 m"),
    "disturbance": ("case3_disturbance.yaml", "Case 3: 1 deg push on the payload, 8-9 s"),
}
"""Case name -> (parameter file overlaid on testbed.yaml, or None; title)."""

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


def _ros_parameters(path: Path, node: str) -> dict:
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    return dict(doc.get(node, {}).get("ros__parameters", {}))


def _flatten(d: dict, prefix: str = "") -> dict:
    """Nested ROS 2 parameter dicts -> dotted names, as the node sees them."""
    out = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def load_case(case: str, params_dir: Path = PARAMS):
    """(simulated plant, payload disturbance or None, nominal plant, target) of a case."""
    overlay, _ = CASES[case]
    sim = _flatten(_ros_parameters(params_dir / "testbed.yaml", "crane_sim"))
    if overlay is not None:
        sim.update(_flatten(_ros_parameters(params_dir / overlay, "crane_sim")))
    plant = CraneParams(**{k: float(v) for k, v in sim.items() if k in PARAM_UNITS}).checked()
    disturbance = None
    if "disturbance_force" in sim:
        disturbance = PayloadPulse(
            float(sim["disturbance_start"]),
            float(sim["disturbance_end"]),
            float(sim["disturbance_force"]),
        )
    ctl = _flatten(_ros_parameters(params_dir / "testbed.yaml", "crane_controller"))
    nominal = CraneParams(
        **{k[len("plant.") :]: float(v) for k, v in ctl.items() if k.startswith("plant.")}
    ).checked()
    return plant, disturbance, nominal, float(ctl["target_position"])


def table1_gains(params_dir: Path = PARAMS) -> dict[str, dict]:
    """law -> gains from params/table1.yaml (vector gains as tuples)."""
    flat = _flatten(_ros_parameters(params_dir / "table1.yaml", "crane_controller"))
    gains: dict[str, dict] = {name: {} for name in LAWS}
    for key, v in flat.items():
        law, _, gain = key.partition(".")
        gains[law][gain] = tuple(float(e) for e in v) if isinstance(v, list) else float(v)
    return gains


def run_all(laws, cases, duration: float, dt: float, params_dir: Path = PARAMS):
    """{case: {law: Trajectory}} and a list of metric rows."""
    gains = table1_gains(params_dir)
    trajs: dict[str, dict] = {}
    rows = []
    for case in cases:
        plant, disturbance, nominal, target = load_case(case, params_dir)
        trajs[case] = {}
        for name in laws:
            law = LAWS[name](gains.get(name) or None, nominal)
            tr = simulate(law, plant, duration, dt, target=target, payload_force=disturbance)
            trajs[case][name] = tr
            rows.append({"case": case, "law": name, **metrics_of_trajectory(tr)})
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
        w = csv.DictWriter(f, fieldnames=["case", "law", *METRIC_KEYS])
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
    for case, (_, title) in CASES.items():
        sub = [r for r in rows if r["case"] == case]
        if not sub:
            continue
        lines += [f"## {case} ({title})", ""]
        lines.append("| law | " + " | ".join(METRIC_KEYS) + " |")
        lines.append("|---|" + "---:|" * len(METRIC_KEYS))
        for r in sub:
            lines.append(
                f"| {r['law']} | " + " | ".join(_fmt(k, r[k]) for k in METRIC_KEYS) + " |"
            )
        lines.append("")
    path.write_text("\n".join(lines))


def plot_case(case: str, trajs: dict, path: Path) -> None:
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
    axes[0].set_ylabel("x [m]")
    axes[1].set_ylabel("θ [deg]")
    axes[2].set_ylabel("F [N]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="lower right", ncol=3, fontsize=8)
    axes[0].set_title(f"{case}: {CASES[case][1]} (Table I gains, nominal controller model)")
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


def run_all_ros(laws, cases, duration: float, dt: float, out: Path):
    """The runs of :func:`run_all` through the ROS nodes in lock-step (one run folder each
    under ``out/ros``). The logger keeps steps with time_s < its duration, so one extra
    step makes the log hold the same n + 1 samples as the pure run."""
    import subprocess

    import pandas as pd

    from crane_msgs_py.childproc import die_with_parent

    trajs: dict[str, dict] = {}
    rows = []
    for case in cases:
        _, _, _, target = load_case(case)
        trajs[case] = {}
        for name in laws:
            run = out / "ros" / f"{case}-{name}"
            argv = [
                sys.executable,
                str(ROOT / "scripts" / "experiment.py"),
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
                raise SystemExit(f"scripts/compare --ros: {case}/{name} failed")
            tr = _LoggedRun(pd.read_csv(run / "log.csv"), target)
            print(f"  ros {case:14s} {name:7s} {time.perf_counter() - t0:5.1f} s", flush=True)
            trajs[case][name] = tr
            rows.append({"case": case, "law": name, **metrics_of_trajectory(tr)})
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/compare", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, help="output folder (default runs/compare-<date-time>)")
    ap.add_argument(
        "--duration",
        type=float,
        default=20.0,
        help=f"run length [s] (20; at most {MAX_DURATION_S:g})",
    )
    ap.add_argument(
        "--dt",
        type=float,
        default=1e-3,
        help=f"sample period [s] (0.001; at most {MAX_DT_S:g}: the laws are continuous-time "
        "designs run at 1 kHz on the testbed, and a coarser sampled loop is another system; "
        "--ros needs 0.001, the simulator node's period)",
    )
    ap.add_argument(
        "--laws", default=",".join(LAWS), help="comma-separated laws (every law of the registry)"
    )
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated cases")
    ap.add_argument("--no-plots", action="store_true", help="skip the figures")
    ap.add_argument("--ros", action="store_true", help="through the ROS nodes in lock-step (slow)")
    args = ap.parse_args(argv)
    laws, why = parse_selection(args.laws, list(LAWS), "laws")
    if why:
        ap.error(why)
    cases, why = parse_selection(args.cases, list(CASES), "cases")
    if why:
        ap.error(why)
    if not (0.0 < args.duration <= MAX_DURATION_S):
        ap.error(f"--duration must be in (0, {MAX_DURATION_S:g}] s, got {args.duration:g}")
    if not (0.0 < args.dt <= MAX_DT_S):
        ap.error(
            f"--dt must be in (0, {MAX_DT_S:g}] s, got {args.dt:g}: the laws are run as "
            "the 1 kHz testbed runs them; a coarser loop is another system"
        )
    if args.dt > args.duration:
        ap.error(f"--dt {args.dt:g} s is longer than --duration {args.duration:g} s")
    if args.ros and abs(args.dt - 1e-3) > 1e-12:
        ap.error(f"--ros: the simulator node runs at 1 kHz; use --dt 0.001, got {args.dt:g}")
    if args.out is None:
        try:
            out = default_out(ROOT / "runs")
        except OSError as e:
            print(
                f"scripts/compare: cannot create a folder in {ROOT / 'runs'}: {e}", file=sys.stderr
            )
            return 2
    else:
        out = args.out
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            print(
                f"scripts/compare: {out} exists and is not an empty folder; choose another --out",
                file=sys.stderr,
            )
            return 2
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            print(f"scripts/compare: cannot create {out}: {e.strerror or e}", file=sys.stderr)
            return 2

    t0 = time.perf_counter()
    trajs, rows = run_all(laws, cases, args.duration, args.dt)
    diff = None
    if args.ros:
        from crane_msgs_py.domain import hold_domain_or_exit

        hold_domain_or_exit("scripts/compare")
        pure_trajs, pure_rows = trajs, rows
        trajs, rows = run_all_ros(laws, cases, args.duration, args.dt, out)
        diff = ros_differences(pure_trajs, pure_rows, trajs, rows)
    elapsed = time.perf_counter() - t0
    command = "scripts/compare " + " ".join(argv if argv is not None else sys.argv[1:])
    write_csv(rows, out / "metrics.csv")
    write_markdown(rows, out / "metrics.md", command.strip())
    if not args.no_plots:
        for case in cases:
            plot_case(case, trajs[case], out / f"compare-{case}.png")
    print((out / "metrics.md").read_text())
    print(f"{len(rows)} runs of {args.duration:g} s in {elapsed:.1f} s; wrote {out}")
    if diff is not None:
        ok = all(v <= ROS_TOLERANCE for v in diff.values()) and "length_mismatch" not in diff
        print(
            "ROS lock-step vs pure model, largest difference: "
            + ", ".join(f"{k} {v:.3g}" for k, v in diff.items())
            + (" -- the same numbers" if ok else f" -- MORE than {ROS_TOLERANCE:g}")
        )
        return 0 if ok else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
