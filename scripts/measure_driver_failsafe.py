"""How fast does the driver end in zero force? Prints the figures (the goal: 0 N applied
< 25 ms after the controller is killed mid-move; docs/driver.md).

Started by ``scripts/measure_driver_failsafe`` (which sets up and fixes the ROS
environment). Runs ``fake_testbed`` and ``driver`` with their default timeouts (driver:
command_timeout 20 ms, after which it sends 0 N, and device_timeout 50 ms), a force
publisher that answers every joint_states sample like a controller (``--controller
apdsmc``: the real controller is the one killed), arms, lets the trolley move, then injects
one fault per trial and reads, from the board's record, when the board received the first
zero command and when it applied 0 N:

* ``kill -9 controller``  the controller process dies mid-move (the goal's figure);
* ``nan command``         the controller publishes NaN;
* ``estop service``       ``~/emergency_stop``;
* ``board silent``        the board stops sending frames (device watchdog);
* ``estop button``        the board's button (the board itself cuts the force).

Latency is measured from the host monotonic time just before the fault is injected.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from crane_control.tools.checkout import INSTALL
from crane_control.tools.failsafe import (
    FAULTS,
    PROBE_GAP_S,
    fault_list,
    print_report,
    read_pauses,
)
from crane_control.tools.failsafe_rig import Board, Operator, wait
from crane_msgs_py.runtime.childproc import die_with_parent
from crane_msgs_py.runtime.domain import hold_domain_or_exit


def exe(package: str, name: str) -> Path:
    return INSTALL / package / "lib" / package / name


def controller_available() -> bool:
    import importlib.util

    return (
        exe("crane_control", "apdsmc").exists()
        and importlib.util.find_spec("crane_control.controller_node") is not None
    )


# --- a stand-in controller: one constant force per joint_states sample ----------------------


def run_publisher(force: float) -> int:
    """Answers every joint_states sample with +-``force`` [N], reversing at x = 0.2 m and
    0.8 m, so the trolley is always moving."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from crane_msgs_py.qos import CONTROL_QOS
    from crane_msgs_py.runtime.executor import run_nodes
    from crane_msgs_py.topics import FORCE_COMMAND, JOINT_STATES

    class Publisher(Node):
        def __init__(self) -> None:
            super().__init__("failsafe_force_publisher")
            self.pub = self.create_publisher(Float64, FORCE_COMMAND, CONTROL_QOS)
            self.msg = Float64(data=force)
            self.create_subscription(JointState, JOINT_STATES, self.answer, CONTROL_QOS)

        def answer(self, js: JointState) -> None:
            x = js.position[0]
            if x > 0.8:
                self.msg.data = -abs(force)
            elif x < 0.2:
                self.msg.data = abs(force)
            self.pub.publish(self.msg)

    return run_nodes([Publisher], sys.argv[:1])


# --- a probe of the machine's own pauses ---------------------------------------------------


def run_probe(path: str, priority: int, cpu: int) -> int:
    """Sleeps 1 ms at a time on ``cpu`` (under SCHED_FIFO when allowed) and appends every
    longer gap as ``start end`` (monotonic seconds) to ``path``. A FIFO thread that wakes
    late was not kept waiting by other threads, so what it records are the pauses of that
    virtual CPU itself, when the host ran something else: no thread on it ran then. One
    probe per CPU, because the host pauses each virtual CPU on its own."""
    from crane_msgs_py.runtime.realtime import request_fifo

    os.sched_setaffinity(0, {cpu})
    request_fifo(priority)
    stop = False

    def _stop(signum, frame):
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    with open(path, "w", buffering=1) as f:
        t = time.monotonic()
        while not stop:
            time.sleep(0.001)
            u = time.monotonic()
            if u - t > PROBE_GAP_S:
                f.write(f"{t:.6f} {u:.6f}\n")
            t = u
    return 0


def start_controller(kind: str, k: int, tmp: Path) -> subprocess.Popen:
    if kind == "apdsmc":  # alternate targets, so every trial starts a move
        argv = [
            str(exe("crane_control", "apdsmc")),
            "--ros-args",
            "-p",
            f"target_position:={0.6 if k % 2 else 0.0}",
        ]
    else:
        argv = [sys.executable, __file__, "--as-publisher", "10.0"]
    log = open(tmp / f"controller-{k}.log", "wb")
    return subprocess.Popen(
        argv,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=die_with_parent,
    )


INJECT_PRIORITY = 60
"""SCHED_FIFO priority of this script's thread while it stamps and injects a fault: above
the driver and the board (50), so they cannot delay the injection after its stamp."""


@contextlib.contextmanager
def injecting():
    """Stamp and inject without being preempted: a normal-priority thread could be kept
    from the ``kill`` for milliseconds after taking the time by the very real-time
    processes under test, which would count against them. Normal scheduling again after."""
    from crane_msgs_py.runtime.realtime import request_fifo

    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    request_fifo(INJECT_PRIORITY)  # refused: as before, at normal priority
    try:
        yield
    finally:
        os.sched_setscheduler(0, policy, param)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="scripts/measure_driver_failsafe", description=__doc__)
    p.add_argument("--trials", type=int, default=8, help="trials per fault (8)")
    p.add_argument(
        "--controller",
        choices=("publisher", "apdsmc"),
        default="publisher",
        help="what is killed: a force publisher answering every sample (default), or the "
        "real apdsmc controller; the other faults always use the publisher",
    )
    p.add_argument(
        "--realtime-priority",
        type=int,
        default=50,
        help="SCHED_FIFO priority for the driver's device thread (its realtime_priority "
        "parameter, default 50) and the emulated board's loop, as firmware runs "
        "undisturbed (50; 0: normal scheduling)",
    )
    p.add_argument(
        "--faults",
        default=",".join(FAULTS),
        type=fault_list,
        help=f"which faults, comma-separated (default all: {','.join(FAULTS)})",
    )
    p.add_argument("--json", type=Path, help="write the figures here")
    p.add_argument("--as-publisher", type=float, help=argparse.SUPPRESS)
    p.add_argument("--as-probe", nargs=3, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.as_publisher is not None:
        return run_publisher(a.as_publisher)
    if a.as_probe is not None:
        return run_probe(a.as_probe[0], int(a.as_probe[1]), int(a.as_probe[2]))
    hold_domain_or_exit("scripts/measure_driver_failsafe")
    kind = a.controller
    if kind == "apdsmc" and not controller_available():
        sys.exit("error: apdsmc is not installed (crane_control.controller_node missing)")

    tmp = Path(tempfile.mkdtemp(prefix="failsafe-"))
    print(
        f"measure_driver_failsafe: killed controller={kind}, {a.trials} trials per fault, "
        f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}, logs in {tmp}"
    )
    t_start = time.monotonic()
    cpus = sorted(os.sched_getaffinity(0))
    probe_files = [tmp / f"pauses-cpu{c}.txt" for c in cpus]
    probes = [
        subprocess.Popen(
            [sys.executable, __file__, "--as-probe", str(f), "90", str(c)],
            start_new_session=True,
            preexec_fn=die_with_parent,
        )
        for c, f in zip(cpus, probe_files, strict=True)
    ]
    board = Board(tmp, a.realtime_priority, str(exe("crane_sim", "fake_testbed")))
    dlog = open(tmp / "driver.log", "wb")
    driver = subprocess.Popen(
        [
            str(exe("crane_control", "driver")),
            "--ros-args",
            "-p",
            "transport:=udp",
            "-p",
            "autostart:=true",  # configured (inactive) at start; the operator activates
            "-p",
            f"realtime_priority:={a.realtime_priority}",
            "-p",
            f"udp_port:={board.info['udp_port']}",
        ],
        stdout=dlog,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=die_with_parent,
    )
    op = Operator()

    def dlog_text() -> str:
        dlog.flush()
        return (tmp / "driver.log").read_text(errors="replace")

    faults = tuple(FAULTS[k] for k in a.faults.split(","))
    results: dict[str, list[tuple[float, float, float]]] = {f: [] for f in faults}
    kill_walls: list[float] = []  # wall-clock time of each measured kill
    failures: dict[str, int] = {f: 0 for f in faults}
    early: dict[str, int] = {f: 0 for f in faults}
    k = 0
    try:
        ctl: subprocess.Popen | None = None
        for fault in faults:
            attempts = 0
            while len(results[fault]) < a.trials and attempts < 3 * a.trials:
                attempts += 1
                k += 1
                kill = fault == "kill -9 controller"
                if ctl is not None and kill and kind == "apdsmc":
                    os.killpg(ctl.pid, signal.SIGKILL)
                    ctl.wait()
                    ctl = None
                if ctl is None or ctl.poll() is not None:
                    ctl = start_controller(kind if kill else "publisher", k, tmp)
                op.call("disarm")  # a killed controller's gap would latch only later
                op.call("reset")
                ok = wait(lambda: op.arm()[0], 20.0)
                moving = ok and wait(
                    lambda: abs(board.control("status")["applied_force"]) > 1.0, 5
                )
                if not moving:
                    failures[fault] += 1
                    print(f"  {fault}: could not arm and move ({op.arm()[1]})")
                    # A fresh controller for the next attempt: once, a new process matched
                    # joint_states but never received a sample (its executor kept waiting).
                    os.killpg(ctl.pid, signal.SIGKILL)
                    ctl.wait()
                    ctl = None
                    continue
                time.sleep(0.3)  # mid-move
                st = board.control("status")
                if not st["armed"] or st["applied_force"] == 0.0:
                    # The 20 ms command watchdog cut the force (or latched) before the
                    # fault: the controller missed its deadline (a loaded machine). Counted,
                    # not measured.
                    early[fault] += 1
                    continue
                start = board.mark()
                with injecting():
                    t0_wall, t0 = time.time(), time.monotonic()
                    if kill:
                        os.killpg(ctl.pid, signal.SIGKILL)
                    elif fault == "nan command":
                        op.publish_nan()
                    elif fault == "estop service":
                        op.call("emergency_stop")
                    elif fault == "board silent":
                        board.control("silence 0.3")
                    elif fault == "estop button":
                        board.control("estop 1")
                z = board.zero_after(t0, start)
                if fault == "estop button":
                    board.control("estop 0")
                if kill:
                    ctl.wait()
                    ctl = None
                time.sleep(0.35)  # the board's silence ends, the stream is fresh again
                if z is None:
                    failures[fault] += 1
                    print(f"  {fault}: no zero force seen")
                    continue
                rx, applied = z
                results[fault].append((1e3 * (rx - t0), 1e3 * (applied - t0), t0))
                if kill:
                    kill_walls.append(t0_wall)
            print(f"  {fault}: {len(results[fault])} measured in {attempts} attempts")
        if ctl is not None:
            os.killpg(ctl.pid, signal.SIGKILL)
            ctl.wait()
    finally:
        op.close()
        for proc in (driver,):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
                proc.wait(10)
        board.stop()
        for probe in probes:
            probe.send_signal(signal.SIGTERM)
            probe.wait(5)
    report = print_report(
        faults,
        results,
        failures,
        early,
        kill_walls,
        [read_pauses(f) for f in probe_files],
        time.monotonic() - t_start,
        dlog_text(),
        board.record,
        a.realtime_priority,
        kind,
    )
    if a.json:
        a.json.write_text(json.dumps(report, indent=1) + "\n")
        print(f"\nfigures written to {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
