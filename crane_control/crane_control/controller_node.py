"""The controller node ``crane_controller``: one force per plant sample, tunable live.

Subscribes ``joint_states`` (sensor_msgs/JointState), publishes ``force_command``
(std_msgs/Float64, N) and ``controller_state`` (std_msgs/Float64MultiArray, one labelled
record per control step) and ``/diagnostics`` (~1 Hz, and at once when a fault episode
starts). The control math is in :class:`~crane_control.loop.ControlLoop` and the laws of
:data:`~crane_control.laws.LAWS`; this node translates messages into plain values, calls
the loop, and publishes. See ``docs/controller.md`` for the parameters and behaviours.

Executables: ``controller`` (:func:`main`, law from the ``law`` parameter) and ``apdsmc``
(:func:`main_apdsmc`, the same node with ``law`` defaulting to ``apdsmc``).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from crane_control.controller_diagnostics import controller_status
from crane_control.controller_params import (
    DEFAULT_LAW,
    NODE_NAME,
    PLANT_PREFIX,
    build_law,
    plant_from,
    reference_from,
    reference_touched,
    schema,
    validate_config,
    validate_set,
)
from crane_control.laws import LAW_IDS, LAWS
from crane_control.laws.base import ControlLaw
from crane_control.loop import ControlLoop, record_labels
from crane_control.record_batch import RecordBatcher
from crane_control.stale_watchdog import StaleWatchdog
from crane_msgs_py.cdr import float64_message
from crane_msgs_py.controller_state import CONTROLLER_STATE_HEADER, check_labels
from crane_msgs_py.joint_state_cdr import JointStateReader
from crane_msgs_py.qos import CONTROL_QOS, DIAGNOSTICS_QOS, RECORD_QOS
from crane_msgs_py.runtime.chores import Chores
from crane_msgs_py.runtime.executor import StartupError, run_nodes
from crane_msgs_py.runtime.params import LiveParameters
from crane_msgs_py.runtime.realtime import ProcessScheduling
from crane_msgs_py.state import state_from_arrays
from crane_msgs_py.topics import (
    CONTROLLER_STATE,
    DIAGNOSTICS,
    FORCE_COMMAND,
    JOINT_STATES,
)
from crane_sim.model import PlantState

DIAGNOSTICS_PERIOD = 1.0
"""[s] between the regular /diagnostics messages."""
URGENT_DIAGNOSTICS_MIN_INTERVAL = 0.1
"""[s] at least between two extra /diagnostics messages sent because an episode began."""
LOG_THROTTLE = 1.0
"""[s] at least between two log lines of one kind of fault."""
SHUTDOWN_ACK_TIMEOUT = 0.1
"""[s] at most the last zero-force command waits for reliable subscribers' acknowledgement.

``publish`` has already handed it to the middleware (synchronous publication delivers it
without any wait, docs/controller.md); Fast DDS acknowledges only at its next heartbeat,
usually later than this, so this is a bounded grace for an asynchronous publication mode,
kept short so the node stops promptly."""

_NS_PER_S = 1_000_000_000


# --- the law, with its record labels checked ------------------------------------------


def make_law(cls: type[ControlLaw], values: Mapping[str, object]) -> ControlLaw:
    """A new instance of ``cls`` with the current gains and nominal plant, whose record
    labels can name a controller_state record.

    Raises ValueError (or whatever the law raises) when it cannot run with them.
    """
    law = build_law(cls, values)
    reason = check_labels(CONTROLLER_STATE_HEADER + record_labels(law))
    if reason:
        raise ValueError(f"law '{cls.name}' record labels: {reason}")
    return law


# --- the node ------------------------------------------------------------------------------


class ControllerNode(Node):
    """The crane controller: see the module docstring and ``docs/controller.md``.

    Parameters
    ----------
    default_law : str
        Default of the ``law`` parameter (a ``--params-file`` or ``-p law:=...`` overrides it).
    laws : mapping, optional
        Law registry (default :data:`crane_control.laws.LAWS`).
    **node_kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(
        self,
        default_law: str = DEFAULT_LAW,
        laws: Mapping[str, type[ControlLaw]] | None = None,
        **node_kwargs,
    ) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self._laws = dict(laws if laws is not None else LAWS)
        self._ready = False
        self._values: dict[str, object] = {}
        self._log = self.get_logger()

        # counters the loop does not keep
        self.samples = 0  # joint_states messages received
        self.invalid_samples = 0
        self.invalid_episodes = 0
        self.last_invalid_reason = ""
        self.stale_episodes = 0
        self.record_errors = 0
        self.invalid_run = False
        self._seq = 0
        self._last_urgent = -math.inf
        self.diag_window = (time.monotonic(), 0, {})
        self.scheduling = ProcessScheduling()

        self.params = LiveParameters(self, validate=self._validate, apply=self._apply)
        self._declare(default_law)
        try:
            self._law = make_law(self._laws[self._values["law"]], self._values)
        except Exception as e:  # validate_config built one: only a law bug gets here
            raise StartupError(f"law '{self._values['law']}' cannot start: {e}") from e
        self.loop = ControlLoop(
            self._law,
            target=self._values["target_position"],
            max_force=self._values["max_force"],
            max_gap=self._values["max_gap"],
            reference=reference_from(self._values),
        )

        # every force goes out as the bytes of a Float64 (cdr.float64_message): no message
        # object per step (rclpy's serialisation 3.6 us, the bytes 0.1 us)
        self._force_pub = self.create_publisher(Float64, FORCE_COMMAND, CONTROL_QOS)
        # A deep writer history (qos.RECORD_DEPTH): with depth 10 a logger that
        # stalls for 10 ms (disk, a loaded machine) would lose records at the writer.
        self._state_pub = self.create_publisher(Float64MultiArray, CONTROLLER_STATE, RECORD_QOS)
        self.records = RecordBatcher(self._state_pub.publish, int(self._values["record_batch"]))
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._reset_srv = self.create_service(Trigger, "~/reset", self._on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.watchdog = StaleWatchdog(
            self, self._values["stale_timeout"], self._on_stale, clock=steady
        )
        self.chores = Chores(self)  # run_nodes runs them between the plant's steps
        self.chores.every(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        # raw: the bytes are read by the contract's JointState reader, not turned into
        # rclpy's message objects (26 -> 5 us a sample, docs/performance.md)
        self._js_reader = JointStateReader()
        self._sub = self.create_subscription(
            JointState, JOINT_STATES, self._on_joint_state, CONTROL_QOS, raw=True
        )
        self._law_changed()
        # Every thread of the process (the middleware's receive threads carry the samples
        # and the commands): they exist once the subscription and the publishers do.
        self.scheduling.apply(int(self._values["realtime_priority"]), self._log)
        self._ready = True
        self._log.info(
            f"law '{self._law.name}', target {self.loop.target:g} m, max_force "
            f"{self.loop.max_force:g} N; waiting for {self.resolve_topic_name(JOINT_STATES)}"
        )

    # --- parameters ---------------------------------------------------------------------

    def _declare(self, default_law: str) -> None:
        # the whole schema: law, settings, plant.*, every law's gains (controller_params)
        self.params.declare_schema(schema(self._laws, default_law))
        self.params.refuse_unknown_overrides()
        # Each value was checked as it was declared; now the start configuration as a whole.
        reason = validate_config(self._values, self._laws, make_law)
        if reason:
            raise StartupError(reason)

    def _validate(self, proposed: dict[str, object]) -> str:
        # each value has passed its schema Param (LiveParameters); now the values together
        return validate_set(
            proposed,
            self._values,
            self._laws,
            complete=self._ready,
            make=make_law,
            each_checked=True,
        )

    def _apply(self, accepted: dict[str, object]) -> None:
        self._values.update(accepted)
        if not self._ready:
            return  # still declaring: __init__ builds the law and the loop from _values
        try:
            self._apply_running(accepted)
        except Exception as e:  # validated, so unexpected: keep controlling, say so
            self._log.error(f"applying {sorted(accepted)} failed: {e}")

    def _apply_running(self, accepted: dict[str, object]) -> None:
        v = self._values
        loop = self.loop
        if "max_force" in accepted:
            loop.max_force = float(v["max_force"])
        if "max_gap" in accepted:
            loop.max_gap = float(v["max_gap"])
        if "stale_timeout" in accepted:
            self.watchdog.set_timeout(float(v["stale_timeout"]))
        new_target = float(v["target_position"])
        target_changed = "target_position" in accepted and new_target != loop.target
        if "law" in accepted and v["law"] != self._law.name:
            old = self._law.name
            law = make_law(self._laws[v["law"]], v)
            if target_changed:  # the new law takes over towards the new target
                loop.set_target(new_target)
            if reference_touched(accepted):
                loop.set_reference(reference_from(v))
            loop.switch_law(law)
            self._law = law
            self._law_changed()
            self._log.info(
                f"law switched {old} -> {law.name} at "
                f"{'the next sample' if not loop.running else 'the last state'}; "
                f"target {loop.target:g} m"
            )
            return  # the new instance was built from the current gains and plant
        law = self._law
        prefix = law.name + "."
        gains = {k[len(prefix) :]: val for k, val in accepted.items() if k.startswith(prefix)}
        if gains:
            law.set_gains(gains)
        if any(k.startswith(PLANT_PREFIX) for k in accepted):
            law.set_plant(plant_from(v))
        if reference_touched(accepted):
            loop.set_reference(reference_from(v))
        if target_changed:
            loop.set_target(new_target)
            self._log.info(f"new target {new_target:g} m: new move from the current state")

    def _law_changed(self) -> None:
        self._labels = CONTROLLER_STATE_HEADER + self.loop.labels
        self.records.set_labels(self._labels)  # sends the old law's pending records
        self._law_id = float(LAW_IDS.get(self._law.name, -1))

    # --- the hot path: one sample in, one force out ---------------------------------------

    def _on_joint_state(self, buf: bytes) -> None:
        self.samples += 1
        wd = self.watchdog
        if wd.stale:
            self._end_stale()
        wd.feed(time.monotonic())
        try:
            sec, nanosec, names, position, velocity, effort = self._js_reader.read(buf)
        except ValueError as e:
            self._on_invalid(f"not a readable JointState: {e}")
            return
        # the stamp as stamp_to_seconds computes it: the logger compares it bit for bit
        state, reason = state_from_arrays(sec + nanosec * 1e-9, names, position, velocity, effort)
        if state is None:
            self._on_invalid(reason)
            return
        if self.invalid_run:
            self.invalid_run = False
            self._log.info(
                "joint_states valid again; controlling", throttle_duration_sec=LOG_THROTTLE
            )
        loop = self.loop
        r = loop.step(
            PlantState(state.x, state.x_dot, state.theta, state.theta_dot),
            sec * _NS_PER_S + nanosec,
        )
        if r is None:
            return  # zero, duplicate or old stamp: counted by the loop, no command
        self._force_pub.publish(float64_message(r.force))
        seq = self._seq
        self._seq = seq + 1
        try:
            self.records.add(
                (
                    state.stamp,
                    seq,
                    self.samples,
                    self._law_id,
                    state.x,
                    state.x_dot,
                    state.theta,
                    state.theta_dot,
                    loop.target,
                    r.force_raw,
                    r.force,
                    1.0 if r.saturated else 0.0,
                    *loop.record(),
                )
            )
        except Exception as e:  # a law's record that does not match its labels
            self.record_errors += 1
            self._log.error(
                f"controller_state record not published: {e}",
                throttle_duration_sec=LOG_THROTTLE,
            )
        if r.new_saturation_episode or r.new_nonfinite_episode:
            self._report_episode(r.force_raw, r.nonfinite)

    # --- faults ----------------------------------------------------------------------------

    def _on_invalid(self, reason: str) -> None:
        self.invalid_samples += 1
        self.last_invalid_reason = reason
        commanding = self.loop.counters.steps > 0
        if commanding:  # before the first valid state nothing is published at all
            self._force_pub.publish(float64_message(0.0))
        if not self.invalid_run:
            self.invalid_run = True
            self.invalid_episodes += 1
            self._log.warning(
                f"invalid joint_states sample: {reason}; "
                + ("commanding 0 N" if commanding else "no command")
                + " until valid samples return",
                throttle_duration_sec=LOG_THROTTLE,
            )
            self._urgent_diagnostics()

    def _report_episode(self, force_raw: float, nonfinite: bool) -> None:
        if nonfinite:
            err = self.loop.last_error
            self._log.error(
                f"law '{self._law.name}' produced a non-finite force"
                + (f" ({err})" if err else f" ({force_raw!r})")
                + ": commanding 0 N, the law restarts from the next sample",
                throttle_duration_sec=LOG_THROTTLE,
            )
        else:
            self._log.warning(
                f"force saturated: the law asks {force_raw:.1f} N, clamped to "
                f"+-{self.loop.max_force:g} N (reported once per saturation episode)",
                throttle_duration_sec=LOG_THROTTLE,
            )
        self._urgent_diagnostics()

    def _on_stale(self, age: float) -> None:
        self.stale_episodes += 1
        self.records.flush()  # the plant stopped: no record waits for a batch to fill
        self._log.warning(
            f"stale input: no joint_states sample for {age * 1e3:.0f} ms "
            f"(stale_timeout {float(self._values['stale_timeout']) * 1e3:g} ms); "
            "no command is sent until samples resume",
            throttle_duration_sec=LOG_THROTTLE,
        )
        self._urgent_diagnostics()

    def _end_stale(self) -> None:
        self.watchdog.stale = False
        self._log.info(
            "joint_states resumed; a gap longer than max_gap "
            f"({self.loop.max_gap * 1e3:g} ms) is not integrated",
            throttle_duration_sec=LOG_THROTTLE,
        )

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        self.loop.restart()
        response.success = True
        response.message = (
            f"law '{self._law.name}': integrators and estimates cleared; the next sample "
            f"starts a new move to {self.loop.target:g} m"
        )
        self._log.info(response.message)
        return response

    # --- diagnostics ---------------------------------------------------------------------

    def _urgent_diagnostics(self) -> None:
        now = time.monotonic()
        if now - self._last_urgent >= URGENT_DIAGNOSTICS_MIN_INTERVAL:
            self._last_urgent = now
            self._publish_diagnostics(regular=False)

    @property
    def law_name(self) -> str:
        """The name of the law in use."""
        return self._law.name

    def diagnostics_status(self, regular: bool = True) -> DiagnosticStatus:
        """The controller's DiagnosticStatus now. ``regular`` closes the rate window (the
        ~1 Hz message); an extra message for an episode leaves it open."""
        return controller_status(self, regular)

    def _publish_diagnostics(self, regular: bool = True) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostics_status(regular)]
        self._diag_pub.publish(msg)

    # --- shutdown ------------------------------------------------------------------------

    def on_shutdown(self) -> None:
        """Called by the runtime on SIGINT/SIGTERM while publishing still works: the last
        command is zero force (then a grace of at most SHUTDOWN_ACK_TIMEOUT); the pending
        records go out first."""
        self.records.flush()
        self._force_pub.publish(float64_message(0.0))
        self._force_pub.wait_for_all_acked(Duration(seconds=SHUTDOWN_ACK_TIMEOUT))
        self._log.info("stopped: last command 0 N")


def _run(default_law: str, args: Sequence[str] | None) -> int:
    return run_nodes(
        [lambda: ControllerNode(default_law=default_law)], args if args is not None else sys.argv
    )


def main(args: Sequence[str] | None = None) -> int:
    """``controller``: the law comes from the ``law`` parameter (default ``apdsmc``)."""
    return _run(DEFAULT_LAW, args)


def main_apdsmc(args: Sequence[str] | None = None) -> int:
    """``apdsmc``: the paper's controller, ``law`` defaulting to ``apdsmc`` whatever the
    generic default is (``-p law:=...`` still overrides it)."""
    return _run("apdsmc", args)


if __name__ == "__main__":
    sys.exit(main())
