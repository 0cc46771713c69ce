"""How fast does the driver end in zero force? Prints the figures (issue 6: < 25 ms after
the controller is killed mid-move).

Started by ``scripts/measure_driver_failsafe`` (which sets up and fixes the ROS
environment). Runs ``fake_testbed`` and ``driver`` with their default timeouts (driver:
command_timeout 20 ms, after which it sends 0 N, and device_timeout 50 ms), a force
publisher that answers every joint_states sample like a controller (``--controller
apdsmc``: the real controller is the one killed), arms, lets the trolley move, then injects
one fault per trial and reads, from the board's record, when the board received the first
zero command and when it applied 0 N:

* ``kill -9 controller``  the controller process dies mid-move (the issue's figure);
* ``nan command``         the controller publishes NaN;
* ``estop service``       ``~/emergency_stop``;
* ``board silent``        the board stops sending frames (device watchdog);
* ``estop button``        the board's button (the board itself cuts the force).

Latency is measured from the host monotonic time just before the fault is injected.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import itertools
import json
import math
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from crane_msgs_py.childproc import die_with_parent
from crane_msgs_py.domain import hold_domain_or_exit

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
GOAL_MS = 25.0


def _record_layout() -> tuple[int, tuple[int, ...]]:
    from crane_sim.fake_testbed import RECORD_HEADER

    names = RECORD_HEADER.strip().split(",")
    cols = ("t_mono_s", "force_cmd_n", "cmd_rx_mono_s", "force_applied_n")
    return len(names), tuple(names.index(c) for c in cols)


RECORD_FIELDS, RECORD_COLUMNS = _record_layout()
"""Fields per row of the board's record, and where t, command, its arrival, force are."""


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
    from crane_msgs_py.runtime import run_nodes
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

PROBE_GAP_S = 0.003
"""A probe sleep of 1 ms that takes longer than this is recorded as a pause [s]."""


def run_probe(path: str, priority: int, cpu: int) -> int:
    """Sleeps 1 ms at a time on ``cpu`` (under SCHED_FIFO when allowed) and appends every
    longer gap as ``start end`` (monotonic seconds) to ``path``. A FIFO thread that wakes
    late was not kept waiting by other threads, so what it records are the pauses of that
    virtual CPU itself, when the host ran something else: no thread on it ran then. One
    probe per CPU, because the host pauses each virtual CPU on its own."""
    from crane_msgs_py.realtime import request_fifo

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


def paused_within(pauses: list[tuple[float, float]], a: float, b: float) -> float:
    """Seconds of [a, b] covered by the probe's pauses (each counted beyond 1 ms: the probe
    sleeps that long anyway)."""
    total = 0.0
    for s0, s1 in pauses:
        lo, hi = max(a, s0 + 0.001), min(b, s1)
        if hi > lo:
            total += hi - lo
    return total


def merge_pauses(lists: list[list[tuple[float, float]]]) -> list[tuple[float, float]]:
    """The union of the probes' pauses (any CPU paused), as sorted, disjoint intervals."""
    out: list[tuple[float, float]] = []
    for s0, s1 in sorted(p for ps in lists for p in ps):
        if out and s0 <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], s1))
        else:
            out.append((s0, s1))
    return out


def read_pauses(path: Path) -> list[tuple[float, float]]:
    try:
        rows = path.read_text().split("\n")
    except OSError:
        return []
    out = []
    for r in rows:
        f = r.split()
        if len(f) == 2:
            out.append((float(f[0]), float(f[1])))
    return out


# --- the measurement -----------------------------------------------------------------------


class Board:
    def __init__(self, tmp: Path, priority: int) -> None:
        self.info_file = tmp / "board.json"
        self.record = tmp / "board.csv"
        self.log = open(tmp / "board.log", "wb")
        self.proc = subprocess.Popen(
            [
                str(exe("crane_sim", "fake_testbed")),
                "--info-file",
                str(self.info_file),
                "--record",
                str(self.record),
                "--realtime-priority",
                str(priority),
            ],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=die_with_parent,
        )
        deadline = time.monotonic() + 15
        while not self.info_file.exists():
            if time.monotonic() > deadline or self.proc.poll() is not None:
                sys.exit("error: fake_testbed did not start")
            time.sleep(0.02)
        self.info = json.loads(self.info_file.read_text())
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(0.5)

    def control(self, text: str) -> dict:
        for _ in range(10):
            self.sock.sendto(text.encode(), ("127.0.0.1", self.info["control_port"]))
            try:
                return json.loads(self.sock.recv(65536))
            except TimeoutError:
                continue
        sys.exit(f"error: fake_testbed does not answer {text!r}")

    def mark(self) -> int:
        """The record's current end: :meth:`zero_after` reads only what is written after it."""
        return self.record.stat().st_size if self.record.exists() else 0

    def zero_after(self, t: float, start: int, timeout: float = 3.0) -> tuple[float, float] | None:
        """(arrival of the first zero command, start of the first 0 N period) after ``t``,
        reading the record from byte ``start`` on.

        It waits before reading and reads only the new tail: parsing the whole record
        (100k+ rows) every 50 ms loaded this 2-core machine exactly while the driver had
        to react, and so skewed the very latency it measures."""
        time.sleep(0.2)
        deadline = time.monotonic() + timeout
        rx = applied = None
        buf = ""
        with open(self.record) as f:
            f.seek(max(0, start - 1))
            if start and f.read(1) != "\n":
                f.readline()  # the mark fell inside a row: skip its rest
            while True:
                buf += f.read()
                *rows, buf = buf.split("\n")
                for line in rows:
                    r = line.split(",")
                    if len(r) != RECORD_FIELDS:
                        continue
                    try:
                        tm, cmd, cmd_rx, force = (float(r[i]) for i in RECORD_COLUMNS)
                    except ValueError:
                        continue
                    if tm < t:
                        continue
                    if rx is None and cmd == 0.0:
                        rx = cmd_rx
                    if applied is None and force == 0.0:
                        applied = tm
                    if rx is not None and applied is not None:
                        return rx, applied
                if time.monotonic() > deadline:
                    return None
                time.sleep(0.05)

    def stop(self) -> None:
        for sig in (signal.SIGINT, signal.SIGKILL):
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, sig)
                try:
                    self.proc.wait(3)
                except subprocess.TimeoutExpired:
                    continue
        self.log.close()


class Operator:
    """This script's own node: calls the driver's services."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from std_srvs.srv import Trigger

        from crane_msgs_py.runtime import BackgroundSpin

        rclpy.init(args=[])
        self.node = rclpy.create_node("failsafe_operator")
        self._Trigger = Trigger
        self.clients = {
            n: self.node.create_client(Trigger, f"/crane_driver/{n}")
            for n in ("arm", "disarm", "reset", "emergency_stop")
        }
        from std_msgs.msg import Float64

        from crane_msgs_py.qos import CONTROL_QOS

        self._nan = Float64(data=math.nan)
        self.nan_pub = self.node.create_publisher(Float64, "force_command", CONTROL_QOS)
        self.ex = EventsExecutor()
        self.ex.add_node(self.node)
        self._spin = BackgroundSpin(self.ex)

    def call(self, name: str) -> tuple[bool, str]:
        c = self.clients[name]
        if not c.wait_for_service(timeout_sec=10.0):
            sys.exit(f"error: /crane_driver/{name} not available")
        fut = c.call_async(self._Trigger.Request())
        deadline = time.monotonic() + 5.0
        while not fut.done() and time.monotonic() < deadline:
            time.sleep(0.005)
        if not fut.done():
            return False, "no answer"
        return fut.result().success, fut.result().message

    def publish_nan(self) -> None:
        self.nan_pub.publish(self._nan)

    def close(self) -> None:
        import rclpy

        self._spin.stop()
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def board_stalls(record: Path) -> tuple[int, float, float] | None:
    """(periods > 20 ms late, seconds recorded, longest gap [ms]) of the board's record."""
    try:
        with open(record) as f:
            t = [float(r["t_mono_s"]) for r in csv.DictReader(f) if r.get("t_mono_s")]
    except (OSError, ValueError):
        return None
    if len(t) < 2:
        return None
    gaps = [b - a for a, b in itertools.pairwise(t)]
    return sum(1 for g in gaps if g > 0.02), t[-1] - t[0], 1e3 * max(gaps)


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


FAULTS = {
    "kill": "kill -9 controller",
    "nan": "nan command",
    "estop-service": "estop service",
    "silent": "board silent",
    "estop-button": "estop button",
}


def _fault_list(text: str) -> str:
    bad = [k for k in text.split(",") if k not in FAULTS]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown fault(s) {bad}; choose from {list(FAULTS)}")
    return text


TRIP = re.compile(
    r"\[(\d+\.\d+)\] \[crane_driver(?:\.command_gap)?\]: (?:command gap|FAULT command_timeout):"
    r" no force_command \(([\d.]+) ms; command_timeout \d+ ms\)"
)
"""The driver's log line at the moment its command watchdog cuts the force to 0 N: a command
gap beginning, or (with ``command_grace`` 0) the fault latching at once. A latch at the end
of the grace (its reason names ``command_grace``) comes later and is not a trip here."""


def command_trips(log: str) -> list[tuple[float, float]]:
    """(wall-clock time [s], command age [ms]) of each command watchdog trip to 0 N in the
    log."""
    return [(float(t), float(age)) for t, age in TRIP.findall(log)]


def kill_parts(
    kills: list[float], applied_ms: list[float], log: str
) -> list[tuple[float, float, float]]:
    """Per killed-controller trial (wall time of the kill, 0 N applied [ms] after it): when
    the last command reached the driver, the command age at the trip, and the board's 0 N
    after the trip [ms] (from the driver log's trip lines, wall-clock stamped)."""
    trips = command_trips(log)
    out = []
    for t0, ap in zip(kills, applied_ms, strict=True):
        # The trip that ended this trial: the first one logged from just before the kill (a
        # controller already stalled trips early) to well after it.
        trip = next(((t, age) for t, age in trips if t0 - 0.05 <= t <= t0 + 1.0), None)
        if trip is None:
            out.append((math.nan, math.nan, math.nan))
            continue
        t, age = trip
        out.append((1e3 * (t - t0) - age, age, ap - 1e3 * (t - t0)))
    return out


INJECT_PRIORITY = 60
"""SCHED_FIFO priority of this script's thread while it stamps and injects a fault: above
the driver and the board (50), so they cannot delay the injection after its stamp."""


@contextlib.contextmanager
def injecting():
    """Stamp and inject without being preempted: a normal-priority thread could be kept
    from the ``kill`` for milliseconds after taking the time by the very real-time
    processes under test, which would count against them. Normal scheduling again after."""
    from crane_msgs_py.realtime import request_fifo

    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    request_fifo(INJECT_PRIORITY)  # refused: as before, at normal priority
    try:
        yield
    finally:
        os.sched_setscheduler(0, policy, param)


def _ms(v: float) -> float | None:
    """A figure for the JSON: rounded, or null where the log had none."""
    return round(v, 2) if math.isfinite(v) else None


def wait(pred, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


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
        type=_fault_list,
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
    board = Board(tmp, a.realtime_priority)
    dlog = open(tmp / "driver.log", "wb")
    driver = subprocess.Popen(
        [
            str(exe("crane_control", "driver")),
            "--ros-args",
            "-p",
            "transport:=udp",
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
                ok = wait(lambda: op.call("arm")[0], 20.0)
                moving = ok and wait(
                    lambda: abs(board.control("status")["applied_force"]) > 1.0, 5
                )
                if not moving:
                    failures[fault] += 1
                    print(f"  {fault}: could not arm and move ({op.call('arm')[1]})")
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
    per_cpu = [read_pauses(f) for f in probe_files]
    pauses = merge_pauses(per_cpu)

    print(
        "\nTime from the fault to the board receiving 0 N / applying 0 N [ms] "
        f"(driver defaults: command_timeout 20 ms, device_timeout 50 ms; goal < {GOAL_MS:g} ms "
        "for a killed controller):"
    )
    print(f"  {'fault':<20} {'n':>3}  {'rx median':>9} {'rx max':>7}  {'0 N median':>10} "
          f"{'0 N max':>8}  {'failed':>6}  {'tripped early':>13}")  # fmt: skip
    for fault in faults:
        r = results[fault]
        tail = f"{failures[fault]:>6}  {early[fault]:>13}"
        if not r:
            print(f"  {fault:<20} {0:>3}  {'-':>9} {'-':>7}  {'-':>10} {'-':>8}  {tail}")
            continue
        rx = [v[0] for v in r]
        ap = [v[1] for v in r]
        print(
            f"  {fault:<20} {len(r):>3}  {statistics.median(rx):9.1f} {max(rx):7.1f}  "
            f"{statistics.median(ap):10.1f} {max(ap):8.1f}  {tail}"
        )
    n_early = sum(early.values())
    if n_early:
        print(
            f"\n{n_early} trial(s) tripped the command watchdog before the fault was injected: "
            "the controller missed the 20 ms deadline (see the driver log); the driver sent 0 N "
            "meanwhile and stays armed unless the gap lasts command_grace more."
        )
    ages = sorted(age for _, age in command_trips(dlog_text()))
    if ages:
        print(
            f"\nThe driver cut the force for {len(ages)} command gaps (spurious ones included) at "
            f"a command age of {ages[len(ages) // 2]:.1f} ms median, "
            f"{ages[int(0.9 * len(ages))]:.1f} ms p90, {ages[-1]:.1f} ms max."
        )
    stalls = board_stalls(board.record)
    if stalls:
        n, span, worst = stalls
        print(
            f"\nThe emulated board's own 1 kHz loop stalled > 20 ms {n} times in {span:.0f} s "
            f"(longest {worst:.0f} ms): this machine's load. A stall starves a sample-driven "
            "controller, so it also trips the 20 ms command watchdog."
        )
    span = time.monotonic() - t_start
    long = [b - a for a, b in pauses]
    print(
        f"\nThe virtual CPUs themselves paused (a SCHED_FIFO probe per CPU sleeping 1 ms woke > "
        f"{1e3 * PROBE_GAP_S:g} ms late; per CPU "
        + ", ".join(f"{len(ps)}" for ps in per_cpu)
        + f" times in {span:.0f} s; either CPU: {len(long)}, "
        f"{sum(1 for g in long if g > 0.02)} of them > 20 ms, longest "
        f"{1e3 * max(long, default=0.0):.0f} ms): a thread on a paused CPU does not run."
    )
    kills = results["kill -9 controller"]
    report: dict[str, object] = {
        "goal_ms": GOAL_MS,
        "realtime_priority": a.realtime_priority,
        "controller": kind,
        "machine_pauses": {
            "per_cpu": [len(ps) for ps in per_cpu],
            "count": len(long),
            "over_20ms": sum(1 for g in long if g > 0.02),
            "longest_ms": 1e3 * max(long, default=0.0),
            "span_s": span,
        },
        "faults": {
            f: {
                "n": len(results[f]),
                "rx_ms": [round(v[0], 2) for v in results[f]],
                "zero_applied_ms": [round(v[1], 2) for v in results[f]],
                "failed": failures[f],
                "tripped_early": early[f],
            }
            for f in faults
        },
    }
    if kills:
        print("\nkilled controller, each trial: 0 N applied after [ms] (machine paused within):")
        rows = []
        for _, ap, t0 in kills:
            paused = 1e3 * paused_within(pauses, t0, t0 + ap / 1e3)
            rows.append((ap, paused))
        print("  " + ", ".join(f"{ap:.1f} ({pz:.0f})" if pz >= 0.5 else f"{ap:.1f}"
                                for ap, pz in rows))  # fmt: skip
        within = sum(1 for ap, _ in rows if ap < GOAL_MS)
        missed = [(ap, pz) for ap, pz in rows if ap >= GOAL_MS]
        clean = [ap for ap, pz in rows if pz < 0.5]
        print(
            f"\nkilled controller: 0 N applied within {GOAL_MS:g} ms in {within}/{len(rows)} "
            f"trials (median {statistics.median(ap for ap, _ in rows):.1f} ms, max "
            f"{max(ap for ap, _ in rows):.1f} ms)"
        )
        if clean:
            print(
                f"  in the {len(clean)} trials no CPU pause touched: "
                f"{sum(1 for v in clean if v < GOAL_MS)}/{len(clean)} within {GOAL_MS:g} ms, "
                f"max {max(clean):.1f} ms"
            )
        for ap, pz in missed:
            print(
                f"  missed: {ap:.1f} ms, with {pz:.1f} ms of machine pause inside it (a pause "
                "across the 20 ms deadline delays the trip to its end)"
            )
        parts = kill_parts(kill_walls, [ap for ap, _ in rows], dlog_text())
        if parts:
            print(
                "  where the time went, per trial [ms]: the controller's last command reached "
                "the driver at kill + a,\n  the driver tripped b = command age later "
                "(command_timeout 20 ms + its wake-up),\n  the board applied 0 N c after the trip "
                "was logged (a/b/c):"
            )
            print("  " + ", ".join(f"{a:+.1f}/{b:.1f}/{c:.1f}" for a, b, c in parts))
        report["kill"] = {
            "within_goal": within,
            "trials": len(rows),
            "median_ms": statistics.median(ap for ap, _ in rows),
            "max_ms": max(ap for ap, _ in rows),
            "paused_ms": [round(pz, 2) for _, pz in rows],
            "unpaused_trials": len(clean),
            "unpaused_within_goal": sum(1 for v in clean if v < GOAL_MS),
            "parts_ms": {
                "last_command_after_kill": [_ms(a) for a, _, _ in parts],
                "command_age_at_trip": [_ms(b) for _, b, _ in parts],
                "board_after_trip": [_ms(c) for _, _, c in parts],
            },
        }
    if a.json:
        a.json.write_text(json.dumps(report, indent=1) + "\n")
        print(f"\nfigures written to {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
