"""The simulator node ``crane_sim``: the crane model of paper eqs. (1)-(3) at 1 kHz.

A thin wrapper around :class:`crane_sim.plant.Plant`: it turns ``force_command`` messages
into held commands, decides when to step, and publishes ``joint_states`` (and ``/clock`` in
lock-step mode) per the contract of ``crane_msgs_py``. Its parameters are the schema of
:mod:`crane_sim.settings`; what it reports on ``/diagnostics`` is
:class:`crane_sim.sim_diagnostics.SimDiagnostics`'.

Modes (parameter ``mode``, read-only; the details are in ``docs/sim.md``)
-------------------------------------------------------------------------
``realtime``
    Steps on the wall clock: sample ``n`` is due ``n * dt`` after the first step and is
    stamped ``n * dt`` after the system time of the first step. When run by
    :func:`crane_msgs_py.runtime.executor.run_nodes`, the executor loop waits for each deadline
    (:meth:`CraneSimNode.take_pacing`: one wake-up per step); spun by any other executor, a
    steady-clock timer makes the same decisions ``ticks_per_step`` times per step. The
    decisions are :class:`crane_sim.pacing.RealtimePacer`'s (a backlog is caught up as fast
    as the controller answers, each step with its own answer); the commands are taken at
    each step (:class:`crane_msgs_py.runtime.executor.PolledSubscription`), so an answer wakes no
    thread of the simulator. A backlog over ``max_catch_up`` seconds is skipped (one
    overrun; the stamps jump by the skipped time).
``lockstep``
    Publishes ``/clock`` and state ``k`` stamped ``1 s + k * dt``
    (:data:`crane_msgs_py.topics.LOCKSTEP_T0_NS`: not 0, which receivers drop as an unset
    header), waits for the next ``force_command`` (the answer to state ``k``), steps with it
    and publishes state ``k + 1``. It starts once ``lockstep_min_subscribers`` joint_states
    subscribers and a force_command publisher are matched (plus a short settling time), runs
    as fast as the controller answers, and after ``lockstep_steps`` steps (0 = no limit) sets
    :attr:`CraneSimNode.finished` so the process exits.

With ``start_paused`` (either mode) the plant sends nothing until ``~/start`` is called:
``scripts/experiment`` starts the three processes at once and releases the plant once the
logger reports its reader matched to the controller's records (docs/sim.md).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from crane_msgs_py.cdr import float64_value
from crane_msgs_py.convert import nanoseconds_to_stamp
from crane_msgs_py.joint_state_cdr import JointStateBytes
from crane_msgs_py.qos import CLOCK_QOS, CONTROL_QOS, DIAGNOSTICS_QOS, PLANT_COMMAND_QOS
from crane_msgs_py.runtime.chores import Chores
from crane_msgs_py.runtime.executor import PolledSubscription, StartupError, main_for
from crane_msgs_py.runtime.params import LiveParameters
from crane_msgs_py.runtime.realtime import ProcessScheduling
from crane_msgs_py.topics import (
    CLOCK,
    DIAGNOSTICS,
    FORCE_COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
    LOCKSTEP_T0_NS,
)
from crane_sim.pacing import (
    CATCH_UP_STEPS_PER_TICK,
    EVENT_LATENCY_S,
    AnswerTiming,
    RealtimePacer,
    SampleClock,
    SettleGate,
)
from crane_sim.plant import Plant
from crane_sim.settings import NODE_NAME, SCHEMA, validate_settings
from crane_sim.sim_diagnostics import LockstepView, SimDiagnostics

START_POLL_NS = 10_000_000
"""Realtime with ``start_min_subscribers``: how often the subscribers are counted before
the first sample [ns]."""

LOCKSTEP_POLL_S = 0.01
"""How often lock-step mode checks for matched peers before its first state [s]."""

LOCKSTEP_SETTLE_S = 0.25
"""Lock-step waits this long after both peers matched before publishing state 0 [s]: our
side matching the controller's force publisher does not prove the controller's side has
matched us yet, and a force sent before that would be lost (and the loop would stall)."""

DIAGNOSTICS_PERIOD_S = 1.0
"""Period of /diagnostics [s]."""

FINAL_ACK_TIMEOUT_S = 0.1
"""How long on_shutdown waits for subscribers to acknowledge the final sample [s]."""


def _force_of(buf: bytes) -> float:
    """The force of a serialised force_command; NaN for bytes that are not a Float64 (then
    held like a non-finite force, with its warning)."""
    try:
        return float64_value(buf)
    except ValueError:
        return math.nan


class CraneSimNode(Node):
    """The simulated crane plant (node name ``crane_sim``).

    Publishes ``joint_states`` (one sample per step), ``/diagnostics`` (~1 Hz) and, in
    lock-step mode, ``/clock``; subscribes ``force_command``; serves ``~/reset`` and
    ``~/kick`` (std_srvs/Trigger). Every physical constant, the initial state, the
    disturbance and the timing are parameters (see ``docs/sim.md``).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.finished = False
        self._values: dict[str, object] = {}
        self._plant: Plant | None = None
        self.params = LiveParameters(self, self._validate, self._apply)
        self._declare_parameters()

        v = self._values
        self._mode = str(v["mode"])
        self._rate = float(v["rate"])
        try:
            self._plant = Plant.from_settings(v)
        except ValueError as e:
            raise StartupError(str(e)) from e

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._system = Clock(clock_type=ClockType.SYSTEM_TIME)
        # the sample's bytes laid out once, not an rclpy message per step (9 -> 1 us)
        self._writer = JointStateBytes(JOINT_NAMES)
        self._js_pub = self.create_publisher(JointState, JOINT_STATES, CONTROL_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._lockstep = self._mode == "lockstep"
        # Lock-step steps on each answer: a callback. Realtime needs the command only at
        # its next step: taken there with its reception time, no wake-up per answer.
        self._force_sub = self._force_poll = None
        if self._lockstep:
            self._force_sub = self.create_subscription(
                Float64, FORCE_COMMAND, self._on_force, CONTROL_QOS, raw=True
            )
        else:  # as bytes, read with the contract's Float64 reader (no message object)
            self._force_poll = PolledSubscription(
                self, Float64, FORCE_COMMAND, PLANT_COMMAND_QOS, raw=True
            )
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(Trigger, "~/kick", self._on_kick)
        self._released = not v["start_paused"]  # ~/start releases a paused plant
        self.create_service(Trigger, "~/start", self._on_start)
        self.start_gate: Callable[[], bool] | None = None
        """Set by a process that composes the plant with other nodes: the plant starts only
        once it returns True, besides its own start rules (the in-process bringup: once the
        logger has its parameter snapshot, so that start-up work is not done between steps)."""

        # stamps (both modes) and deadlines (realtime; its time base is set by the first tick)
        self._samples = SampleClock(
            self._rate,
            self._catch_up_steps(float(v["max_catch_up"])),
            CATCH_UP_STEPS_PER_TICK,
        )
        self._published = 0
        self._last_stamp_s = 0.0
        self.timing = AnswerTiming()
        self._pacer = RealtimePacer(
            self._samples,
            self.timing,
            self._step,
            take_answers=None if self._lockstep else self._take_commands,
        )
        self.event_latency_ns = 0  # for run_nodes (set by take_pacing)

        self._lockstep_started = False
        self._match_gate = SettleGate(LOCKSTEP_SETTLE_S)
        self._last_publish_mono = time.monotonic()
        if self._lockstep:
            self._clock_pub = self.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
            self._clock_msg = ClockMsg()
            self._poll_timer = self.create_timer(
                LOCKSTEP_POLL_S, self._lockstep_poll, clock=self._steady
            )
        else:
            self._tick_timer = self.create_timer(
                1.0 / (self._rate * int(v["ticks_per_step"])), self._tick, clock=self._steady
            )
        self._diagnostics = SimDiagnostics(
            self._mode, self._rate, self._plant, self._samples, self.timing, time.monotonic()
        )
        self._was_timed_out: bool | None = None
        self.chores = Chores(self)  # run_nodes runs them between the steps
        self.chores.every(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        # every thread of the process: the samples and the answers pass through the
        # middleware's threads as well as this one
        self.scheduling = ProcessScheduling()
        self.scheduling.apply(int(v["realtime_priority"]), self.get_logger())
        self.get_logger().info(
            f"{self._mode} at {self._rate:g} Hz; m_p = {v['payload_mass']:g} kg, "
            f"l = {v['cable_length']:g} m; command_timeout = {v['command_timeout']:g} s"
        )

    # --- parameters -----------------------------------------------------------------------

    def _declare_parameters(self) -> None:
        self.params.declare_schema(SCHEMA)
        self.params.refuse_unknown_overrides()

    def _validate(self, proposed: dict[str, object]) -> str:
        return validate_settings(proposed, self._values)

    def _apply(self, accepted: dict[str, object]) -> None:
        self._values.update(accepted)
        plant = self._plant
        if plant is None:  # still declaring
            return
        plant.apply_settings(accepted, self._values)
        if "max_catch_up" in accepted:
            self._samples.max_catch_up_steps = self._catch_up_steps(
                float(accepted["max_catch_up"])
            )
        for k, val in accepted.items():
            self.get_logger().info(f"parameter {k} = {val!r}")

    def _catch_up_steps(self, seconds: float) -> int:
        return max(1, round(seconds * self._rate))

    # --- publishing -----------------------------------------------------------------------

    def _publish_sample(self, effort: float, late_ns: int | None = None) -> None:
        """Publish the plant's current state as the next sample (and /clock in lock-step);
        ``late_ns``: how late after its deadline the step began (realtime)."""
        stamp_ns = self._samples.take()
        self._last_stamp_s = stamp_ns * 1e-9
        if self._lockstep:
            nanoseconds_to_stamp(stamp_ns, self._clock_msg.clock)
            self._clock_pub.publish(self._clock_msg)
        s = self._plant.state
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        msg = self._writer.write(
            sec, nanosec, (s.x, s.theta), (s.x_dot, s.theta_dot), (effort, 0.0)
        )
        sent = time.monotonic_ns()  # before publish: an answer arriving during it is older
        self._js_pub.publish(msg)
        self.timing.published(sent, late_ns)
        self._published += 1

    # --- realtime -------------------------------------------------------------------------

    def take_pacing(self) -> Callable[[int], int] | None:
        """Called by :func:`crane_msgs_py.runtime.executor.run_nodes` before it spins: in realtime
        mode the loop paces the steps (one wake-up per step instead of two per tick of the
        timer); the tick timer is then dropped. Lock-step is paced by the answers."""
        if self._lockstep:
            return None
        self._tick_timer.cancel()
        self.destroy_timer(self._tick_timer)
        self._tick_timer = None
        self.event_latency_ns = round(EVENT_LATENCY_S * 1e9)
        return self._pace

    def loop_settled(self) -> bool:
        """For run_nodes: the latest sample is answered (or none went out), so work that
        can wait may run until the next step without delaying an answer."""
        return not self.timing.pending

    def _may_start(self) -> bool:
        """Released (``start_paused``, ``~/start``) and let through by :attr:`start_gate`:
        the rules both modes share, before their own matching of the peers."""
        return self._released and (self.start_gate is None or self.start_gate())

    def _pace(self, now: int) -> int:
        clock = self._samples
        if not clock.started:
            # A sample sent before a reader has matched never reaches it: the logger whose
            # subscription matched late would miss the run's first records' plant samples.
            if not self._may_start():
                return now + START_POLL_NS
            wanted = int(self._values["start_min_subscribers"])
            if wanted and not self._match_gate.update(
                self._js_pub.get_subscription_count() >= wanted, now * 1e-9
            ):
                return now + START_POLL_NS
            clock.start(now, self._system.now().nanoseconds)
        return self._pacer(now)

    def _take_commands(self, now: int) -> None:
        take = self._force_poll.take
        got = take(now)
        while got is not None:
            self._command(_force_of(got[0]), got[1])
            got = take(now)

    def _step(self, late_ns: int) -> None:
        self._publish_sample(self._plant.advance(), late_ns)

    def _tick(self) -> None:
        """The tick timer (when no run_nodes loop paces the node, e.g. another executor
        spins it): the same pacing, decided ``ticks_per_step`` times per step."""
        self._pace(time.monotonic_ns())

    # --- lockstep -------------------------------------------------------------------------

    def _lockstep_poll(self) -> None:
        matched = (
            self._may_start()
            and self._js_pub.get_subscription_count()
            >= int(self._values["lockstep_min_subscribers"])
            and self._force_sub.get_publisher_count() >= 1
        )
        if not self._match_gate.update(matched, time.monotonic()):
            return
        self._poll_timer.cancel()
        self.destroy_timer(self._poll_timer)
        self._lockstep_started = True
        # Sim time starts at 1 s, not 0: receivers drop a zero stamp as an unset header.
        self._samples.t0_stamp_ns = LOCKSTEP_T0_NS
        self.get_logger().info("lockstep: peers matched, publishing state 0")
        self._lockstep_publish()

    def _lockstep_publish(self) -> None:
        self._publish_sample(self._plant.advance())
        self._last_publish_mono = time.monotonic()
        limit = int(self._values["lockstep_steps"])
        if limit and self._plant.steps_total >= limit:
            self.finished = True
            self.get_logger().info(f"lockstep: {limit} steps done")

    # --- callbacks ------------------------------------------------------------------------

    def _command(self, force: float, arrived_ns: int) -> None:
        """A force_command arrived at ``arrived_ns`` (monotonic): hold it from the next step."""
        self.timing.answered(arrived_ns)
        if not self._plant.command(force):
            self.get_logger().warning(
                f"ignored a non-finite force_command ({force!r}); holding "
                f"{self._plant.held_force:g} N",
                throttle_duration_sec=1.0,
            )

    def _on_force(self, buf: bytes) -> None:
        """Lock-step: the answer to the state just published; step with it (a non-finite
        or unreadable answer counts as the answer; the previous force is held)."""
        self._command(_force_of(buf), time.monotonic_ns())
        if self._lockstep_started and not self.finished:
            self._lockstep_publish()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        self._plant.reset()
        s = self._plant.initial
        response.success = True
        response.message = (
            f"reset to x = {s.x:g} m, x_dot = {s.x_dot:g} m/s, theta = {s.theta:g} rad, "
            f"theta_dot = {s.theta_dot:g} rad/s; plant time restarts at 0 s"
        )
        self.get_logger().info(response.message)
        return response

    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        """Releases a plant started with ``start_paused`` (idempotent: a caller whose
        response was lost may ask again). Its own start rules (the subscribers) still apply."""
        response.success = True
        if self._released:
            response.message = "not paused: the plant was released already"
        else:
            self._released = True
            response.message = "released: the plant starts"
            self.get_logger().info(response.message)
        return response

    def _on_kick(self, request: Trigger.Request, response: Trigger.Response):
        s = self._plant.kick()
        response.success = True
        response.message = (
            f"kicked: theta_dot += {self._plant.kick_size:g} rad/s, now {s.theta_dot:g} rad/s"
        )
        self.get_logger().info(response.message)
        return response

    # --- diagnostics ----------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        lockstep = None
        if self._lockstep:
            lockstep = LockstepView(
                self._lockstep_started,
                self.finished,
                now - self._last_publish_mono,
                self._last_stamp_s,
            )
        problems, pairs, timed_out = self._diagnostics.report(now, self._published, lockstep)
        if timed_out != self._was_timed_out:
            if timed_out:
                self.get_logger().warning("command timeout: applying 0 N")
            elif self._was_timed_out is not None:
                self.get_logger().info("force_command received: command timeout cleared")
            self._was_timed_out = timed_out

        status = DiagnosticStatus()
        status.name = f"{self.get_name()}: plant"
        status.hardware_id = "crane_sim"
        status.level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        status.message = "; ".join(problems) if problems else "running"
        pairs = [*pairs, *self.scheduling.diagnostics()]
        status.values = [KeyValue(key=k, value=val) for k, val in pairs]
        msg = DiagnosticArray()
        msg.header.stamp = self._system.now().to_msg()
        msg.status = [status]
        self._diag_pub.publish(msg)

    # --- shutdown -------------------------------------------------------------------------

    def destroy_node(self) -> None:
        if self._force_poll is not None:
            self._force_poll.destroy()  # the node no longer knows it
            self._force_poll = None
        super().destroy_node()

    def on_shutdown(self) -> None:
        """Apply 0 N and publish one final sample (the step with 0 N), if running."""
        started = self._lockstep_started if self._lockstep else self._samples.started
        if self._plant is None or not started:
            return
        timing = self.timing.summary()  # the paced samples, not the final one
        self._publish_sample(self._plant.stop())
        self._js_pub.wait_for_all_acked(Duration(seconds=FINAL_ACK_TIMEOUT_S))
        self.get_logger().info("stopped: applied 0 N, published the final state")
        # One machine-readable line for scripts/bench and scripts/soak.
        summary = {**timing, "steps": self._plant.steps_total}
        print("LOOP_TIMING " + json.dumps(summary), flush=True)


main = main_for(CraneSimNode)
"""Console script ``sim``: ``ros2 run crane_sim sim [--ros-args -p mode:=lockstep ...]``."""
