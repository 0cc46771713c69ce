"""The simulator node ``crane_sim``: the crane model of paper eqs. (1)-(3) at 1 kHz.

A thin wrapper around :class:`crane_sim.plant.Plant`: it turns ``force_command`` messages
into held commands, decides when to step, and publishes ``joint_states`` (and ``/clock`` in
lock-step mode) per the contract of ``crane_msgs_py``. See ``docs/sim.md``.

Modes (parameter ``mode``, read-only)
-------------------------------------
``realtime``
    Steps on the wall clock: sample ``n`` is due ``n * dt`` after the first step. Run by
    :func:`crane_msgs_py.runtime.run_nodes` (the executables, the in-process bringup), the
    executor loop itself waits for each deadline (:meth:`CraneSimNode.take_pacing`: one
    wake-up per step); spun by any other executor, a steady-clock timer ticking
    ``ticks_per_step`` times per step (default 2) makes the same decisions. The commands
    do not go through the executor: each step takes those that arrived
    (:class:`crane_msgs_py.runtime.PolledSubscription`, with the middleware's reception
    time for the round trip), so an answer wakes no thread of the simulator. Behind
    schedule (a late wake-up, a pause of the machine) the backlog is caught up as fast as
    the controller answers, each step with its own answer, and at twice real time when no
    answer comes (:class:`RealtimePacer`), so the average rate is the configured one. The
    stamp of sample ``n`` is the system time of the first step plus ``n * dt``, so stamps
    are exactly ``dt`` apart. When the
    loop falls more than ``max_catch_up`` seconds behind (a long pause of the machine), the
    backlog is not simulated: the plant freezes for the pause, one overrun is counted, and
    the stamps jump by the skipped time, so they keep tracking the wall clock.
``lockstep``
    Publishes ``/clock`` and state ``k`` stamped ``1 s + k * dt``
    (:data:`crane_msgs_py.topics.LOCKSTEP_T0_NS`: not 0, which receivers drop as an unset
    header), then waits for the
    next ``force_command`` (the answer to state ``k``), steps with it and publishes state
    ``k + 1``. It starts once ``lockstep_min_subscribers`` joint_states subscribers and a
    force_command publisher are matched (plus a short settling time), runs as fast as the
    controller answers, and after ``lockstep_steps`` steps (0 = no limit) sets
    :attr:`CraneSimNode.finished` so the process exits.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import fields

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from crane_msgs_py.convert import JointStateWriter, nanoseconds_to_stamp
from crane_msgs_py.params import (
    LiveParameters,
    float_descriptor,
    int_descriptor,
    string_descriptor,
)
from crane_msgs_py.qos import CLOCK_QOS, CONTROL_QOS, DIAGNOSTICS_QOS
from crane_msgs_py.runtime import PolledSubscription, StartupError, main_for
from crane_msgs_py.topics import (
    CLOCK,
    DIAGNOSTICS,
    FORCE_COMMAND,
    JOINT_STATES,
    LOCKSTEP_T0_NS,
)
from crane_sim.model import PARAM_RANGES, PARAM_UNITS, CraneParams, PayloadPulse, PlantState
from crane_sim.plant import (
    SETTINGS,
    AnswerTiming,
    Plant,
    SampleClock,
    Setting,
    SettleGate,
    validate_settings,
)

CATCH_UP_STEPS_PER_TICK = 4
"""Realtime: at most this many steps per pacing decision (a call of the loop's pacing or
one timer tick); the catch-up rule of :data:`CATCH_UP_WAIT_NS` spaces them."""

CATCH_UP_WAIT_NS = 500_000
"""Realtime catch-up [ns]: a sample whose deadline has passed while the previous sample
is still unanswered waits for that answer, but at most this long after the previous
sample could go. On time (deadlines 1 ms apart) this never delays a sample; behind
schedule (after a pause of the machine) the backlog is worked off at the round-trip rate
with every step using its own answer, and at 1 / CATCH_UP_WAIT (2x real time) when no
controller answers, never in one burst that would overflow depth-10 queues."""


class RealtimePacer:
    """When the realtime samples go out: on their deadlines, and behind schedule as fast as
    the answers allow (:data:`CATCH_UP_WAIT_NS`).

    ``pacer(now_ns)`` makes the steps that may go at ``now_ns`` (monotonic), at most
    :data:`CATCH_UP_STEPS_PER_TICK` per call, by calling ``step(late_ns)`` (which makes and
    publishes one step, calling ``timing.published``; ``late_ns`` is how long after its
    deadline it began), and returns the monotonic time [ns] at which to call it again.
    Call it again at once when an answer arrives behind schedule. A sample may go at
    ``max(deadline, t)``, ``t`` being when the previous sample was answered, or, while it is
    unanswered, when the previous one could go plus the wait: measured on that schedule,
    not on when the caller woke, so a late wake-up costs no rate (the schedule is never
    more than one wait behind the clock, so a long stall does not release a burst).
    Shared by the simulator and ``scripts/bench_floor.py``, so the floor is paced exactly
    like the suite.

    ``take_answers(now_ns)``, when given, is called first: it takes the commands that
    arrived since the last call (calling ``timing.answered`` with their arrival times).
    While a sample waits for its answer behind schedule, the pacer is then due again
    within :data:`CATCH_UP_POLL_NS`. After each call, :attr:`hold_ns` is the time to the
    next deadline when it returned that deadline, else 0.
    """

    def __init__(
        self,
        clock: SampleClock,
        timing: AnswerTiming,
        step: Callable[[int], None],
        wait_ns: int = CATCH_UP_WAIT_NS,
        burst: int = CATCH_UP_STEPS_PER_TICK,
        take_answers: Callable[[int], None] | None = None,
    ) -> None:
        self.clock = clock
        self.timing = timing
        self.step = step
        self.take_answers = take_answers
        self.wait_ns = wait_ns
        self.burst = burst
        self._could_go = 0  # [ns] when the previous sample could go
        self.hold_ns = 0

    def __call__(self, now: int) -> int:
        if self.take_answers is not None:
            self.take_answers(now)
        wake = self._decide(now)
        if not self.hold_ns and wake > now + CATCH_UP_POLL_NS:
            wake = now + CATCH_UP_POLL_NS  # waiting for an answer: look again soon
        return wake

    def _decide(self, now: int) -> int:
        clock, timing = self.clock, self.timing
        self.hold_ns = 0
        for _ in range(self.burst):
            if not clock.due(now):
                deadline = clock.deadline_ns()
                self.hold_ns = deadline - now
                return deadline
            deadline = clock.deadline_ns()
            if timing.pending:
                t = self._could_go + self.wait_ns
            else:
                t = timing.last_answer_ns
            t = t if t > deadline else deadline
            if now < t:
                return t
            self.step(now - deadline)
            # on the schedule, but never more than one wait behind: after a long stall
            # the backlog must not burst out unanswered (depth-10 queues)
            lag = now - self.wait_ns
            self._could_go = t if t > lag else lag
        return now  # more are due: again after one callback


CATCH_UP_POLL_NS = 100_000
"""Realtime, behind schedule: while a sample waits for its answer, the commands are
looked at this often [ns] (on time they are taken at each deadline)."""

EVENT_LATENCY_S = 0.01
"""Realtime under the run_nodes loop: how long the simulator's other events (services,
parameters, the diagnostics timer) may wait [s]; its commands do not go through the
executor (:class:`crane_msgs_py.runtime.PolledSubscription`)."""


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

_CRANE_DESCRIPTIONS = {
    "trolley_mass": "trolley mass m_x",
    "payload_mass": "payload mass m_p (Case 1: 2.05)",
    "cable_length": "cable length l (Case 2: 0.6)",
    "gravity": "gravitational acceleration g",
    "friction_coulomb": "Coulomb friction level f0rx of eq. (3)",
    "friction_epsilon": "velocity scale eps of the tanh in eq. (3)",
    "friction_k_rx": "quadratic friction coefficient k_rx of eq. (3)",
}


def _setting_descriptor(spec: Setting):
    """The ROS descriptor of one row of :data:`crane_sim.plant.SETTINGS`."""
    text = spec.description
    if spec.name.startswith("initial_"):
        text += "; used from the next reset"
    if isinstance(spec.default, str):
        return string_descriptor(text, spec.choices, read_only=spec.read_only)
    if isinstance(spec.default, int):
        return int_descriptor(text, spec.unit, int(spec.lo), int(spec.hi), spec.read_only)
    return float_descriptor(text, spec.unit, spec.lo, spec.hi, spec.read_only)


class CraneSimNode(Node):
    """The simulated crane plant (node name ``crane_sim``).

    Publishes ``joint_states`` (one sample per step), ``/diagnostics`` (~1 Hz) and, in
    lock-step mode, ``/clock``; subscribes ``force_command``; serves ``~/reset`` and
    ``~/kick`` (std_srvs/Trigger). Every physical constant, the initial state, the
    disturbance and the timing are parameters (see ``docs/sim.md``).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("crane_sim", **kwargs)
        self.finished = False
        self._values: dict[str, object] = {}
        self._plant: Plant | None = None
        self.params = LiveParameters(self, self._validate, self._apply)
        self._declare_parameters()

        v = self._values
        self._mode = str(v["mode"])
        self._rate = float(v["rate"])
        try:
            self._plant = Plant(
                CraneParams(**{f.name: float(v[f.name]) for f in fields(CraneParams)}),
                1.0 / self._rate,
                self._initial_state(),
                float(v["command_timeout"]),
                self._disturbance(),
                float(v["kick_theta_dot"]),
            )
        except ValueError as e:
            raise StartupError(str(e)) from e

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._system = Clock(clock_type=ClockType.SYSTEM_TIME)
        self._writer = JointStateWriter()
        self._js_pub = self.create_publisher(JointState, JOINT_STATES, CONTROL_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._lockstep = self._mode == "lockstep"
        # Lock-step steps on each answer: a callback. Realtime needs the command only at
        # its next step: taken there with its reception time, no wake-up per answer.
        self._force_sub = self._force_poll = None
        if self._lockstep:
            self._force_sub = self.create_subscription(
                Float64, FORCE_COMMAND, self._on_force, CONTROL_QOS
            )
        else:
            self._force_poll = PolledSubscription(self, Float64, FORCE_COMMAND, CONTROL_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(Trigger, "~/kick", self._on_kick)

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

        self._diag_last_mono = time.monotonic()
        self._diag_last_published = 0
        self._diag_last_overruns = 0
        self._diag_last_ignored = 0
        self._was_timed_out: bool | None = None
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady)
        self.get_logger().info(
            f"{self._mode} at {self._rate:g} Hz; m_p = {v['payload_mass']:g} kg, "
            f"l = {v['cable_length']:g} m; command_timeout = {v['command_timeout']:g} s"
        )

    # --- parameters -----------------------------------------------------------------------

    def _declare_parameters(self) -> None:
        d = CraneParams()
        declare = self.params.declare
        for name, text in _CRANE_DESCRIPTIONS.items():
            lo, hi = PARAM_RANGES[name]
            declare(
                name,
                float(getattr(d, name)),
                float_descriptor(f"{text}; live", PARAM_UNITS[name], lo, hi),
            )
        for spec in SETTINGS:
            declare(spec.name, spec.default, _setting_descriptor(spec))
        self.params.refuse_unknown_overrides()

    def _validate(self, proposed: dict[str, object]) -> str:
        return validate_settings(proposed, self._values)

    def _apply(self, accepted: dict[str, object]) -> None:
        self._values.update(accepted)
        plant = self._plant
        if plant is None:  # still declaring
            return
        crane = {k: float(v) for k, v in accepted.items() if k in PARAM_UNITS}
        if crane:
            plant.set_params(**crane)
        if any(k.startswith("initial_") for k in accepted):
            plant.initial = self._initial_state()
        if any(k.startswith("disturbance_") for k in accepted):
            plant.disturbance = self._disturbance()
        if "command_timeout" in accepted:
            plant.command_timeout = float(accepted["command_timeout"])
        if "kick_theta_dot" in accepted:
            plant.kick_size = float(accepted["kick_theta_dot"])
        if "max_catch_up" in accepted:
            self._samples.max_catch_up_steps = self._catch_up_steps(
                float(accepted["max_catch_up"])
            )
        for k, val in accepted.items():
            self.get_logger().info(f"parameter {k} = {val!r}")

    def _initial_state(self) -> PlantState:
        v = self._values
        return PlantState(
            float(v["initial_x"]),
            float(v["initial_x_dot"]),
            float(v["initial_theta"]),
            float(v["initial_theta_dot"]),
        )

    def _disturbance(self) -> PayloadPulse:
        v = self._values
        return PayloadPulse(
            float(v["disturbance_start"]),
            float(v["disturbance_end"]),
            float(v["disturbance_force"]),
        )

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
        msg = self._writer.write(stamp_ns, s.x, s.x_dot, s.theta, s.theta_dot, effort)
        sent = time.monotonic_ns()  # before publish: an answer arriving during it is older
        self._js_pub.publish(msg)
        self.timing.published(sent, late_ns)
        self._published += 1

    # --- realtime -------------------------------------------------------------------------

    def take_pacing(self) -> Callable[[int], int] | None:
        """Called by :func:`crane_msgs_py.runtime.run_nodes` before it spins: in realtime
        mode the loop paces the steps (one wake-up per step instead of two per tick of the
        timer); the tick timer is then dropped. Lock-step is paced by the answers."""
        if self._lockstep:
            return None
        self._tick_timer.cancel()
        self.destroy_timer(self._tick_timer)
        self._tick_timer = None
        self.event_latency_ns = round(EVENT_LATENCY_S * 1e9)
        return self._pace

    def _pace(self, now: int) -> int:
        clock = self._samples
        if not clock.started:
            # A sample sent before a reader has matched never reaches it: the logger whose
            # subscription matched late would miss the run's first records' plant samples.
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
            self._command(got[0].data, got[1])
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
            self._js_pub.get_subscription_count() >= int(self._values["lockstep_min_subscribers"])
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

    def _on_force(self, msg: Float64) -> None:
        """Lock-step: the answer to the state just published; step with it (a non-finite
        answer counts as the answer; the previous force is held)."""
        self._command(msg.data, time.monotonic_ns())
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
        plant = self._plant
        now = time.monotonic()
        window = max(now - self._diag_last_mono, 1e-9)
        rate = (self._published - self._diag_last_published) / window
        new_overruns = self._samples.overruns - self._diag_last_overruns
        new_ignored = plant.commands_ignored - self._diag_last_ignored
        self._diag_last_mono = now
        self._diag_last_published = self._published
        self._diag_last_overruns = self._samples.overruns
        self._diag_last_ignored = plant.commands_ignored
        max_late_ms = self._samples.max_late_ns * 1e-6
        self._samples.max_late_ns = 0

        problems: list[str] = []
        answer_wait = 0.0
        if self._lockstep:
            answer_wait = now - self._last_publish_mono
            timeout = plant.command_timeout
            timed_out = (
                self._lockstep_started
                and not self.finished
                and timeout > 0.0
                and answer_wait > timeout
            )
            if self.finished:
                state = "finished"
            elif not self._lockstep_started:
                state = "waiting for a joint_states subscriber and a force_command publisher"
                problems.append(state)
            else:
                state = "running"
            if timed_out:
                problems.insert(
                    0,
                    f"command timeout: no answer to the sample stamped "
                    f"{self._last_stamp_s:.3f} s for {answer_wait:.3g} s",
                )
        else:
            timed_out = plant.timed_out
            state = "running"
            if timed_out:
                age = plant.command_age
                problems.append(
                    "command timeout: no force_command received yet, applying 0 N"
                    if age is None
                    else f"command timeout: last force_command {age:.3g} s ago, applying 0 N"
                )
            if new_overruns:
                problems.append(f"{new_overruns} overrun(s): backlog over max_catch_up skipped")
        if new_ignored:
            problems.append(f"ignored {new_ignored} non-finite force_command(s)")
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
        age = plant.command_age
        pairs = [
            ("mode", self._mode),
            ("state", state),
            ("rate_target_hz", f"{self._rate:g}"),
            ("rate_achieved_hz", f"{rate:.1f}"),
            ("samples_published", str(self._published)),
            ("steps_since_reset", str(plant.steps)),
            ("plant_time_s", f"{plant.t:.3f}"),
            ("overruns", str(self._samples.overruns)),
            ("skipped_steps", str(self._samples.skipped_steps)),
            ("max_lateness_ms", f"{max_late_ms:.3f}"),
            ("command_timeout", "true" if timed_out else "false"),
            ("command_age_s", "none" if age is None else f"{age:.3f}"),
            ("commands_received", str(plant.commands_received)),
            ("commands_ignored_nonfinite", str(plant.commands_ignored)),
            ("applied_force_n", f"{plant.applied_force():g}"),
            ("disturbance_active", "true" if plant.disturbance_active() else "false"),
        ]
        if self._lockstep:
            pairs.append(("answer_wait_s", f"{answer_wait:.3f}"))
        tm = self.timing
        pairs += [
            ("rtt_p50_us", f"{tm.percentile_us(50):.0f}"),
            ("rtt_p99_us", f"{tm.percentile_us(99):.0f}"),
            ("missed_updates", str(tm.missed)),
            ("missed_pct", f"{100.0 * tm.missed / max(1, tm.judged):.3f}"),
            ("late_p99_us", f"{tm.lateness.percentile_us(99):.0f}"),
        ]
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
