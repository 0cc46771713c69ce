"""The middleware floor: a minimal rclpy ping-pong at 1 kHz, run the way the suite runs.

Same message types, QoS, executor, spin loop and pacing as the suite, with no model, no
law and no logging: what rclpy costs by itself on this machine. ``scripts/bench`` runs it
and compares the suite to it.

- ``ping`` plays the plant: paced exactly like the simulator's realtime mode (the
  :func:`crane_msgs_py.runtime.executor.run_nodes` loop calls the simulator's
  :class:`crane_sim.pacing.RealtimePacer` on a :class:`crane_sim.pacing.SampleClock`),
  one ``JointState`` per step, its bytes written by the simulator's ``JointStateBytes``, on
  ``CONTROL_QOS``, the answers read on the simulator's ``PLANT_COMMAND_QOS``; it times the
  answers with the simulator's own
  :class:`crane_sim.pacing.AnswerTiming`, so the figures mean exactly what the suite's do.
- ``echo`` plays the controller: every ``JointState`` (taken as bytes and read by the
  controller's ``JointStateReader``, as the controller's is) is answered with one ``Float64``
  (its bytes, as the controller sends them; ping takes them as bytes, as the simulator does).
- Both run through :func:`crane_msgs_py.runtime.executor.run_nodes` (EventsExecutor, the suite's
  spin loop and signal handling). ``inprocess`` runs both nodes on one executor.

``ping`` prints ``FLOOR_START`` when both directions are matched and it starts
publishing, and, when stopped with SIGINT/SIGTERM (or after ``--duration`` seconds of
samples), one line ``FLOOR_TIMING {json}`` with the fields of the simulator's
``LOOP_TIMING`` line.

    python bench_floor.py echo &                       # one process each, as scripts/bench does
    python bench_floor.py ping --duration 60
    python bench_floor.py inprocess --duration 60      # both on one executor
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from crane_msgs_py import topics
from crane_msgs_py.cdr import float64_message
from crane_msgs_py.joint_state_cdr import JointStateBytes, JointStateReader
from crane_msgs_py.qos import CONTROL_QOS, PLANT_COMMAND_QOS
from crane_msgs_py.runtime.executor import PolledSubscription, run_nodes
from crane_sim import pacing
from crane_sim.settings import DEFAULT_TICKS_PER_STEP

SETTLE_S = 0.25
"""After both directions matched, wait this long before the first sample (as lock-step)."""


class Echo(Node):
    """Answers every JointState with one Float64, like a controller with an empty law."""

    def __init__(self) -> None:
        super().__init__("bench_echo")
        self.pub = self.create_publisher(Float64, topics.FORCE_COMMAND, CONTROL_QOS)
        self.reader = JointStateReader()
        self.create_subscription(
            JointState, topics.JOINT_STATES, self.on_state, CONTROL_QOS, raw=True
        )

    def on_state(self, buf: bytes) -> None:
        self.pub.publish(float64_message(self.reader.read(buf)[3][0]))


class Ping(Node):
    """A plant without a model: publishes on the simulator's schedule, times the answers."""

    def __init__(
        self,
        rate: float = 1000.0,
        ticks_per_step: int = DEFAULT_TICKS_PER_STEP,
        duration: float = 0.0,
    ) -> None:
        super().__init__("bench_ping")
        self.finished = False
        self._rate = rate
        self._ticks = ticks_per_step
        self._limit = round(duration * rate)  # samples; 0 = until stopped
        self._pub = self.create_publisher(JointState, topics.JOINT_STATES, CONTROL_QOS)
        self._sub = PolledSubscription(
            self, Float64, topics.FORCE_COMMAND, PLANT_COMMAND_QOS, raw=True
        )
        self._writer = JointStateBytes(topics.JOINT_NAMES)
        self._clock = pacing.SampleClock(rate, round(0.25 * rate), pacing.CATCH_UP_STEPS_PER_TICK)
        self.timing = pacing.AnswerTiming()
        self._pacer = pacing.RealtimePacer(
            self._clock, self.timing, self._step, take_answers=self._take_answers
        )
        self.event_latency_ns = 0  # for run_nodes (set by take_pacing)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._match_gate = pacing.SettleGate(SETTLE_S)
        self._poll = self.create_timer(0.01, self._wait_for_peer, clock=self._steady)
        self._tick_timer = None
        self._started = False
        self._paced_by_loop = False

    def _wait_for_peer(self) -> None:
        matched = self._pub.get_subscription_count() >= 1 and self._sub.get_publisher_count() >= 1
        if not self._match_gate.update(matched, time.monotonic()):
            return
        self._poll.cancel()
        self.destroy_timer(self._poll)
        print("FLOOR_START", flush=True)
        self._started = True
        if self._paced_by_loop:
            return
        self._tick_timer = self.create_timer(
            1.0 / (self._rate * self._ticks), self._tick, clock=self._steady
        )

    # The simulator's pacing (sim_node.CraneSimNode.take_pacing, _pace, _tick), with a
    # sample counter where the simulator steps its model.

    def take_pacing(self):
        self._paced_by_loop = True
        self.event_latency_ns = round(pacing.EVENT_LATENCY_S * 1e9)
        return self._pace

    def _pace(self, now: int) -> int | None:
        if not self._started:
            return None
        clock = self._clock
        if not clock.started:
            clock.start(now, time.time_ns())
        nxt = self._pacer(now)
        if self._limit and self.timing.samples >= self._limit:
            self.finished = True
        return nxt

    def _step(self, late_ns: int) -> None:
        clock = self._clock
        stamp = clock.take()
        sec, nanosec = divmod(stamp, 1_000_000_000)
        msg = self._writer.write(sec, nanosec, (float(clock.n), 0.0), (0.0, 0.0), (0.0, 0.0))
        sent = time.monotonic_ns()
        self._pub.publish(msg)
        self.timing.published(sent, late_ns)

    def _take_answers(self, now: int) -> None:
        got = self._sub.take(now)
        while got is not None:
            self.timing.answered(got[1])
            got = self._sub.take(now)

    def _tick(self) -> None:
        self._pace(time.monotonic_ns())

    def on_shutdown(self) -> None:
        print("FLOOR_TIMING " + json.dumps(self.timing.summary()), flush=True)

    def destroy_node(self) -> None:
        self._sub.destroy()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("role", choices=("ping", "echo", "inprocess"))
    p.add_argument("--duration", type=float, default=0.0, help="[s] of samples; 0: until stopped")
    p.add_argument("--rate", type=float, default=1000.0, help="[Hz] (1000)")
    a, ros_args = p.parse_known_args(argv)

    def ping() -> Ping:
        return Ping(a.rate, DEFAULT_TICKS_PER_STEP, a.duration)

    factories = {"ping": [ping], "echo": [Echo], "inprocess": [Echo, ping]}[a.role]
    return run_nodes(factories, [sys.argv[0], *ros_args])


if __name__ == "__main__":
    sys.exit(main())
