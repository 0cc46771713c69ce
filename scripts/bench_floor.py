"""The middleware floor: a minimal two-process rclpy ping-pong at 1 kHz.

Same message types, QoS and executor as the suite (JointState out, Float64 back,
reliable/keep-last-10, EventsExecutor), with no model, no law and no logging: what rclpy
costs by itself on this machine. ``scripts/bench`` runs it and compares the suite to it.

    python bench_floor.py ping --duration 60 --json out.json   # starts the echo itself
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections import deque

import rclpy
import rclpy.task
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from crane_msgs_py import topics
from crane_msgs_py.convert import JointStateWriter
from crane_msgs_py.qos import CONTROL_QOS
from crane_msgs_py.runtime import make_executor


def cpu_seconds(pid: int) -> float:
    """user + system CPU time of a process [s] from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Echo(Node):
    """Answers every JointState with one Float64, like a controller with an empty law."""

    def __init__(self) -> None:
        super().__init__("bench_echo")
        self.pub = self.create_publisher(Float64, topics.FORCE_COMMAND, CONTROL_QOS)
        self.msg = Float64()
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_state, CONTROL_QOS)

    def on_state(self, m: JointState) -> None:
        self.msg.data = m.position[0]
        self.pub.publish(self.msg)


class Ping(Node):
    """Publishes JointState on a 1 kHz wall-clock schedule and times each answer."""

    def __init__(self, period_s: float, n: int) -> None:
        super().__init__("bench_ping")
        self.pub = self.create_publisher(JointState, topics.JOINT_STATES, CONTROL_QOS)
        self.create_subscription(Float64, topics.FORCE_COMMAND, self.on_force, CONTROL_QOS)
        self.w = JointStateWriter()
        self.period_ns = round(period_s * 1e9)
        self.n = n
        self.k = 0
        self.sent: deque[int] = deque()
        self.rtt_ns: list[int] = []
        self.missed = 0
        self.start_ns = 0
        self.timer = self.create_timer(
            period_s / int(os.environ.get("BENCH_TIMER_DIV", "4")), self.tick
        )
        self.finished = False

    def tick(self) -> None:
        now = time.monotonic_ns()
        if self.start_ns == 0:
            if self.count_subscribers(topics.JOINT_STATES) == 0:
                return
            self.start_ns = now + 200_000_000  # let discovery settle
        if self.k >= self.n:
            self.finished = True
            return
        if now < self.start_ns + self.k * self.period_ns:
            return
        if self.sent:  # the previous sample is still unanswered at the next period
            self.missed += 1
        self.sent.append(now)
        self.pub.publish(self.w.write(now, float(self.k), 0.0, 0.0, 0.0, 0.0))
        self.k += 1

    def on_force(self, _m: Float64) -> None:
        if self.sent:
            self.rtt_ns.append(time.monotonic_ns() - self.sent.popleft())


def percentile(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, round(q / 100 * (len(s) - 1)))]


def run_ping(duration: float, executor: str) -> dict[str, float]:
    echo = subprocess.Popen(
        [sys.executable, __file__, "echo", "--executor", executor], start_new_session=True
    )
    try:
        rclpy.init()
        node = Ping(1e-3, round(duration * 1000))
        ex = make_executor(executor)
        ex.add_node(node)
        c0_self, c0_echo = cpu_seconds(os.getpid()), cpu_seconds(echo.pid)
        t0 = time.monotonic()
        deadline = t0 + duration + 30.0
        mode = os.environ.get("BENCH_SPIN", "once")
        fut = rclpy.task.Future()
        while not node.finished and time.monotonic() < deadline:
            if mode == "once":
                ex.spin_once(timeout_sec=0.01)
            else:
                ex.spin_until_future_complete(fut, timeout_sec=0.1)
        t1 = time.monotonic()
        cpu_ping = (cpu_seconds(os.getpid()) - c0_self) / (t1 - t0) * 100
        cpu_echo = (cpu_seconds(echo.pid) - c0_echo) / (t1 - t0) * 100
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        rtt_us = [r / 1000 for r in node.rtt_ns]
        res = {
            "samples": node.k,
            "answered": len(rtt_us),
            "rtt_p50_us": percentile(rtt_us, 50),
            "rtt_p99_us": percentile(rtt_us, 99),
            "missed_pct": 100.0 * node.missed / max(1, node.k),
            "cpu_pct_ping": cpu_ping,
            "cpu_pct_echo": cpu_echo,
        }
        node.destroy_node()
        rclpy.try_shutdown()
        return res
    finally:
        echo.terminate()
        try:
            echo.wait(5)
        except subprocess.TimeoutExpired:
            echo.kill()


def run_echo(executor: str) -> None:
    import signal

    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    node = Echo()
    ex = make_executor(executor)
    ex.add_node(node)
    mode = os.environ.get("BENCH_SPIN", "once")
    fut = rclpy.task.Future()
    while not stop:
        if mode == "once":
            ex.spin_once(timeout_sec=0.05)
        else:
            ex.spin_until_future_complete(fut, timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("role", choices=("ping", "echo"))
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--executor", default="events")
    p.add_argument("--json", type=str)
    a = p.parse_args()
    if a.role == "echo":
        run_echo(a.executor)
        return 0
    res = run_ping(a.duration, a.executor)
    print(json.dumps(res, indent=2))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
