"""scripts/bench: the performance figures of issue 7 in one run, judged against the floor.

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
    that compiles; the compile times are reported too).

The JSON file (``--json``) is nested: ``{"floor": {"rtt_p50_us": ...}, "suite":
{"cpu_pct": {"sim": ...}}, ...}``, so the dotted key ``suite.cpu_pct.sim`` is
``data["suite"]["cpu_pct"]["sim"]``; ``goals`` lists every goal with its verdict.
Node logs and the run folders are kept in ``runs/bench-<date-time>/``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from experiment import PARAMS, ROOT, Proc, exe

from crane_msgs_py.domain import hold_domain_or_exit
from crane_msgs_py.realtime import check_priority

PHASES = ("wake", "floor", "suite", "inprocess", "offline")
WARMUP_S = 2.0
"""After the loop has started, wait this long before the CPU window opens [s]."""
START_TIMEOUT_S = 60.0
MOVE_PERIOD_S = 10.0
"""The suite's target toggles 0.6 m <-> 0 m this often, so the trolley keeps moving [s]."""
TARGETS = (0.0, 0.6)
CLK_TCK = os.sysconf("SC_CLK_TCK")
BENCH_FLOOR = Path(__file__).resolve().parent / "bench_floor.py"
BENCH_WAKE = Path(__file__).resolve().parent / "bench_wake.py"
WAKE_S = 10.0
"""Length of the wake phase [s] (its figure is a mean over ~10 000 wake-ups)."""


# --- /proc ---------------------------------------------------------------------------------


def _stat_fields(path: str) -> list[str]:
    with open(path) as f:
        return f.read().rsplit(")", 1)[1].split()


def cpu_seconds(pid: int, tid: int | None = None) -> float:
    """User + system CPU time [s] of a process (or one of its threads)."""
    path = f"/proc/{pid}/stat" if tid is None else f"/proc/{pid}/task/{tid}/stat"
    f = _stat_fields(path)
    return (int(f[11]) + int(f[12])) / CLK_TCK


def wakeups(pid: int) -> int:
    """Voluntary context switches of all threads of a process so far: how often one of
    them went to sleep and was woken again (on a VM each costs tens of us of CPU)."""
    total = 0
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return 0
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/status") as f:
                for line in f:
                    if line.startswith("voluntary_ctxt_switches:"):
                        total += int(line.split()[1])
                        break
        except OSError:
            pass  # the thread ended
    return total


def machine_ticks() -> tuple[int, int, int]:
    """(total, busy, steal) jiffies of all CPUs from /proc/stat."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    idle = v[3] + v[4]
    steal = v[7] if len(v) > 7 else 0
    total = sum(v[:8])
    return total, total - idle - steal, steal


class CpuWindow:
    """CPU share [% of one core] of some processes, and of the machine, over a window.

    ``cpu_main_thread_pct`` is the main thread (the executor: Python callbacks and rclpy),
    the rest is Fast DDS's receive and event threads and the events executor's timer thread;
    ``wakeups_per_s`` counts how often a thread of the process slept and was woken.
    """

    def __init__(self, pids: dict[str, int]) -> None:
        self.pids = pids
        self.t0 = time.monotonic()
        self.c0 = {n: (cpu_seconds(p), cpu_seconds(p, p)) for n, p in pids.items()}
        self.w0 = {n: wakeups(p) for n, p in pids.items()}
        self.m0 = machine_ticks()
        self.load0 = os.getloadavg()

    def close(self) -> dict[str, object]:
        el = time.monotonic() - self.t0
        out: dict[str, object] = {"window_s": round(el, 2)}
        cpu, main = {}, {}
        for n, p in self.pids.items():
            tot0, main0 = self.c0[n]
            cpu[n] = 100.0 * (cpu_seconds(p) - tot0) / el
            main[n] = 100.0 * (cpu_seconds(p, p) - main0) / el
        out["wakeups_per_s"] = {n: (wakeups(p) - self.w0[n]) / el for n, p in self.pids.items()}
        m1 = machine_ticks()
        dt_ = max(1, m1[0] - self.m0[0])
        out["cpu_pct"] = cpu
        out["cpu_main_thread_pct"] = main
        out["machine"] = {
            "busy_pct_of_all_cores": 100.0 * (m1[1] - self.m0[1]) / dt_,
            "steal_pct": 100.0 * (m1[2] - self.m0[2]) / dt_,
            "loadavg_1min_start": self.load0[0],
            "loadavg_1min_end": os.getloadavg()[0],
        }
        return out


# --- helpers -------------------------------------------------------------------------------


def wait_for(pred: Callable[[], bool], timeout: float, procs: list[Proc], what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        dead = [p for p in procs if not p.alive()]
        if dead:
            p = dead[0]
            raise RuntimeError(f"{p.name} exited while waiting for {what}:\n{p.tail()}")
        time.sleep(0.05)
    raise RuntimeError(f"timed out after {timeout:.0f} s waiting for {what}")


def json_line(log: Path, tag: str) -> dict:
    m = re.search(tag + r" (\{.*\})", log.read_text(errors="replace"))
    if not m:
        raise RuntimeError(f"no {tag} line in {log}:\n{log.read_text(errors='replace')[-1500:]}")
    return json.loads(m.group(1))


def csv_rows(path: Path) -> int:
    try:
        with open(path, "rb") as f:
            return max(0, f.read().count(b"\n") - 1)
    except OSError:
        return 0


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


def loop_figures(timing: dict) -> dict[str, float]:
    keys = (
        "rtt_p50_us",
        "rtt_p99_us",
        "rtt_max_us",
        "missed_pct",
        "missed_updates",
        "samples",
        "answers",
        "rate_hz",
        "late_p50_us",
        "late_p99_us",
        "late_max_us",
    )
    return {k: timing.get(k, math.nan) for k in keys}


class TargetMover:
    """Toggles the controller's target_position through its parameter service."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.parameter_client import AsyncParameterClient

        from crane_msgs_py.runtime import make_executor

        self._ctx = Context()
        rclpy.init(context=self._ctx)
        self._node = rclpy.create_node("bench_mover", context=self._ctx)
        self._client = AsyncParameterClient(self._node, "crane_controller")
        self._ex = make_executor("events", context=self._ctx)
        self._ex.add_node(self._node)
        self.start()

    def start(self) -> None:
        """A new phase: the first move MOVE_PERIOD_S from now, counted from 0."""
        self._next = time.monotonic() + MOVE_PERIOD_S
        self._k = 0
        self.moves = 0

    def tick(self) -> None:
        from rclpy.parameter import Parameter

        self._ex.spin_once(timeout_sec=0.0)
        now = time.monotonic()
        if now >= self._next and self._client.services_are_ready():
            self._next = now + MOVE_PERIOD_S
            target = TARGETS[self._k % 2]
            self._k += 1
            self._client.set_parameters([Parameter("target_position", value=target)])
            self.moves += 1

    def close(self) -> None:
        import rclpy

        self._node.destroy_node()
        rclpy.try_shutdown(context=self._ctx)


def stop_all(procs: list[Proc]) -> dict[str, int]:
    return {p.name: p.stop() for p in procs}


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
    _roles(res, {"floor": "total"} if inprocess else {"ping": "plant", "echo": "controller"})
    return res


def _roles(res: dict, names: dict[str, str]) -> None:
    """Name the per-process figures by role (plant, controller, logger; total in-process)."""
    for key in ("cpu_pct", "cpu_main_thread_pct", "wakeups_per_s"):
        res[key] = {names.get(k, k): v for k, v in res[key].items()}
        if "sim" in res[key]:
            res[key]["plant"] = res[key]["sim"]


def _suite_result(sim_log: Path, run: Path, win: dict, rcs: dict, moves: int) -> dict:
    res = {**loop_figures(json_line(sim_log, "LOOP_TIMING")), **win}
    _roles(res, {"bringup": "total"})
    summary = json.loads((run / "summary.json").read_text())
    res["logger_lost"] = summary["lost_records"]
    for k in ("rows_written", "plant_samples_without_record", "records_without_plant_sample"):
        res[k] = summary.get(k)
    res["moves"] = moves
    res["exit_status"] = rcs
    return res


def run_suite(out: Path, duration: float, mover: TargetMover, rt: int = 0) -> dict:
    run = out / "suite-run"
    testbed = ["--params-file", str(PARAMS / "testbed.yaml")]
    table1 = ["--params-file", str(PARAMS / "table1.yaml")]
    logger = Proc(
        "logger",
        [exe("crane_control", "logger"), "--ros-args", "-p", f"output_dir:={run}"],
        out / "suite-logger.log",
    )
    controller = Proc(
        "controller",
        realtime([exe("crane_control", "apdsmc"), "--ros-args", *testbed, *table1], rt),
        out / "suite-controller.log",
    )
    sim = Proc(
        "sim",
        realtime([exe("crane_sim", "sim"), "--ros-args", *testbed], rt),
        out / "suite-sim.log",
    )
    procs = [logger, controller, sim]
    try:
        wait_for(
            lambda: csv_rows(run / "log.csv") > 0, START_TIMEOUT_S, procs, "the first logged row"
        )
        win = measure_window(duration, procs, mover)
    finally:
        # the plant first (its LOOP_TIMING covers the loop), the logger last
        rcs = stop_all([sim, controller, logger])
    return _suite_result(sim.log, run, win, rcs, mover.moves)


def run_suite_inprocess(out: Path, duration: float, mover: TargetMover, rt: int = 0) -> dict:
    run = out / "inprocess-run"
    bringup = Proc(
        "bringup",
        realtime(
            [
                sys.executable,
                "-m",
                "crane_control.bringup",
                "--ros-args",
                "--params-file",
                str(PARAMS / "testbed.yaml"),
                "--params-file",
                str(PARAMS / "table1.yaml"),
                "-p",
                f"crane_logger:output_dir:={run}",
            ],
            rt,
        ),
        out / "inprocess-bringup.log",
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
    return _suite_result(bringup.log, run, win, rcs, mover.moves)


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


def add_wake_share(data: dict) -> None:
    """Per process: wake-ups/s x the price of one (phase wake) = CPU % of waking alone."""
    price = _get(data, "wake.us_per_wakeup")
    if math.isnan(price):
        return
    for phase in ("floor", "suite", "inprocess_floor", "inprocess"):
        res = data.get(phase)
        if res and "wakeups_per_s" in res:
            res["wake_cpu_pct"] = {n: w * price * 1e-4 for n, w in res["wakeups_per_s"].items()}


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
    return {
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


# --- goals and table -----------------------------------------------------------------------


def _get(data: dict, dotted: str) -> float:
    v: object = data
    for k in dotted.split("."):
        if not isinstance(v, dict) or k not in v:
            return math.nan
        v = v[k]
    return float(v)  # type: ignore[arg-type]


def evaluate_goals(data: dict) -> list[dict]:
    """Every goal of issue 7, judged on this run (the floor measured in the same run)."""
    g = []

    def goal(key: str, op: str, limit: float, how: str) -> None:
        v = _get(data, key)
        if math.isnan(v) or math.isnan(limit):
            verdict, margin = "N/A", math.nan
        else:
            ok = v <= limit if op == "<=" else (v >= limit if op == ">=" else v == limit)
            verdict = "PASS" if ok else "MISS"
            margin = (limit - v) if op == "<=" else (v - limit)
        g.append(
            {"key": key, "value": v, "op": op, "limit": limit, "how": how, "verdict": verdict}
            | {"margin": margin}
        )

    f50, f99 = _get(data, "floor.rtt_p50_us"), _get(data, "floor.rtt_p99_us")
    fm = _get(data, "floor.missed_pct")
    goal("suite.rtt_p50_us", "<=", 1.3 * f50, f"1.3 x floor {f50:.0f} us")
    goal("suite.rtt_p99_us", "<=", 1.5 * f99, f"1.5 x floor {f99:.0f} us")
    goal("suite.missed_pct", "<=", max(0.5, 1.5 * fm), f"max(0.5, 1.5 x floor {fm:.3f} %)")
    goal("suite.logger_lost", "==", 0.0, "no record lost")
    goal("suite.cpu_pct.sim", "<=", 25.0, "% of one core")
    goal("suite.cpu_pct.controller", "<=", 20.0, "% of one core")
    goal("suite.cpu_pct.logger", "<=", 25.0, "% of one core")
    goal("offline.realtime_factor", ">=", 300.0, "20 s run in <= 67 ms")
    goal("offline.batch1000_s", "<=", 5.0, "s wall")
    return g


def _fmt(v: object, nd: int = 1) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.{nd}f}"
    return str(v)


def table(data: dict) -> str:
    cols = [("floor", "floor"), ("suite", "suite"), ("in-proc floor", "inprocess_floor")]
    cols.append(("in-proc suite", "inprocess"))
    rows = [
        ("rate [Hz]", "rate_hz", 1),
        ("RTT p50 [us]", "rtt_p50_us", 0),
        ("RTT p99 [us]", "rtt_p99_us", 0),
        ("RTT max [us]", "rtt_max_us", 0),
        ("missed updates [%]", "missed_pct", 3),
        ("timer lateness p50 [us]", "late_p50_us", 0),
        ("timer lateness p99 [us]", "late_p99_us", 0),
        ("logger lost records", "logger_lost", 0),
        ("CPU plant (sim/ping) [%]", "cpu_pct.plant", 1),
        ("CPU controller (apdsmc/echo) [%]", "cpu_pct.controller", 1),
        ("CPU logger [%]", "cpu_pct.logger", 1),
        ("CPU one process (in-proc) [%]", "cpu_pct.total", 1),
        ("wake-ups/s plant", "wakeups_per_s.plant", 0),
        ("wake-ups/s controller", "wakeups_per_s.controller", 0),
        ("wake-ups/s logger", "wakeups_per_s.logger", 0),
        ("wake-ups/s one process", "wakeups_per_s.total", 0),
        ("  x price: CPU of waking, plant [%]", "wake_cpu_pct.plant", 1),
        ("  x price: CPU of waking, controller [%]", "wake_cpu_pct.controller", 1),
        ("  x price: CPU of waking, logger [%]", "wake_cpu_pct.logger", 1),
        ("  x price: CPU of waking, one process [%]", "wake_cpu_pct.total", 1),
        ("machine busy, all cores [%]", "machine.busy_pct_of_all_cores", 0),
        ("steal [%]", "machine.steal_pct", 1),
    ]
    present = [(h, k) for h, k in cols if k in data]
    w0 = max(len(r[0]) for r in rows) + 2
    lines = [" " * w0 + "".join(f"{h:>15}" for h, _ in present)]
    for label, key, nd in rows:
        vals = [_fmt(_get(data[k], key), nd) for _, k in present]
        if all(v == "-" for v in vals):
            continue
        lines.append(f"{label:<{w0}}" + "".join(f"{v:>15}" for v in vals))
    wake = data.get("wake")
    if wake:
        lines.append(
            f"wake-up price: {wake['us_per_wakeup']:.0f} us of CPU each (a process that only "
            f"sleeps to 1 kHz deadlines: {wake['cpu_pct']:.1f} % of a core, "
            f"{wake['wakeups_per_s']:.0f} wake-ups/s)"
        )
    off = data.get("offline")
    if off:
        lines.append(
            f"offline: real-time factor {off['realtime_factor']:.0f} (one 20 s APD-SMC run, "
            f"compiled, median {off['run20s_ms_median']:.1f} ms of {off['run20s_ms_all']}; "
            f"plain Python {off['realtime_factor_plain']:.0f}; compiling "
            f"{off['compile_s']:.2f} s); 1000-run batch {off['batch1000_s']:.2f} s wall "
            f"({off['batch1000_cpu_s']:.2f} s CPU; compiling {off['batch_compile_s']:.2f} s)"
        )
    return "\n".join(lines)


def goal_lines(goals: list[dict]) -> str:
    out = []
    for g in goals:
        unit_rel = ""
        if g["verdict"] in ("PASS", "MISS") and g["limit"] not in (0.0,):
            unit_rel = f" ({100.0 * g['margin'] / abs(g['limit']):+.0f} % of the limit)"
        out.append(
            f"{g['verdict']:<5} {g['key']:<26} {_fmt(g['value'], 2):>9} {g['op']} "
            f"{_fmt(g['limit'], 2):<9} [{g['how']}]  margin {_fmt(g['margin'], 2)}{unit_rel}"
        )
    return "\n".join(out)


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
        default=0,
        metavar="N",
        help="run the loop's processes (ping and echo, sim and controller, the in-process "
        "ones; not the logger) under SCHED_FIFO N with chrt (0: normal scheduling, default)",
    )
    a = p.parse_args(argv)
    phases = [s.strip() for s in a.phases.split(",") if s.strip()]
    bad = [s for s in phases if s not in PHASES]
    if bad or a.duration <= 0:
        p.error(f"unknown phase(s) {bad}" if bad else "--duration must be > 0")
    reason = check_priority(a.realtime_priority)
    if reason:
        p.error(reason)
    rt = a.realtime_priority
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        sys.exit("bench: run it through scripts/bench (localhost-only discovery)")
    hold_domain_or_exit("scripts/bench")
    stamp = dt.datetime.now()
    out = a.out or ROOT / "runs" / f"bench-{stamp:%Y%m%d-%H%M%S}"
    out.mkdir(parents=True, exist_ok=False)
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
    mover = TargetMover() if {"suite", "inprocess"} & set(phases) else None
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
    if a.json:
        a.json.write_text(json.dumps(data, indent=2, default=str) + "\n")
        print(f"\nwrote {a.json}")
    (out / "bench.json").write_text(json.dumps(data, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
