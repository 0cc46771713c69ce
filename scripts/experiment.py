"""The main job: the paper's experiment on the simulated testbed, one run folder out.

Started by ``scripts/experiment`` (which sets up and fixes the ROS environment). Runs the
simulator, the controller and the logger as three processes, exactly what ``ros2 run``
would start, waits ``--duration`` seconds, stops them with SIGINT (as ``ros2 launch``
does), then writes metrics.json and plot.png beside the logger's files.

Before anything starts it checks its input (``--params`` files, ``--out``), holds its ROS
domain (:mod:`crane_msgs_py.domain`) and refuses a domain where another run's nodes are
already on the graph; a start that fails removes what it created. Exit statuses: --help.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from crane_control.laws import LAWS
from crane_msgs_py.domain import hold_domain_or_exit

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
PARAMS = ROOT / "params"
CASES = {
    "nominal": None,
    "heavy_payload": "case1_heavy_payload.yaml",
    "short_cable": "case2_short_cable.yaml",
    "disturbance": "case3_disturbance.yaml",
}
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
    a = p.parse_args(argv)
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


def exe(package: str, name: str) -> str:
    path = INSTALL / package / "lib" / package / name
    if not path.exists():
        sys.exit(f"error: {path} is not installed; run scripts/setup")
    return str(path)


class Proc:
    """A node process with its own process group and a log file in the run folder."""

    def __init__(self, name: str, argv: list[str], log: Path) -> None:
        self.name = name
        self.log = log
        self._fh = open(log, "wb")
        from crane_msgs_py.childproc import die_with_parent  # dies with this script

        self.p = subprocess.Popen(
            argv,
            stdout=self._fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=die_with_parent,
        )

    def alive(self) -> bool:
        return self.p.poll() is None

    def stop(self, timeout: float = 5.0) -> int:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.p.poll() is not None:
                break
            os.killpg(self.p.pid, sig)
            try:
                self.p.wait(timeout)
                break
            except subprocess.TimeoutExpired:
                print(f"  {self.name} did not stop on {sig.name}", file=sys.stderr)
        rc = self.p.wait()
        self._fh.close()
        return rc

    def tail(self, n: int = 15) -> str:
        self._fh.flush()
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-n:])


def last_csv_row(path: Path) -> dict[str, str] | None:
    """Header and last complete line of a growing CSV, cheaply (reads the tail only)."""
    try:
        with open(path, "rb") as f:
            header = f.readline().decode().strip().split(",")
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 4096))
            lines = f.read().decode(errors="replace").split("\n")
    except OSError:
        return None
    full = [ln for ln in lines[:-1] if ln and not ln.startswith(header[0])]
    if not full:
        return None
    vals = full[-1].split(",")
    return dict(zip(header, vals, strict=False)) if len(vals) == len(header) else None


def progress(run: Path, t_wall: float, duration: float) -> str:
    from crane_control.report import log_parts

    parts = log_parts(run) if run.is_dir() else []
    row = last_csv_row(parts[-1]) if parts else None
    if row is None:
        return f"  {t_wall:5.1f} s  waiting for the first control step"
    import math

    return (
        f"  {t_wall:5.1f}/{duration:.0f} s  t={float(row['time_s']):6.2f} s  "
        f"x={float(row['x_m']):+.3f} m  θ={math.degrees(float(row['theta_rad'])):+6.2f}°  "
        f"F={float(row['force_n']):+6.1f} N"
    )


GRAPH_TIMEOUT_S = 60.0
"""Longest wait for the logger and the controller to appear on the ROS graph [s]."""

DISCOVERY_WINDOW_S = 4.0
"""How long the graph is watched for crane nodes before anything starts [s]. A node
already on the domain becomes visible to a new participant only when it next announces
itself, and Fast DDS announces every 3 s (measured on this VM: 0-2.7 s, docs/safety.md);
the last second is for a loaded machine's pauses and for the endpoints that follow."""

NAMES_SETTLE_S = 0.5
"""After a first sight of a crane node, how much longer to watch for the names [s]."""

CRANE_NODES = ("crane_sim", "crane_controller", "crane_logger", "crane_driver")
"""Node names of the suite: one of them on the domain means another run is there."""


def graph_ready(node) -> bool:
    """Whether ``node`` sees the controller's controller_state publisher and
    force_command publisher, and the logger's controller_state subscription and both
    joint_states subscriptions (controller and logger) on the ROS graph."""
    from crane_msgs_py.topics import CONTROLLER_STATE, FORCE_COMMAND, JOINT_STATES

    return (
        node.count_publishers("/" + CONTROLLER_STATE) >= 1
        and node.count_subscribers("/" + CONTROLLER_STATE) >= 1
        and node.count_subscribers("/" + JOINT_STATES) >= 2
        and node.count_publishers("/" + FORCE_COMMAND) >= 1
    )


def crane_nodes_seen(node) -> list[str]:
    """What of a crane run ``node`` sees on the graph: the suite's nodes by name, and any
    other node with a publisher or subscription on joint_states, force_command or
    controller_state (in any namespace)."""
    from crane_msgs_py.topics import CONTROLLER_STATE, FORCE_COMMAND, JOINT_STATES

    own = node.get_fully_qualified_name()

    def fq(ns: str, name: str) -> str:
        return ns.rstrip("/") + "/" + name

    found = [
        fq(ns, name)
        for name, ns in node.get_node_names_and_namespaces()
        if name in CRANE_NODES and fq(ns, name) != own
    ]
    topics = (JOINT_STATES, FORCE_COMMAND, CONTROLLER_STATE)
    for topic, _ in node.get_topic_names_and_types():
        if topic.rsplit("/", 1)[-1] not in topics:
            continue
        for kind, infos in (
            ("publisher", node.get_publishers_info_by_topic(topic)),
            ("subscriber", node.get_subscriptions_info_by_topic(topic)),
        ):
            for info in infos:
                who = fq(info.node_namespace, info.node_name)
                if who != own and who not in found:
                    found.append(f"{who} ({kind} of {topic})")
    return found


class Graph:
    """This process's view of the ROS graph: one node in a context of its own, with
    rclpy's signal handlers left out (Ctrl-C stays a KeyboardInterrupt here)."""

    def __init__(self) -> None:
        import rclpy
        import rclpy.context
        import rclpy.executors
        from rclpy.signals import SignalHandlerOptions

        self._ctx = rclpy.context.Context()
        rclpy.init(context=self._ctx, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(
            "experiment_runner", context=self._ctx, start_parameter_services=False
        )
        self._ex = rclpy.executors.SingleThreadedExecutor(context=self._ctx)
        self._ex.add_node(self.node)

    def spin(self, seconds: float) -> None:
        self._ex.spin_once(timeout_sec=seconds)

    def crane_nodes(self, window: float) -> list[str]:
        """:func:`crane_nodes_seen` after watching the graph for ``window`` seconds (less
        when something is seen earlier)."""
        deadline = time.monotonic() + window
        while True:
            found = crane_nodes_seen(self.node)
            if found:
                # an endpoint can be seen before its node's name: a moment for the names
                time.sleep(NAMES_SETTLE_S)
                return crane_nodes_seen(self.node) or found
            if time.monotonic() >= deadline:
                return found
            time.sleep(0.05)  # the graph is updated by the middleware's own threads

    def close(self) -> None:
        self._ctx.try_shutdown()


def wait_for_graph(graph: Graph, procs: list[Proc], timeout: float) -> str:
    """Wait until the controller publishes controller_state and subscribes joint_states and
    the logger subscribes both, as this process sees the graph; "" then, else the reason.

    The plant starts only then, so that under load (discovery can take seconds) the first
    samples and records are not sent before the logger's subscriptions are matched: a lost
    first record would shift a lock-step log against the pure model.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if graph_ready(graph.node):
            # the graph is what this process sees; give the nodes' own matching a moment
            time.sleep(0.5)
            return ""
        for p in procs:
            if not p.alive():
                return exit_reason(p, "during start-up")
        graph.spin(0.05)
    return f"the logger and the controller did not appear within {timeout:.0f} s"


def exit_reason(p: Proc, when: str) -> str:
    """Why ``p`` exited: its status and the line of its log that says why (a node that
    refuses a start parameter prints one ``error: ...`` line and exits 2)."""
    text = p.log.read_text(errors="replace") if p.log.exists() else ""
    lines = [ln.strip() for ln in text.splitlines()[-40:] if ln.strip()]
    said = [ln for ln in lines if ln.startswith("error:") or "Error" in ln] or lines[-1:]
    why = said[-1] if said else "no output"
    return f"{p.name} exited {when} (status {p.p.returncode}): {why}"


class StartError(Exception):
    """The run could not start; ``status`` 2 when the input is to blame (a parameter a
    node refused), 1 otherwise."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status


def fail(message: str) -> int:
    """One line on stderr for bad input; the exit status 2."""
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def check_out(run: Path) -> str:
    """Reason ``--out`` cannot be a new run folder, or "" (checked before anything starts)."""
    if os.path.lexists(run):
        return f"--out {run} exists; choose another --out (runs are never overwritten)"
    probe = run.parent
    while not os.path.exists(probe) and probe != probe.parent:
        probe = probe.parent
    if not os.path.isdir(probe):
        return f"--out {run}: {probe} is not a folder"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"--out {run}: {probe} is not writable"
    return ""


def make_folders(run: Path, node_logs: Path) -> list[Path]:
    """Create ``run``'s missing parents and the hidden node-log folder beside it; returns
    the folders created, deepest last (what a failed start removes again)."""
    missing = [d for d in (*reversed(run.parents), node_logs) if not d.exists()]
    made: list[Path] = []
    for d in missing:
        try:
            d.mkdir()
        except OSError as e:
            remove_created(made)
            raise StartError(f"--out {run}: cannot create {d}: {e.strerror or e}", 2) from e
        made.append(d)
    return made


def remove_created(folders: list[Path], run: Path | None = None) -> None:
    """Undo a start that failed: the run folder the logger created (it did not exist
    before: :func:`check_out`), then ``folders`` from the deepest (only if empty, except
    the node-log folder, which is ours alone)."""
    if run is not None and run.is_dir():
        shutil.rmtree(run, ignore_errors=True)
    for d in reversed(folders):
        if d.name.startswith(".") and d.name.endswith(".nodes"):
            shutil.rmtree(d, ignore_errors=True)
        else:
            try:
                d.rmdir()
            except OSError:
                pass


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
    node_logs = run.parent / f".{run.name}.nodes"
    mode = "lockstep" if a.lockstep else "realtime"
    for package, name in NODE_EXECUTABLES:
        exe(package, name)  # exits with the reason before anything is created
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
        found = graph.crane_nodes(DISCOVERY_WINDOW_S)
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


def keep_node_logs(run: Path, node_logs: Path, made: list[Path]) -> None:
    """After a failure mid-run: the node logs go into the run folder (beside the partial
    log), or everything goes when the logger never created the folder."""
    if run.is_dir():
        for f in node_logs.iterdir():
            f.rename(run / f"node-{f.name}")
        node_logs.rmdir()
        print(f"  the partial run and the node logs are in {run}")
    else:
        remove_created(made)


def params_args(files: list[str]) -> list[str]:
    out: list[str] = []
    for f in files:
        out += ["--params-file", f]
    return out


def param_files(a: argparse.Namespace) -> tuple[list[str], list[str], list[str]]:
    """The testbed's, the case's and the user's parameter files."""
    common = [str(PARAMS / "testbed.yaml")]
    case = [str(PARAMS / CASES[a.case])] if CASES[a.case] else []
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
        # Logger and controller first, the plant last, so sim time ~ log time and the
        # first samples already find a controller.
        logger = Proc(
            "logger",
            [
                exe("crane_control", "logger"),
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
                exe("crane_control", "controller"),
                "--ros-args",
                *params_args([*common, str(PARAMS / "table1.yaml"), *user]),
                "-p",
                f"law:={a.law}",
            ],
            node_logs / "controller.log",
        )
        procs.append(controller)
        reason = wait_for_graph(graph, [logger, controller], timeout=GRAPH_TIMEOUT_S)
        if reason:
            bad = [p for p in procs if not p.alive() and p.p.returncode == 2]
            raise StartError(reason, 2 if bad else 1)
        graph.close()  # not needed any more: one participant less during the run
        sim_extra = ["-p", f"mode:={mode}"]
        if a.lockstep:
            # Wait for the controller and the logger (both subscribe joint_states), so the
            # first record is logged too.
            sim_extra += ["-p", f"lockstep_steps:={steps}", "-p", "lockstep_min_subscribers:=2"]
        else:
            # Real time waits for the same two readers: a sample sent before the logger's
            # subscription has matched never reaches it.
            sim_extra += ["-p", "start_min_subscribers:=2"]
        sim = Proc(
            "sim",
            [
                exe("crane_sim", "sim"),
                "--ros-args",
                *params_args([*common, *case, *user]),
                *sim_extra,
            ],
            node_logs / "sim.log",
        )
        procs.append(sim)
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
    rc = finish(a, run, node_logs, mode)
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
    files = [*common, str(PARAMS / "table1.yaml"), *case, *user]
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
            "crane_sim:lockstep_min_subscribers:=2",
        ]
    else:
        argv += ["-p", "crane_sim:start_min_subscribers:=2"]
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
    rc = finish(a, run, node_logs, mode)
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


def finish(a: argparse.Namespace, run: Path, node_logs: Path, mode: str) -> int:
    """Move the node logs into the run folder, then write metrics.json and plot.png from
    the whole log (every part file)."""
    for f in node_logs.iterdir():
        f.rename(run / f"node-{f.name}")
    node_logs.rmdir()

    from crane_control.report import (
        load_run_log,
        plot_run,
        run_metrics,
        summary_lines,
        write_metrics,
    )

    try:
        df, files = load_run_log(run)
    except FileNotFoundError as e:
        print(f"error: {e}")
        return 1
    if len(df) < 2:
        print(f"error: the log of {run} has {len(df)} rows")
        return 1
    m = run_metrics(df)
    write_metrics(m, run / "metrics.json")
    plot_run(df, run / "plot.png", title=f"{a.law} — {a.case} ({mode})")
    where = (
        files[0].name
        if len(files) == 1
        else f"{len(files)} parts: " + ", ".join(f.name for f in files)
    )
    print(f"\n{len(df)} control steps logged over {df['time_s'].iloc[-1]:.3f} s ({where});")
    print("metrics:")
    for line in summary_lines(m):
        print("  " + line)
    print(f"files: {', '.join(sorted(p.name for p in run.iterdir()))}\n  in {run}")
    summary = read_summary(run / "summary.json")
    if not summary.get("plant_log_complete", True):
        print(f"warning: {summary.get('plant_log_note', 'the plant log is incomplete')}")
    return 0


def read_summary(path: Path) -> dict:
    """The logger's summary.json, or {} when it is missing or unreadable (the log itself is
    what the report is made from)."""
    import json

    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
