"""The main job: the paper's experiment on the simulated testbed, one run folder out.

Started by ``scripts/experiment`` (which sets up and fixes the ROS environment). Runs the
simulator, the controller and the logger as three processes, exactly what ``ros2 run``
would start, waits ``--duration`` seconds, stops them with SIGINT (as ``ros2 launch``
does), then writes metrics.json and plot.png beside the logger's files.

Before anything starts it checks its input (``--params`` files, ``--out``), holds its ROS
domain (:mod:`crane_msgs_py.runtime.domain`) and refuses a domain where another run's nodes are
already on the graph; a start that fails removes what it created. Exit statuses: --help.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import signal
import sys
import time
from pathlib import Path

from crane_control.laws import LAWS
from crane_control.scenarios import CASES, GAINS_FILE, TESTBED_FILE
from crane_control.tools.checkout import INSTALL, PARAMS, ROOT
from crane_control.tools.graph import DISCOVERY_WINDOW_S, Graph, wait_for_graph
from crane_control.tools.procs import Proc, ended, executable, exit_reason
from crane_control.tools.runs import (
    StartError,
    check_out,
    finish,
    keep_node_logs,
    make_folders,
    node_log_folder,
    progress,
    remove_created,
)
from crane_msgs_py.runtime.domain import hold_domain_or_exit

RATE_HZ = 1000.0
INTERRUPTED = 130
"""Exit status of a run stopped by Ctrl-C / SIGINT (128 + SIGINT, as a shell reports it)."""
NODE_EXECUTABLES = (
    ("crane_control", "logger"),
    ("crane_control", "controller"),
    ("crane_sim", "sim"),
)


PROG = "scripts/experiment"

EXIT_STATUS = """exit status:
  0    the run is complete (metrics.json and plot.png written)
  1    a node failed or the run did not finish (node logs in the run folder)
  2    bad input: an option, a --params file, --out, a start parameter a node refused,
       or a domain that another run uses (nothing is kept: the same --out works again)
  130  interrupted (Ctrl-C / SIGINT): the nodes were stopped, the log is complete up to
       there and its metrics are written, but the run is shorter than --duration"""


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Run the paper's experiment on the simulated testbed: simulator, "
        "controller and CSV logger as separate ROS 2 processes.",
        epilog=EXIT_STATUS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--law", choices=tuple(LAWS), default="apdsmc", help="control law (apdsmc)")
    p.add_argument("--case", choices=tuple(CASES), default="nominal", help="paper case")
    p.add_argument("--duration", type=float, default=20.0, help="run length [s] (20)")
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="simulator waits for each force (sim time, load-independent results)",
    )
    p.add_argument(
        "--params", type=Path, action="append", default=[], help="extra ROS params file(s)"
    )
    p.add_argument("--out", type=Path, help="run folder (default runs/<date-time>-<law>-<case>)")
    p.add_argument(
        "--in-process",
        action="store_true",
        help="all three nodes on one executor in one process (crane_control.bringup): "
        "about a third of the CPU and half the round trip of three processes",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "--graph-window",
        type=float,
        default=DISCOVERY_WINDOW_S,
        metavar="S",
        help=f"how long to look at the domain for another run's nodes before anything "
        f"starts [s] ({DISCOVERY_WINDOW_S:g}: Fast DDS announces a participant every 3 s); "
        "0 skips the look, for a domain you know is yours (scripts/compare --ros looks "
        "once, before its first run)",
    )
    a = p.parse_args(argv)
    if not (0.0 <= a.graph_window <= 60.0):
        p.error(f"--graph-window must be in [0, 60] s, got {a.graph_window}")
    if not (0.0 < a.duration <= 3600.0):
        p.error(f"--duration must be in (0, 3600] s, got {a.duration}")
    for f in a.params:
        if not f.is_file():
            p.error(f"--params {f}: no such file")
    return a


def check_params_files(paths: list[Path]) -> list[str]:
    """One-line errors of the ``--params`` files, checked before any node starts: not
    YAML, not a parameter file, an unknown node or parameter name (with the closest
    valid one). A node given a malformed file dies in rcl with a traceback that names
    neither the problem nor its line, and a misspelt name would be ignored."""
    from crane_control.paramfiles import check_files

    return [f"--params {e}" for e in check_files(paths)]


SIM_START = "/crane_sim/start"
"""The simulator's service that releases a plant started with ``start_paused``."""

GRAPH_TIMEOUT_S = 60.0
"""Longest wait for the logger and the controller to appear on the ROS graph [s]."""


def fail(message: str) -> int:
    """One line on stderr for bad input; the exit status 2."""
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def main(argv: list[str]) -> int:
    a = parse_args(argv)
    errors = check_params_files(a.params)
    if errors:
        for e in errors[:-1]:
            fail(e)
        return fail(errors[-1])
    domain = hold_domain_or_exit(PROG)
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run = Path(os.path.abspath(a.out or ROOT / "runs" / f"{stamp}-{a.law}-{a.case}"))
    reason = check_out(run)
    if reason:
        return fail(reason)
    node_logs = node_log_folder(run)
    mode = "lockstep" if a.lockstep else "realtime"
    for package, name in NODE_EXECUTABLES:
        executable(INSTALL, package, name)  # exits with the reason before anything is created
    print(
        f"experiment: law={a.law} case={a.case} duration={a.duration:g} s mode={mode}\n"
        f"  run folder {run}\n  ROS_DOMAIN_ID={domain} (join the run from another shell "
        f"with ROS_DOMAIN_ID={domain}; never start a second run on it) "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}",
        flush=True,
    )
    graph: Graph | None = None
    made: list[Path] = []
    started: list[bool] = []  # gets an entry once the plant runs
    try:
        made = make_folders(run, node_logs)
        graph = Graph()
        found = graph.crane_nodes(a.graph_window) if a.graph_window > 0 else []
        if found:
            remove_created(made)
            return fail(
                f"ROS_DOMAIN_ID={domain} already has crane nodes: {', '.join(found)}; "
                "another run is using this domain. Stop it (a node killed with SIGKILL stays "
                "listed for about 20 s), or unset ROS_DOMAIN_ID so that scripts/experiment "
                "picks a free domain; nothing was started"
            )
        runner = run_in_process if a.in_process else run_nodes
        rc = runner(a, run, node_logs, graph, started)
    except StartError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        if not started:
            remove_created(made, run)
            if made:
                print(f"  nothing was kept: the same --out can be used again ({run})")
        else:
            keep_node_logs(run, node_logs, made)
        return e.status
    except KeyboardInterrupt:
        if not started:
            remove_created(made, run)
            print("\ninterrupted before the run started: nothing was kept")
        return INTERRUPTED
    finally:
        if graph is not None:
            graph.close()
    return rc


def params_args(files: list[str]) -> list[str]:
    out: list[str] = []
    for f in files:
        out += ["--params-file", f]
    return out


def lockstep_priority(a: argparse.Namespace, node: str = "") -> list[str]:
    """``realtime_priority:=0`` in lock-step (``node:``-qualified for the bringup): the
    simulator waits for every answer, so no deadline can be missed and SCHED_FIFO would
    only take the cores from everything else on the machine (docs/decisions.md)."""
    return ["-p", f"{node}realtime_priority:=0"] if a.lockstep else []


def param_files(a: argparse.Namespace) -> tuple[list[str], list[str], list[str]]:
    """The testbed's, the case's and the user's parameter files."""
    common = [str(PARAMS / TESTBED_FILE)]
    overlay = CASES[a.case].params_file
    case = [str(PARAMS / overlay)] if overlay else []
    user = [str(f.resolve()) for f in a.params]
    return common, case, user


def run_nodes(
    a: argparse.Namespace, run: Path, node_logs: Path, graph: Graph, started: list[bool]
) -> int:
    """The three nodes as three processes; ``started`` gets an entry once the plant runs
    (from then on a failure keeps what was logged)."""
    common, case, user = param_files(a)
    steps = round(a.duration * RATE_HZ)
    mode = "lockstep" if a.lockstep else "realtime"
    procs: list[Proc] = []
    rcs: dict[str, int] = {}
    interrupted = False
    try:
        # All three at once, the plant paused (start_paused), so the simulator's start-up
        # overlaps theirs; it is released once the logger's reader has matched the
        # controller's records (wait_for_graph), so the first record is logged, and it
        # then waits for the controller's reader of its samples itself.
        logger = Proc(
            "logger",
            [
                executable(INSTALL, "crane_control", "logger"),
                "--ros-args",
                "-p",
                f"output_dir:={run}",
                "-p",
                f"duration:={a.duration}",
            ],
            node_logs / "logger.log",
        )
        procs.append(logger)
        controller = Proc(
            "controller",
            [
                executable(INSTALL, "crane_control", "controller"),
                "--ros-args",
                *params_args([*common, str(PARAMS / GAINS_FILE), *user]),
                "-p",
                f"law:={a.law}",
                *lockstep_priority(a),
            ],
            node_logs / "controller.log",
        )
        procs.append(controller)
        sim_extra = ["-p", f"mode:={mode}", "-p", "start_paused:=true"]
        if a.lockstep:
            sim_extra += ["-p", f"lockstep_steps:={steps}", "-p", "lockstep_min_subscribers:=1"]
        else:
            sim_extra += ["-p", "start_min_subscribers:=1"]
        sim = Proc(
            "sim",
            [
                executable(INSTALL, "crane_sim", "sim"),
                "--ros-args",
                *params_args([*common, *case, *user]),
                *sim_extra,
                *lockstep_priority(a),
            ],
            node_logs / "sim.log",
        )
        procs.append(sim)
        reason = wait_for_graph(graph, procs, timeout=GRAPH_TIMEOUT_S) or graph.trigger(
            SIM_START, GRAPH_TIMEOUT_S, lambda: ended(procs)
        )
        if reason:
            bad = [p for p in procs if not p.alive() and p.p.returncode == 2]
            raise StartError(reason, 2 if bad else 1)
        graph.close()  # not needed any more: one participant less during the run
        started.append(True)

        # The logger ends the run: with duration:=D it writes the steps with time_s < D
        # and exits by itself (summary.json: interrupted false); then the others stop.
        # In lock-step the simulator may finish first (lockstep_steps).
        early = [controller] if a.lockstep else [controller, sim]
        reason = watch_run(a, run, logger, early)
        if reason:
            raise StartError(reason)
    except KeyboardInterrupt:
        if not started:
            raise
        interrupted = True
        print("\ninterrupted: stopping the nodes (the log stays complete)")
    finally:
        # Stop in reverse start order (sim, controller, logger) so the logger records
        # every last step.
        rcs = {p.name: p.stop() for p in reversed(procs)}
    if rcs.get("logger") not in (0, None):
        print(f"error: the logger exited with status {rcs['logger']}:")
        print((node_logs / "logger.log").read_text(errors="replace")[-2000:])
        return 1
    bad = {k: v for k, v in rcs.items() if v not in (0, -signal.SIGINT)}
    if bad:
        print(f"warning: exit status {bad}; node logs in {node_logs}")
    rc = finish(run, node_logs, f"{a.law} — {a.case} ({mode})")
    return INTERRUPTED if interrupted else rc


def run_in_process(
    a: argparse.Namespace, run: Path, node_logs: Path, graph: Graph, started: list[bool]
) -> int:
    """The same run with the three nodes on one executor (``crane_control.bringup``).

    Every params file goes to the one process; their ``crane_sim:`` / ``crane_controller:``
    sections apply to their node only, and the command-line overrides name their node.
    """
    common, case, user = param_files(a)
    steps = round(a.duration * RATE_HZ)
    mode = "lockstep" if a.lockstep else "realtime"
    files = [*common, str(PARAMS / GAINS_FILE), *case, *user]
    argv = [sys.executable, "-m", "crane_control.bringup", "--ros-args", *params_args(files)]
    argv += [
        "-p",
        f"crane_logger:output_dir:={run}",
        "-p",
        f"crane_logger:duration:={a.duration}",
        "-p",
        f"crane_controller:law:={a.law}",
        "-p",
        f"crane_sim:mode:={mode}",
    ]
    if a.lockstep:
        # a few steps beyond the logger's duration: the logger's finish ends the process
        argv += [
            "-p",
            f"crane_sim:lockstep_steps:={steps + 50}",
            "-p",
            "crane_sim:lockstep_min_subscribers:=1",
            *lockstep_priority(a, "crane_sim:"),
            *lockstep_priority(a, "crane_controller:"),
        ]
    else:
        argv += ["-p", "crane_sim:start_min_subscribers:=1"]
    graph.close()
    # One process: its plant runs as soon as its nodes are up.
    proc = Proc("bringup", argv, node_logs / "bringup.log")
    started.append(True)
    rc: int | None = None
    interrupted = False
    try:
        reason = watch_run(a, run, proc, [])
        if reason:
            raise StartError(reason)
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: stopping the nodes (the log stays complete)")
    finally:
        rc = proc.stop()
    if rc == 2 and not interrupted:
        # a node of the bringup refused its start parameters: nothing ran
        started.clear()
        raise StartError(exit_reason(proc, "at start"), 2)
    if rc not in (0, -signal.SIGINT):
        print(f"error: the in-process bringup exited with status {rc}:")
        print((node_logs / "bringup.log").read_text(errors="replace")[-2000:])
        return INTERRUPTED if interrupted else 1
    rc = finish(run, node_logs, f"{a.law} — {a.case} ({mode})")
    return INTERRUPTED if interrupted else rc


def watch_run(a: argparse.Namespace, run: Path, ender: Proc, others: list[Proc]) -> str:
    """Print progress once a second until ``ender`` exits (the run is over). The reason,
    when one of ``others`` exits first or the run takes too long; else ""."""
    t0 = time.monotonic()
    next_print = 1.0
    limit = (60.0 + 20.0 * a.duration) if a.lockstep else (a.duration + 30.0)
    while ender.alive():
        el = time.monotonic() - t0
        for p in others:
            if not p.alive():
                return exit_reason(p, "early")
        if el > limit:
            return f"the run did not finish within {limit:.0f} s"
        if not a.quiet and el >= next_print:
            print(progress(run, el, a.duration), flush=True)
            next_print += 1.0
        time.sleep(0.05)
    return ""


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
