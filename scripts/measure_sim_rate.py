"""Measure the simulator's joint_states rate with an independent subscriber.

Starts the installed ``sim`` (realtime mode) as a child process, subscribes from this
process with an EventsExecutor, counts samples for ``--seconds`` (default 3 s) after the
first one arrived, and prints the achieved rate, the stamp spacing, the receive latency,
the sim's CPU share and its own /diagnostics report. Run it through ``scripts/measure_sim_rate``
(which sets up the localhost-only ROS environment and a private ROS_DOMAIN_ID).

Usage: scripts/measure_sim_rate [--seconds 3] [--runs 1] [-- extra sim --ros-args ...]
"""

from __future__ import annotations

import argparse
import itertools
import os
import signal
import subprocess
import sys
import time

from crane_control.tools.checkout import ROOT
from crane_control.tools.procstat import cpu_seconds
from crane_msgs_py.runtime.childproc import die_with_parent
from crane_msgs_py.runtime.domain import hold_domain_or_exit

SIM = ROOT / "install" / "crane_sim" / "lib" / "crane_sim" / "sim"


def _percentile(sorted_values: list[float], q: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def measure(seconds: float, sim_args: list[str]) -> float:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    from crane_msgs_py.qos import CONTROL_QOS, DIAGNOSTICS_QOS, LOGGING_QOS
    from crane_msgs_py.topics import DIAGNOSTICS, JOINT_STATES

    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        sys.exit("measure_sim_rate: run it through scripts/measure_sim_rate (localhost only)")
    argv = [str(SIM)] + (["--ros-args", *sim_args] if sim_args else [])
    log = open(os.devnull, "wb")
    proc = subprocess.Popen(
        argv,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=die_with_parent,
    )
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("measure_sim_rate", context=ctx)
    # Two independent subscribers: the controller's QoS (reliable, depth 10) and the
    # logger's (depth 1000, rides out a stall of this process); both are counted.
    stamps: dict[str, list[int]] = {"control": [], "logging": []}
    received: list[int] = []
    diag: dict[str, str] = {}
    counting = [False]

    def on_state(msg: JointState) -> None:
        if counting[0]:
            received.append(time.time_ns())
            stamps["logging"].append(
                msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            )

    def on_state_control(msg: JointState) -> None:
        if counting[0]:
            stamps["control"].append(
                msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            )

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.hardware_id == "crane_sim":
                diag.clear()
                diag.update({kv.key: kv.value for kv in st.values})
                diag["message"] = st.message

    node.create_subscription(JointState, JOINT_STATES, on_state, LOGGING_QOS)
    node.create_subscription(JointState, JOINT_STATES, on_state_control, CONTROL_QOS)
    node.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diag, DIAGNOSTICS_QOS)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    try:
        first = [False]

        def on_first(msg: JointState) -> None:
            first[0] = True

        sub = node.create_subscription(JointState, JOINT_STATES, on_first, CONTROL_QOS)
        deadline = time.monotonic() + 20.0
        while not first[0]:
            if time.monotonic() > deadline or proc.poll() is not None:
                sys.exit("measure_sim_rate: no joint_states from the sim within 20 s")
            ex.spin_once(timeout_sec=0.05)
        node.destroy_subscription(sub)
        counting[0] = True
        t0, cpu0 = time.monotonic(), cpu_seconds(proc.pid)
        while time.monotonic() - t0 < seconds:
            ex.spin_once(timeout_sec=0.05)
        window = time.monotonic() - t0
        cpu = (cpu_seconds(proc.pid) - cpu0) / window
        counting[0] = False
        # one more diagnostics report covering the measured window
        n_diag = diag.get("samples_published")
        deadline = time.monotonic() + 2.5
        while diag.get("samples_published") == n_diag and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()

    rate = len(stamps["logging"]) / window
    for name, qos in (("logging", "depth 1000"), ("control", "depth 10")):
        st = stamps[name]
        gaps = sorted((b - a) * 1e-6 for a, b in itertools.pairwise(st))
        print(
            f"joint_states, subscriber with {name.upper()}_QOS ({qos}): {len(st)} samples "
            f"in {window:.3f} s = {len(st) / window:.1f} Hz"
        )
        if gaps:
            span = (st[-1] - st[0]) * 1e-9
            print(
                f"  stamp spacing [ms]: median {_percentile(gaps, 0.5):.3f}, "
                f"min {gaps[0]:.3f}, max {gaps[-1]:.3f}; "
                f"{(len(st) - 1) / span:.1f} samples per second of stamps"
            )
    lat = sorted((r - s) * 1e-6 for r, s in zip(received, stamps["logging"], strict=True))
    if lat:
        print(
            f"  receive latency after stamp [ms]: median {_percentile(lat, 0.5):.3f}, "
            f"p99 {_percentile(lat, 0.99):.3f}, max {lat[-1]:.3f}"
        )
    print(f"  sim CPU: {100 * cpu:.0f} % of one core")
    if diag:
        keys = ("rate_achieved_hz", "overruns", "skipped_steps", "max_lateness_ms", "message")
        print("  sim /diagnostics: " + ", ".join(f"{k}={diag.get(k)}" for k in keys))
    return rate


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="measuring window [s]")
    ap.add_argument("--runs", type=int, default=1, help="how many times to measure")
    ap.add_argument("sim_args", nargs="*", help="extra --ros-args for the sim, after --")
    a = ap.parse_args()
    if not SIM.exists():
        sys.exit(f"measure_sim_rate: {SIM} is not installed (scripts/setup builds it)")
    hold_domain_or_exit("scripts/measure_sim_rate")
    rates = []
    for i in range(a.runs):
        if a.runs > 1:
            print(f"run {i + 1}/{a.runs}")
        rates.append(measure(a.seconds, a.sim_args))
    if a.runs > 1:
        print("rates [Hz]: " + ", ".join(f"{r:.1f}" for r in rates))
    return 0


if __name__ == "__main__":
    sys.exit(main())
