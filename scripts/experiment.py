"""The main job: the paper's experiment on the simulated testbed, one run folder out.

Started by ``scripts/experiment`` (which sets up and fixes the ROS environment). Runs the
simulator, the controller and the logger as three processes, exactly what ``ros2 run``
would start, waits ``--duration`` seconds, stops them with SIGINT (as ``ros2 launch``
does), then writes metrics.json and plot.png beside the logger's files.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
PARAMS = ROOT / "params"
CASES = {
    "nominal": None,
    "heavy_payload": "case1_heavy_payload.yaml",
    "short_cable": "case2_short_cable.yaml",
    "disturbance": "case3_disturbance.yaml",
}
LAWS = ("apdsmc", "lqr", "ecc", "smc", "pd")
RATE_HZ = 1000.0


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="scripts/experiment",
        description="Run the paper's experiment on the simulated testbed: simulator, "
        "controller and CSV logger as separate ROS 2 processes.",
    )
    p.add_argument("--law", choices=LAWS, default="apdsmc", help="control law (apdsmc)")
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
    row = last_csv_row(run / "log.csv")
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


def wait_for_graph(procs: list[Proc], timeout: float) -> bool:
    """Wait until the controller publishes controller_state and subscribes joint_states and
    the logger subscribes both, as this process sees the graph.

    The plant starts only then, so that under load (discovery can take seconds) the first
    samples and records are not sent before the logger's subscriptions are matched: a lost
    first record would shift a lock-step log against the pure model.
    """
    import rclpy
    import rclpy.context
    import rclpy.executors

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("experiment_runner", context=ctx, start_parameter_services=False)
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if graph_ready(node):
                # the graph is what this process sees; give the nodes' own matching a moment
                time.sleep(0.5)
                return True
            for p in procs:
                if not p.alive():
                    print(f"error: {p.name} exited during start-up (status {p.p.returncode}):")
                    print(p.tail())
                    return False
            ex.spin_once(timeout_sec=0.05)
        print(f"error: the logger and the controller did not appear within {timeout:.0f} s")
        return False
    finally:
        ctx.try_shutdown()


def main(argv: list[str]) -> int:
    a = parse_args(argv)
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run = a.out or ROOT / "runs" / f"{stamp}-{a.law}-{a.case}"
    if run.exists():
        print(f"error: {run} exists; choose another --out (runs are never overwritten)")
        return 2
    run.parent.mkdir(parents=True, exist_ok=True)
    node_logs = run.parent / f".{run.name}.nodes"
    node_logs.mkdir(exist_ok=True)

    common = [str(PARAMS / "testbed.yaml")]
    case = [str(PARAMS / CASES[a.case])] if CASES[a.case] else []
    user = [str(f.resolve()) for f in a.params]

    def params_args(files: list[str]) -> list[str]:
        out: list[str] = []
        for f in files:
            out += ["--params-file", f]
        return out

    steps = round(a.duration * RATE_HZ)
    mode = "lockstep" if a.lockstep else "realtime"
    print(
        f"experiment: law={a.law} case={a.case} duration={a.duration:g} s mode={mode}\n"
        f"  run folder {run}\n  ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}"
    )
    procs: list[Proc] = []
    rcs: dict[str, int] = {}
    if a.in_process:
        return run_in_process(a, run, node_logs, common, case, user, steps, mode)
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
        if not wait_for_graph([logger, controller], timeout=GRAPH_TIMEOUT_S):
            return 1
        sim_extra = ["-p", f"mode:={mode}"]
        if a.lockstep:
            # Wait for the controller and the logger (both subscribe joint_states), so the
            # first record is logged too.
            sim_extra += ["-p", f"lockstep_steps:={steps}", "-p", "lockstep_min_subscribers:=2"]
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

        # The logger ends the run: with duration:=D it writes the steps with time_s < D
        # and exits by itself (summary.json: interrupted false); then the others stop.
        # In lock-step the simulator may finish first (lockstep_steps).
        early = [controller] if a.lockstep else [controller, sim]
        if not watch_run(a, run, logger, early):
            return 1
    except KeyboardInterrupt:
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
    return finish(a, run, node_logs, mode)


def run_in_process(
    a: argparse.Namespace,
    run: Path,
    node_logs: Path,
    common: list[str],
    case: list[str],
    user: list[str],
    steps: int,
    mode: str,
) -> int:
    """The same run with the three nodes on one executor (``crane_control.bringup``).

    Every params file goes to the one process; their ``crane_sim:`` / ``crane_controller:``
    sections apply to their node only, and the command-line overrides name their node.
    """
    files = [*common, str(PARAMS / "table1.yaml"), *case, *user]
    argv = [sys.executable, "-m", "crane_control.bringup", "--ros-args"]
    for f in files:
        argv += ["--params-file", f]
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
    proc = Proc("bringup", argv, node_logs / "bringup.log")
    rc: int | None = None
    try:
        if not watch_run(a, run, proc, []):
            return 1
    except KeyboardInterrupt:
        print("\ninterrupted: stopping the nodes (the log stays complete)")
    finally:
        rc = proc.stop()
    if rc not in (0, -signal.SIGINT):
        print(f"error: the in-process bringup exited with status {rc}:")
        print((node_logs / "bringup.log").read_text(errors="replace")[-2000:])
        return 1
    return finish(a, run, node_logs, mode)


def watch_run(a: argparse.Namespace, run: Path, ender: Proc, others: list[Proc]) -> bool:
    """Print progress once a second until ``ender`` exits (the run is over). False, with
    the reason printed, when one of ``others`` exits first or the run takes too long."""
    t0 = time.monotonic()
    next_print = 1.0
    limit = (60.0 + 20.0 * a.duration) if a.lockstep else (a.duration + 30.0)
    while ender.alive():
        el = time.monotonic() - t0
        for p in others:
            if not p.alive():
                print(f"error: {p.name} exited early (status {p.p.returncode}):")
                print(p.tail())
                return False
        if el > limit:
            print(f"error: the run did not finish within {limit:.0f} s")
            return False
        if not a.quiet and el >= next_print:
            print(progress(run, el, a.duration), flush=True)
            next_print += 1.0
        time.sleep(0.05)
    return True


def finish(a: argparse.Namespace, run: Path, node_logs: Path, mode: str) -> int:
    """Move the node logs into the run folder, then write metrics.json and plot.png."""
    for f in node_logs.iterdir():
        f.rename(run / f"node-{f.name}")
    node_logs.rmdir()

    log = run / "log.csv"
    if not log.exists():
        print(f"error: no {log}")
        return 1
    from crane_control.report import load_log, plot_run, run_metrics, summary_lines, write_metrics

    df = load_log(log)
    if len(df) < 2:
        print(f"error: {log} has {len(df)} rows")
        return 1
    m = run_metrics(df)
    write_metrics(m, run / "metrics.json")
    plot_run(df, run / "plot.png", title=f"{a.law} — {a.case} ({mode})")
    print(f"\n{len(df)} control steps logged over {df['time_s'].iloc[-1]:.3f} s; metrics:")
    for line in summary_lines(m):
        print("  " + line)
    print(f"files: {', '.join(sorted(p.name for p in run.iterdir()))}\n  in {run}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
