"""Every control law x every case (x every --references) on the pure model: metrics and figures.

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
import sys
import time
from pathlib import Path

from crane_control.laws import LAWS
from crane_control.reference import REFERENCES
from crane_control.scenarios import CASES
from crane_control.tools.checkout import PARAMS, ROOT
from crane_control.tools.compare import (
    MAX_DT_S,
    MAX_DURATION_S,
    default_out,
    figure_key,
    parse_selection,
    plot_case,
    ros_differences,
    ros_verdict,
    run_all,
    run_all_ros,
    write_csv,
    write_markdown,
)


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
    ap.add_argument("--laws", default=",".join(LAWS), help="comma-separated laws")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated cases")
    ap.add_argument(
        "--references",
        default="step",
        help="comma-separated references p_d(t): " + ", ".join(REFERENCES) + " (step)",
    )
    ap.add_argument("--no-plots", action="store_true", help="skip the figures")
    ap.add_argument("--ros", action="store_true", help="through the ROS nodes in lock-step (slow)")
    args = ap.parse_args(argv)
    laws, why = parse_selection(args.laws, list(LAWS), "laws")
    if why:
        ap.error(why)
    cases, why = parse_selection(args.cases, list(CASES), "cases")
    if why:
        ap.error(why)
    refs, why = parse_selection(args.references, list(REFERENCES), "references")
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
    trajs, rows = run_all(laws, cases, args.duration, args.dt, PARAMS, refs)
    diff = None
    if args.ros:
        from crane_msgs_py.runtime.domain import hold_domain_or_exit

        hold_domain_or_exit("scripts/compare")
        pure_trajs, pure_rows = trajs, rows
        trajs, rows = run_all_ros(
            laws,
            cases,
            args.duration,
            args.dt,
            out,
            ROOT / "scripts" / "experiment.py",
            PARAMS,
            refs,
        )
        diff = ros_differences(pure_trajs, pure_rows, trajs, rows)
    elapsed = time.perf_counter() - t0
    command = "scripts/compare " + " ".join(argv if argv is not None else sys.argv[1:])
    write_csv(rows, out / "metrics.csv")
    write_markdown(rows, out / "metrics.md", command.strip())
    if not args.no_plots:
        for case in cases:
            for ref in refs:
                key = figure_key(case, ref)
                plot_case(case, trajs[key], out / f"compare-{key}.png", ref)
    print((out / "metrics.md").read_text())
    print(f"{len(rows)} runs of {args.duration:g} s in {elapsed:.1f} s; wrote {out}")
    if diff is not None:
        ok, line = ros_verdict(diff)
        print(line)
        return 0 if ok else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
