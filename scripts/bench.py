"""scripts/bench: the performance figures in one run, judged against the floor (the goals
and their history: docs/performance.md).

    scripts/bench                          # 60 s per ROS phase, table + goals
    scripts/bench --duration 20 --json bench.json
    scripts/bench --phases floor,suite     # a subset (floor, suite, inprocess, offline)

Phases, in this order (each ROS phase measures ``--duration`` seconds after a warm-up):

``wake``
    ``bench_wake.py``: a process without ROS that only sleeps to 1 kHz deadlines for
    ``WAKE_S`` seconds: what this machine charges for a wake-up (µs of CPU each). The
    table prints, for every process, its wake-ups per second times that price: the part of
    its CPU that waking alone would cost.
``floor``
    ``bench_floor.py`` ping and echo as two processes: JointState at 1 kHz paced like the
    simulator -> Float64 back, same QoS, executor and spin loop as the suite.
``suite``
    ``sim`` + ``apdsmc`` + ``logger`` as three processes, realtime at 1 kHz with the
    testbed and Table I parameters; the trolley moves (target_position toggles between
    0.6 m and 0 m every 10 s through the controller's parameter service). Round trip,
    missed updates, timer lateness and rate come from the simulator's ``LOOP_TIMING``
    line, lost records from the logger's ``summary.json``, CPU from ``/proc/PID/stat``.
``inprocess``
    The same two set-ups with every node on one executor in one process
    (``bench_floor.py inprocess`` and ``python -m crane_control.bringup``).
``offline``
    Real-time factor of one 20 s APD-SMC run of ``crane_control.simulate`` on its
    compiled path (median of 7 after a warm-up run that compiles; the plain Python path's
    factor is reported beside it) and the wall time of a 1000-run ``simulate_batch`` of
    APD-SMC over a 40 x 25 grid of payload mass and cable length (after a one-run batch
    that compiles; the compile times are reported too); the same batch for every law of
    the registry (``batch1000_by_law_s``, goal <= 3 s each) and with every metric per run,
    as the design tools run it (``metrics_batch1000_by_law_s``).

The JSON file (``--json``) is nested: ``{"floor": {"rtt_p50_us": ...}, "suite":
{"cpu_pct": {"sim": ...}}, ...}``, so the dotted key ``suite.cpu_pct.sim`` is
``data["suite"]["cpu_pct"]["sim"]``; ``goals`` lists every goal with its verdict.
Node logs and the run folders are kept in ``runs/bench-<date-time>/``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from crane_control.scenarios import GAINS_FILE, TESTBED_FILE
from crane_control.tools.bench import (
    add_wake_share,
    evaluate_goals,
    goal_lines,
    loop_figures,
    roles,
    suite_result,
    table,
)
from crane_control.tools.bench_ab import VARIANTS, ab_table, check_variants
from crane_control.tools.bench_mover import TargetMover
from crane_control.tools.checkout import INSTALL, PARAMS, ROOT
from crane_control.tools.procs import Proc, executable, json_line, stop_all, wait_for
from crane_control.tools.procstat import CpuWindow
from crane_control.tools.runs import check_out, csv_rows
from crane_msgs_py.runtime.domain import hold_domain_or_exit
from crane_msgs_py.runtime.realtime import LOOP_PRIORITY, check_priority

PHASES = ("wake", "floor", "suite", "inprocess", "offline")
WARMUP_S = 2.0
"""After the loop has started, wait this long before the CPU window opens [s]."""
START_TIMEOUT_S = 60.0
BENCH_FLOOR = Path(__file__).resolve().parent / "bench_floor.py"
BENCH_WAKE = Path(__file__).resolve().parent / "bench_wake.py"
WAKE_S = 10.0
"""Length of the wake phase [s] (its figure is a mean over ~10 000 wake-ups)."""


def measure_window(duration: float, procs: list[Proc], mover: TargetMover | None = None):
    time.sleep(WARMUP_S)
    if mover is not None:
        mover.start()
    win = CpuWindow({p.name: p.p.pid for p in procs})
    end = time.monotonic() + duration
    while time.monotonic() < end:
        dead = [p for p in procs if not p.alive()]
        if dead:
            raise RuntimeError(f"{dead[0].name} exited during the measurement:\n{dead[0].tail()}")
        if mover is not None:
            mover.tick()
        time.sleep(0.05)
    return win.close()


# --- phases --------------------------------------------------------------------------------


def realtime(argv: list[str], priority: int) -> list[str]:
    """``argv`` run with every thread under SCHED_FIFO ``priority`` (0: as it is), as a
    user would start a node: ``chrt -f 50 ros2 run crane_control apdsmc``."""
    return ["chrt", "-f", str(priority), *argv] if priority else argv


def run_floor(out: Path, duration: float, inprocess: bool, rt: int = 0) -> dict:
    py = sys.executable
    if inprocess:
        ping = Proc(
            "floor", realtime([py, str(BENCH_FLOOR), "inprocess"], rt), out / "floor-inprocess.log"
        )
        procs = [ping]
    else:
        echo = Proc("echo", realtime([py, str(BENCH_FLOOR), "echo"], rt), out / "floor-echo.log")
        ping = Proc("ping", realtime([py, str(BENCH_FLOOR), "ping"], rt), out / "floor-ping.log")
        procs = [echo, ping]
    try:
        wait_for(
            lambda: "FLOOR_START" in ping.log.read_text(errors="replace"),
            START_TIMEOUT_S,
            procs,
            "the floor's first sample",
        )
        win = measure_window(duration, procs)
    finally:
        rcs = stop_all(list(reversed(procs)))
    res = {**loop_figures(json_line(ping.log, "FLOOR_TIMING")), **win, "exit_status": rcs}
    roles(res, {"floor": "total"} if inprocess else {"ping": "plant", "echo": "controller"})
    return res


def run_suite(
    out: Path, duration: float, mover: TargetMover, rt: int = 0, variant: str = "base"
) -> dict:
    """The three-process suite; ``variant`` (tools/bench_ab.py) adds its arguments. The
    simulator and the controller get their ``realtime_priority`` from ``rt``."""
    run = out / f"suite-{variant}-run"
    extra = VARIANTS[variant]
    if "bringup" in extra:  # the in-process suite of the phase ``inprocess``
        return run_suite_inprocess(out, duration, mover, rt, extra["bringup"], variant)
    testbed = ["--params-file", str(PARAMS / TESTBED_FILE)]
    table1 = ["--params-file", str(PARAMS / GAINS_FILE)]
    prio = ["-p", f"realtime_priority:={rt}"]
    logger = Proc(
        "logger",
        [
            executable(INSTALL, "crane_control", "logger"),
            "--ros-args",
            "-p",
            f"output_dir:={run}",
            *extra.get("logger", []),
        ],
        out / f"suite-{variant}-logger.log",
    )
    if "compose" in extra:
        sim = Proc(
            "composed",
            [
                sys.executable,
                "-m",
                "crane_control.compose",
                "sim",
                "--ros-args",
                *testbed,
                *table1,
                *prio,
                *extra["compose"],
            ],
            out / f"suite-{variant}-composed.log",
        )
        procs = [logger, sim]
    else:
        controller = Proc(
            "controller",
            [
                executable(INSTALL, "crane_control", "apdsmc"),
                "--ros-args",
                *testbed,
                *table1,
                *prio,
                *extra.get("controller", []),
            ],
            out / f"suite-{variant}-controller.log",
        )
        sim = Proc(
            "sim",
            [
                executable(INSTALL, "crane_sim", "sim"),
                "--ros-args",
                *testbed,
                *prio,
                *extra.get("sim", []),
            ],
            out / f"suite-{variant}-sim.log",
        )
        procs = [logger, controller, sim]
    try:
        wait_for(
            lambda: csv_rows(run / "log.csv") > 0, START_TIMEOUT_S, procs, "the first logged row"
        )
        win = measure_window(duration, procs, mover)
    finally:
        # the plant first (its LOOP_TIMING covers the loop), the logger last
        rcs = stop_all([p for p in reversed(procs)])
    return suite_result(sim.log, run, win, rcs, mover.moves)


def run_suite_inprocess(
    out: Path,
    duration: float,
    mover: TargetMover,
    rt: int = 0,
    extra: list[str] | tuple[str, ...] = (),
    tag: str = "",
) -> dict:
    name = f"inprocess-{tag}" if tag else "inprocess"
    run = out / f"{name}-run"
    bringup = Proc(
        "bringup",
        [
            sys.executable,
            "-m",
            "crane_control.bringup",
            "--ros-args",
            "--params-file",
            str(PARAMS / TESTBED_FILE),
            "--params-file",
            str(PARAMS / GAINS_FILE),
            "-p",
            f"crane_logger:output_dir:={run}",
            "-p",
            f"realtime_priority:={rt}",
            *extra,
        ],
        out / f"{name}-bringup.log",
    )
    try:
        wait_for(
            lambda: csv_rows(run / "log.csv") > 0,
            START_TIMEOUT_S,
            [bringup],
            "the first logged row",
        )
        win = measure_window(duration, [bringup], mover)
    finally:
        rcs = stop_all([bringup])
    return suite_result(bringup.log, run, win, rcs, mover.moves)


def run_wake(out: Path) -> dict:
    wake = Proc(
        "wake", [sys.executable, str(BENCH_WAKE), "--duration", str(WAKE_S)], out / "wake.log"
    )
    try:
        wake.p.wait(WAKE_S + START_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pass  # stopped below; json_line then says what is missing
    stop_all([wake])
    return json_line(wake.log, "WAKE")


def design_batch_s(law: str, plants: list, duration: float) -> float:
    """Wall time of the design tools' 1000-run batch (every metric per run), compiled."""
    from crane_control.design.runs import RunSet, Settings, evaluate
    from crane_sim.model import CraneParams

    nominal = CraneParams()  # the law's model: the nominal testbed
    evaluate(RunSet(law, {}, nominal, plants[:1], Settings(duration=0.01)))  # compiles
    t = time.perf_counter()
    evaluate(RunSet(law, {}, nominal, plants, Settings(duration=duration)))
    return time.perf_counter() - t


def run_offline(repeats: int = 7) -> dict:
    import numpy as np

    from crane_control.batch import plant_grid, simulate_batch
    from crane_control.laws import LAWS
    from crane_control.simulate import simulate

    duration = 20.0

    def median_wall(compiled: bool) -> tuple[float, list[float]]:
        walls = []
        for _ in range(repeats):
            law = LAWS["apdsmc"]()
            t = time.perf_counter()
            simulate(law, duration=duration, compiled=compiled)
            walls.append(time.perf_counter() - t)
        return statistics.median(walls), walls

    t = time.perf_counter()
    simulate(LAWS["apdsmc"](), duration=duration, compiled=True)  # warm-up: compiles
    compile_s = time.perf_counter() - t
    med, walls = median_wall(True)
    simulate(LAWS["apdsmc"](), duration=duration)  # warm-up of the plain path
    med_plain, _ = median_wall(False)
    m, length = np.meshgrid(np.linspace(0.5, 2.5, 40), np.linspace(0.4, 1.2, 25))
    plants = plant_grid(m.ravel(), length.ravel())
    t = time.perf_counter()
    simulate_batch(LAWS["apdsmc"](), plants[:1], duration=0.01)  # compiles the batch
    batch_compile_s = time.perf_counter() - t
    t, c = time.perf_counter(), time.process_time()
    simulate_batch(LAWS["apdsmc"](), plants, duration=duration)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    by_law, by_law_cpu, by_law_compile, metrics_by_law = {}, {}, {}, {}
    for name, cls in LAWS.items():  # every law of the registry, Table I / default gains
        t = time.perf_counter()
        simulate_batch(cls(), plants[:1], duration=0.01)  # compiles this law's batch
        by_law_compile[name] = time.perf_counter() - t
        t, c = time.perf_counter(), time.process_time()
        simulate_batch(cls(), plants, duration=duration)
        by_law[name], by_law_cpu[name] = time.perf_counter() - t, time.process_time() - c
        metrics_by_law[name] = design_batch_s(name, plants, duration)
    return {
        "batch1000_by_law_s": by_law,
        "batch1000_by_law_cpu_s": by_law_cpu,
        "batch_compile_by_law_s": by_law_compile,
        "metrics_batch1000_by_law_s": metrics_by_law,
        "realtime_factor": duration / med,
        "realtime_factor_best": duration / min(walls),
        "run20s_ms_median": 1e3 * med,
        "run20s_ms_all": [round(1e3 * w, 1) for w in walls],
        "realtime_factor_plain": duration / med_plain,
        "compile_s": compile_s,
        "batch_compile_s": batch_compile_s,
        "batch1000_s": wall,
        "batch1000_cpu_s": cpu,
    }


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="scripts/bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=60.0, help="[s] per ROS phase (60)")
    p.add_argument("--json", type=Path, help="write the figures here (nested JSON)")
    p.add_argument(
        "--phases", default=",".join(PHASES), help=f"comma-separated subset of {PHASES}"
    )
    p.add_argument("--out", type=Path, help="folder for node logs (default runs/bench-<stamp>)")
    p.add_argument(
        "--realtime-priority",
        type=int,
        default=LOOP_PRIORITY,
        metavar="N",
        help="SCHED_FIFO priority of the loop's processes: the floor's ping and echo under "
        "chrt, the simulator's and the controller's realtime_priority (the in-process ones: "
        f"the whole process); 0: normal scheduling (default {LOOP_PRIORITY}, the nodes' own)",
    )
    p.add_argument(
        "--ab",
        metavar="VARIANTS",
        help="after the phases, run the suite once per variant, alternating, --repeat "
        f"times ({', '.join(VARIANTS)}; tools/bench_ab.py) and print median [min, max]",
    )
    p.add_argument("--repeat", type=int, default=2, help="runs per --ab variant (2)")
    a = p.parse_args(argv)
    phases = [s.strip() for s in a.phases.split(",") if s.strip()]
    bad = [s for s in phases if s not in PHASES]
    if bad or a.duration <= 0:
        p.error(f"unknown phase(s) {bad}" if bad else "--duration must be > 0")
    reason = check_priority(a.realtime_priority)
    if reason:
        p.error(reason)
    variants = [s.strip() for s in (a.ab or "").split(",") if s.strip()]
    if a.ab is not None and check_variants(variants):
        p.error(check_variants(variants))
    if a.repeat < 1:
        p.error("--repeat must be >= 1")
    rt = a.realtime_priority
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        sys.exit("bench: run it through scripts/bench (localhost-only discovery)")
    hold_domain_or_exit("scripts/bench")
    stamp = dt.datetime.now()
    out = a.out or ROOT / "runs" / f"bench-{stamp:%Y%m%d-%H%M%S}"
    reason = check_out(out)
    if reason:
        p.error(reason)
    try:
        out.mkdir(parents=True)
    except OSError as e:
        p.error(f"--out {out}: cannot create it: {e.strerror or e}")
    data: dict = {
        "meta": {
            "date": stamp.isoformat(timespec="seconds"),
            "command": "scripts/bench " + " ".join(argv),
            "duration_s": a.duration,
            "realtime_priority": rt,
            "host": platform.node(),
            "cpus": os.cpu_count(),
            "loadavg_start": os.getloadavg(),
            "ros_domain_id": os.environ.get("ROS_DOMAIN_ID"),
            "logs": str(out),
        }
    }
    print(f"bench: {', '.join(phases)}; {a.duration:g} s per ROS phase; logs in {out}")
    if "offline" in phases:  # first: no ROS threads in this process yet
        print("  offline ...", flush=True)
        data["offline"] = run_offline()
    if "wake" in phases:  # before any ROS process of ours runs
        print("  wake-up price ...", flush=True)
        data["wake"] = run_wake(out)
    mover = TargetMover() if {"suite", "inprocess"} & set(phases) or variants else None
    try:
        if "floor" in phases:
            print("  floor (2 processes) ...", flush=True)
            data["floor"] = run_floor(out, a.duration, inprocess=False, rt=rt)
        if "suite" in phases:
            print("  suite (sim + apdsmc + logger, 3 processes) ...", flush=True)
            data["suite"] = run_suite(out, a.duration, mover, rt)
        if "inprocess" in phases:
            print("  in-process floor ...", flush=True)
            data["inprocess_floor"] = run_floor(out, a.duration, inprocess=True, rt=rt)
            print("  in-process suite (one executor) ...", flush=True)
            data["inprocess"] = run_suite_inprocess(out, a.duration, mover, rt)
        if variants:
            data["ab"] = {v: [] for v in variants}
            for k in range(a.repeat):
                (out / f"ab{k}").mkdir(exist_ok=True)
                for v in variants:
                    print(f"  A/B suite '{v}' ({k + 1}/{a.repeat}) ...", flush=True)
                    run = run_suite(out / f"ab{k}", a.duration, mover, rt, v)
                    run["loadavg"] = os.getloadavg()
                    data["ab"][v].append(run)
    finally:
        if mover is not None:
            mover.close()
    data["meta"]["loadavg_end"] = os.getloadavg()
    add_wake_share(data)
    data["goals"] = evaluate_goals(data)
    print()
    print(table(data))
    print()
    print(goal_lines(data["goals"]))
    if variants:
        print()
        print(ab_table(data["ab"]))
    if a.json:
        a.json.write_text(json.dumps(data, indent=2, default=str) + "\n")
        print(f"\nwrote {a.json}")
    (out / "bench.json").write_text(json.dumps(data, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
