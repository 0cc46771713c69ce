"""``scripts/tune``: robust gain search for one law with CMA-ES, then a check of the tuned
gains through the real nodes.

::

    scripts/tune --law apdsmc --budget 200 --plants 20 --seed 1 --out DIR
    scripts/tune --law lqr --weights effort=0,worst=0.8 --gain-range k1=1:200 --no-ros

The search space is the law's gains with their schema ranges, the cost is robust over the
cases of the registry and ``--plants`` sampled plants (crane_control.design.cost). Writes
``DIR/gains.yaml`` (``--params-file`` form for crane_controller, checked by
crane_control.paramfiles), ``DIR/report.json`` (costs, gains and metrics per case before
and after, the history, the ROS check) and ``DIR/convergence.png``. Unless ``--no-ros``,
the tuned gains run once through the simulator, controller and logger nodes in lock-step
(scripts/experiment --lockstep --params DIR/gains.yaml, nominal case) and must give the
pure model's numbers (1e-9), else exit 1. Exit status: 0 done, 1 ROS check failed, 2 bad
input (nothing written), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

from crane_control.design.cost import parse_weights
from crane_control.design.dask_runner import runner
from crane_control.design.gainfile import write_gains
from crane_control.design.grid import SpecError, sample_plants
from crane_control.design.runs import case_runs
from crane_control.design.space import SpaceError, parse_gain_range, search_space
from crane_control.design.tuning import Problem, plot_convergence, tune
from crane_control.laws import LAWS
from crane_control.metrics import jsonable as jsonable_metrics
from crane_control.metrics import metrics_of_trajectory
from crane_control.scenarios import CASES
from crane_control.tools.checkout import PARAMS, ROOT
from crane_control.tools.compare import parse_selection, ros_differences, ros_verdict
from crane_control.tools.design_cli import (
    InputError,
    add_common,
    add_plant_ranges,
    check_out,
    check_settings,
    fail,
    gains_of,
    make_out,
    plant_ranges,
)

PROG = "scripts/tune"
MAX_BUDGET = 100_000


def parse(argv):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--law", required=True, help=f"one of {', '.join(LAWS)}")
    ap.add_argument("--budget", type=int, default=200, help="most cost evaluations (200)")
    ap.add_argument("--plants", type=int, default=20, help="sampled plants besides the cases")
    ap.add_argument("--seed", type=int, default=0, help="seed of the plants and CMA-ES (0)")
    ap.add_argument("--sigma0", type=float, default=0.5, help="CMA-ES step in asinh units")
    ap.add_argument("--weights", help="cost weights NAME=value,... (crane_control.design.cost)")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated cases (all)")
    ap.add_argument("--gain-range", nargs="+", metavar="NAME=lo:hi", help="narrow a gain")
    add_plant_ranges(ap, "--plant-range")
    ap.add_argument("--no-ros", action="store_true", help="skip the lock-step check")
    add_common(ap)
    return ap.parse_args(argv)


def plan(a):
    if a.law not in LAWS:
        _, why = parse_selection(a.law, list(LAWS), "law")
        raise InputError(why)
    if not 1 <= a.budget <= MAX_BUDGET:
        raise InputError(f"--budget must be 1..{MAX_BUDGET}, got {a.budget}")
    if not 0 <= a.plants <= 10_000:
        raise InputError(f"--plants must be 0..10000, got {a.plants}")
    if a.seed < 0:
        raise InputError(f"--seed must be >= 0, got {a.seed}")
    if not 0.0 < a.sigma0 <= 5.0:
        raise InputError(f"--sigma0 must be in (0, 5], got {a.sigma0:g}")
    cases, why = parse_selection(a.cases, list(CASES), "cases")
    if why:
        raise InputError(why)
    if a.no_ros is False and abs(a.dt - 1e-3) > 1e-12:
        raise InputError("the ROS check runs at 1 kHz: use --dt 0.001 or --no-ros")
    try:
        weights = parse_weights(a.weights)
    except ValueError as e:
        raise InputError(str(e)) from None
    settings = check_settings(a)
    runs = case_runs(PARAMS, cases)
    nominal = case_runs(PARAMS, ["nominal"])[0]
    for c in runs:
        if c.target != nominal.target or c.nominal != nominal.nominal:
            raise InputError(f"case {c.name}: another target or law model than the nominal")
    try:
        ranges = plant_ranges(a.plant_range, "--plant-range")
        plants = sample_plants(ranges, a.plants, a.seed, nominal.plant) if a.plants else []
        granges = {}
        for s in a.gain_range or []:
            name, lo, hi = parse_gain_range(a.law, s)
            if name in granges:
                raise SpaceError(f"--gain-range: {name} is given twice")
            granges[name] = (lo, hi)
        base = gains_of(a, [a.law])[a.law]
        space = search_space(a.law, base, nominal.nominal, granges)
    except (SpecError, SpaceError) as e:
        raise InputError(str(e)) from None
    out = check_out(a.out, f"tune-{a.law}")
    problem = Problem(space, nominal.nominal, runs, plants, settings, weights)
    return problem, out


def ros_check(law: str, gains_file: Path, problem: Problem, out: Path) -> dict:
    """The tuned gains through the three nodes in lock-step (nominal case) against the
    pure model with the same gains."""
    import pandas as pd

    from crane_control.simulate import simulate
    from crane_msgs_py.runtime.childproc import die_with_parent

    s, nominal = problem.settings, case_runs(PARAMS, ["nominal"])[0]
    gains = read_back(gains_file, law)
    pure = simulate(
        LAWS[law](gains, nominal.nominal), nominal.plant, s.duration, s.dt, target=nominal.target
    )
    run = out / "ros-nominal"
    argv = [
        sys.executable,
        str(ROOT / "scripts" / "experiment.py"),
        "--lockstep",
        "--quiet",
        "--law",
        law,
        "--case",
        "nominal",
        "--duration",
        repr(s.duration + s.dt),
        "--params",
        str(gains_file),
        "--out",
        str(run),
    ]
    t0 = time.perf_counter()
    r = subprocess.run(
        argv, capture_output=True, text=True, stdin=subprocess.DEVNULL, preexec_fn=die_with_parent
    )
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["?"]
        return {"equal": False, "verdict": f"experiment failed ({r.returncode}): {tail[0]}"}
    df = pd.read_csv(run / "log.csv")
    logged = SimpleNamespace(
        t=df["time_s"].to_numpy(float),
        x=df["x_m"].to_numpy(float),
        x_dot=df["x_dot_mps"].to_numpy(float),
        theta=df["theta_rad"].to_numpy(float),
        force=df["force_n"].to_numpy(float),
        target=nominal.target,
    )
    pure_row = {"case": "nominal", "law": law, **metrics_of_trajectory(pure)}
    ros_row = {"case": "nominal", "law": law, **metrics_of_trajectory(logged)}
    diff = ros_differences(
        {"nominal": {law: pure}}, [pure_row], {"nominal": {law: logged}}, [ros_row]
    )
    ok, line = ros_verdict(diff)
    return {
        "case": "nominal",
        "run": str(run),
        "wall_s": time.perf_counter() - t0,
        "equal": ok,
        "verdict": line,
        "differences": diff,
        "metrics_ros": jsonable_metrics(ros_row),
        "metrics_pure": jsonable_metrics(pure_row),
    }


def read_back(path: Path, law: str) -> dict:
    from crane_control.design.gainfile import read_gains

    return read_gains(path, [law])[law]


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    try:
        problem, out = plan(a)
        run = runner(a.scheduler, a.workers)
    except (InputError, ValueError) as e:
        return fail(PROG, str(e))
    from tqdm import tqdm

    command = f"{PROG} " + " ".join(argv if argv is not None else sys.argv[1:])
    n_runs = len(problem.labels)
    bar = tqdm(
        total=a.budget,
        unit="eval",
        disable=True if a.quiet else None,
        desc=f"{a.law}: {n_runs} runs per evaluation ({run.description})",
    )

    def progress(n: int, best: float) -> None:
        bar.update(n)
        bar.set_postfix(best=f"{best:.4g}")

    t0 = time.perf_counter()
    try:
        res = tune(problem, a.budget, a.seed, a.sigma0, run.map, progress)
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted; nothing written", file=sys.stderr)
        return 130
    finally:
        bar.close()
        run.close()
    elapsed = time.perf_counter() - t0
    make_out(out)
    header = (
        f"{a.law} gains tuned by: {command.strip()}\n"
        f"robust cost {res.cost_initial:.6g} -> {res.cost_tuned:.6g} "
        f"({res.evaluations} evaluations)\nUsage: --ros-args --params-file gains.yaml "
        "(node crane_controller), or scripts/experiment --params gains.yaml"
    )
    errors = write_gains(out / "gains.yaml", a.law, res.gains_tuned, header)
    if errors:
        print(f"{PROG}: the gains file does not check: {errors[0]}", file=sys.stderr)
        return 1
    report = {
        "command": command.strip(),
        "law": a.law,
        "searched": [d.label for d in problem.space.dims],
        "budget": a.budget,
        "evaluations": res.evaluations,
        "generations": res.generations,
        "cma_stop": res.stop,
        "seed": a.seed,
        "weights": problem.weights,
        "settings": {
            "duration_s": problem.settings.duration,
            "dt_s": problem.settings.dt,
            "target_m": problem.settings.target,
            "max_force_n": problem.settings.max_force,
        },
        "runs": problem.labels,
        "plants": [vars_of(p) for p in problem.plants],
        "scheduler": run.description,
        "elapsed_s": elapsed,
        "cost_initial": res.cost_initial,
        "cost_tuned": res.cost_tuned,
        "gains_initial": jsonable(res.gains_initial),
        "gains_tuned": jsonable(res.gains_tuned),
        "metrics_initial": problem.per_run(res.metrics_initial),
        "metrics_tuned": problem.per_run(res.metrics_tuned),
        "history": res.history,
    }
    plot_convergence(
        res.history,
        out / "convergence.png",
        f"{a.law}: {n_runs} runs per evaluation, seed {a.seed}",
    )
    status = 0
    if not a.no_ros:
        print(f"{PROG}: running the tuned gains through the nodes in lock-step ...", flush=True)
        report["ros"] = ros_check(a.law, out / "gains.yaml", problem, out)
        print(report["ros"]["verdict"])
        status = 0 if report["ros"]["equal"] else 1
    (out / "report.json").write_text(json.dumps(report, indent=1, allow_nan=False) + "\n")
    print(
        f"{a.law}: robust cost {res.cost_initial:.4g} -> {res.cost_tuned:.4g} in "
        f"{res.evaluations} evaluations ({elapsed:.1f} s); wrote {out}"
    )
    return status


def vars_of(p) -> dict:
    return {k: getattr(p, k) for k in p.__dataclass_fields__}


def jsonable(gains: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in gains.items()}


if __name__ == "__main__":
    sys.exit(main())
