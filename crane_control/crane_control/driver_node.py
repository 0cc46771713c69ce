"""``driver`` (node ``crane_driver``): the real testbed behind the simulator's topic contract.

Publishes ``joint_states`` (one per device frame, 1 kHz, stamped with the sample time)
and subscribes ``force_command``, exactly like ``crane_sim``'s ``sim``, so the controller
and logger cannot tell which plant runs. The wire protocol is
``docs/testbed-protocol.md`` (:mod:`crane_sim.testbed_protocol`), over serial (pyserial)
or UDP (:mod:`crane_control.driver_transport`); every decision about force is
:class:`~crane_control.driver_core.DriverCore`'s.

Life cycle: a managed node (``rclpy.lifecycle``), unconfigured at start; the states, the
transitions and which service works in which are :mod:`crane_control.driver_lifecycle`'s.

Threads. Device I/O runs in a thread of its own (:class:`~crane_control.driver_link.DeviceLink`,
which says why), so the watchdog does not wait for the executor. The executor thread handles
``force_command`` (forwarded to the board at once while armed), the services, the
parameters (:data:`crane_control.driver_config.SCHEMA`) and /diagnostics
(:mod:`crane_control.driver_diagnostics`); ``joint_states`` and /diagnostics leave from a
publishing thread (:class:`~crane_msgs_py.runtime.background_publisher.BackgroundPublisher`).
"""

from __future__ import annotations

import time
from dataclasses import replace

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.logging import get_logger
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from crane_control.driver_config import (
    CONNECTION_PARAMS,
    NODE_NAME,
    PARAMS_BY_NAME,
    SCHEMA,
    DriverConfig,
    check_connection,
)
from crane_control.driver_core import GAP_ENDED, GAP_STARTED, DriverCore, Sample
from crane_control.driver_diagnostics import ERROR, OK, WARN, Window, driver_report
from crane_control.driver_lifecycle import (
    ACTIVE,
    BOARD_WAIT,
    INACTIVE,
    UNCONFIGURED,
    calibration_problem,
    service_refusal,
)
from crane_control.driver_link import DeviceLink, Outlets
from crane_control.driver_transport import open_transport
from crane_msgs_py.convert import JointStateWriter
from crane_msgs_py.qos import CONTROL_QOS, DIAGNOSTICS_QOS
from crane_msgs_py.runtime.background_publisher import BackgroundPublisher
from crane_msgs_py.runtime.executor import StartupError, main_for
from crane_msgs_py.runtime.params import LiveParameters
from crane_msgs_py.runtime.realtime import ProcessScheduling
from crane_msgs_py.topics import DIAGNOSTICS, FORCE_COMMAND, JOINT_STATES

_LEVELS = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}

SERVICES = {
    "arm": lambda core, now: core.arm(now),
    "disarm": lambda core, now: core.disarm(),
    "reset": lambda core, now: core.reset(now),
    "emergency_stop": lambda core, now: core.emergency_stop(now),
}
"""``~/<name>`` (std_srvs/Trigger): what each does to the core; it answers (ok, message)."""

FINISH_LINGER_S = 0.25
"""How long the node keeps spinning after the shutdown transition before its process ends
[s]: the transition's response is sent after the callback returns, and a reply still in
the middleware when the process exits never reaches the client that asked."""


class DriverNode(LifecycleNode):
    """The hardware driver, a lifecycle node (:mod:`crane_control.driver_lifecycle` has the
    state machine). See the module docstring; parameters in ``docs/driver.md``."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.link: DeviceLink | None = None  # None while unconfigured
        self._finish_at: float | None = None  # the shutdown transition ends the process
        self.transition_note = "none"  # why the last transition failed, for /diagnostics
        self.params = LiveParameters(self, self._validate, self._apply)
        self.params.declare_schema(SCHEMA)
        self.params.refuse_unknown_overrides()  # before the link to the board is opened
        reason = self._config().validate()
        if reason:
            raise StartupError(reason)
        self.diag_window = Window(time.monotonic())
        # Not the node's logger, so not published on /rosout: a command gap comes when the
        # middleware may hold every publish of this process back (a participant joining),
        # and a log call waiting there would hold the GIL and stop the device thread.
        self._gap_log = get_logger(f"{self.get_logger().name}.command_gap")

        self._writer = JointStateWriter()
        pub = self.create_publisher(JointState, JOINT_STATES, CONTROL_QOS)
        diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.create_subscription(Float64, FORCE_COMMAND, self._on_force, CONTROL_QOS)
        for name, action in SERVICES.items():
            self.create_service(Trigger, f"~/{name}", self._service(name, action))
        self.create_timer(1.0, self._publish_diagnostics)

        # The whole process, middleware threads included: the watchdog's clock starts when
        # the executor hands over a force_command, so a receive thread or an executor kept
        # waiting by other load would make a dead controller's last command look fresh.
        self.scheduling = ProcessScheduling()
        self.scheduling.apply(self.params.get("realtime_priority"), self.get_logger())
        # joint_states and /diagnostics leave from a thread of their own with the GIL
        # released: a publish that the middleware blocks (a new participant joining can
        # hold it for 333 ms) must not stop the device thread, which also needs the GIL.
        self.out = BackgroundPublisher("crane_driver_pub")  # inherits the scheduling
        self._publish_state = self.out.publisher(pub)
        self._publish_diag = self.out.publisher(diag_pub)
        if not self.params.get("autostart"):
            self.get_logger().info(
                "driver unconfigured: configure opens the link, activate arms "
                "(ros2 lifecycle set /crane_driver configure)"
            )
        elif self.trigger_configure() is not TransitionCallbackReturn.SUCCESS:
            self.out.stop()
            raise StartupError(self.transition_note)

    def _config(self) -> DriverConfig:
        return DriverConfig(**{n: self.params.get(n) for n in PARAMS_BY_NAME})  # type: ignore[arg-type]

    def lifecycle_state(self) -> str:
        return self._state_machine.current_state[1]

    # --- transitions ----------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the link, 0 N + DISARM, wait for the board and check the calibration."""
        return self._transition("configure", self._configure)

    def _configure(self) -> str:
        values = {p.name: self.params.get(p.name) for p in SCHEMA}
        config = self._config()
        reason = config.validate()
        if reason:
            return reason
        try:
            transport = open_transport(values)
        except StartupError as e:
            return str(e)
        outlets = Outlets(
            self._publish_samples, self._log, self.get_logger().error, self._stamp_ns
        )
        link = DeviceLink(DriverCore(config, time.monotonic()), transport, outlets)
        link.reset_board()  # whatever a previous host left behind: 0 N, disarmed
        link.start()  # the device thread inherits the scheduling
        deadline = time.monotonic() + BOARD_WAIT
        while link.core.sample is None and time.monotonic() < deadline:
            time.sleep(0.01)
        with link.lock:
            reason = calibration_problem(config, link.core.sample)
        if reason:
            link.shut_down("configure failed")
            return reason
        self.link = link
        self.get_logger().info(
            f"driver on {transport.describe}: inactive (joint_states, 0 N); activate to arm"
        )
        return ""

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Arm (the core's rules); refused, the node stays inactive."""
        return self._transition("activate", lambda: self._act_or_reason(SERVICES["arm"]))

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disarm: 0 N at once."""
        return self._transition(
            "deactivate", lambda: self._act_or_reason(lambda c, now: c.disarm("deactivated"))
        )

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """0 N + DISARM, close the link."""
        return self._transition("cleanup", lambda: self._close_link("cleanup") or "")

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """After an exception in a transition: 0 N + DISARM, link closed, unconfigured."""
        self._close_link("error processing")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState | None = None):
        """The shutdown transition (from any state), and the runtime's hook before the node
        is destroyed (``state`` None, after SIGINT/SIGTERM): 0 N and DISARM, then stop."""
        if state is None:
            if self.lifecycle_state() in (UNCONFIGURED, INACTIVE, ACTIVE):
                self.trigger_shutdown()  # calls this again with the state
            self._close_link("driver shutting down")
            self.out.stop()  # before the publishers it uses are destroyed
            return None
        self._close_link("shutdown")
        self._finish_at = time.monotonic() + FINISH_LINGER_S
        return TransitionCallbackReturn.SUCCESS

    @property
    def finished(self) -> bool:
        """True a moment after the shutdown transition: the runtime's loop then ends."""
        return self._finish_at is not None and time.monotonic() >= self._finish_at

    def _transition(self, name: str, step) -> TransitionCallbackReturn:
        """Run one transition's ``step`` (returns "" or why it failed); an exception is an
        ERROR, so rclpy goes through error processing (:meth:`on_error`)."""
        try:
            reason = step()
        except Exception as e:
            self.transition_note = f"{name}: {e!r}"
            self.get_logger().error(f"{name} failed with an error: {e!r}; 0 N, DISARM")
            return TransitionCallbackReturn.ERROR
        if reason:
            self.transition_note = f"{name} refused: {reason}"
            self.get_logger().warning(self.transition_note)
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def _act_or_reason(self, action) -> str:
        if self.link is None:
            return "no link to the board"
        ok, msg = self.link.act(action)
        return "" if ok else msg

    def _close_link(self, reason: str) -> None:
        link, self.link = self.link, None
        if link is not None:
            link.shut_down(reason)
            self.get_logger().info(f"{reason}: 0 N and DISARM sent, link closed")

    # --- parameters ---------------------------------------------------------------------

    def _validate(self, values: dict[str, object]) -> str:
        """The rules beyond each value's own check (done by the schema): a link name not
        empty; the core's cross-checks and calibration-while-armed once it runs."""
        reason = check_connection({n: v for n, v in values.items() if n in CONNECTION_PARAMS})
        if reason or self.link is None:  # declaring: one name at a time
            return reason
        driver = {n: v for n, v in values.items() if n in PARAMS_BY_NAME}
        with self.link.lock:
            return self.link.core.check_update(driver)

    def _apply(self, values: dict[str, object]) -> None:
        driver = {n: v for n, v in values.items() if n in PARAMS_BY_NAME}
        if self.link is None or not driver:
            return
        with self.link.lock:
            core = self.link.core
            core.set_config(replace(core.config, **driver))

    # --- executor callbacks and the device thread's outlets -----------------------------

    def _on_force(self, msg: Float64) -> None:
        link = self.link
        if link is not None:  # unconfigured: nobody to tell
            link.command(msg.data)

    def _service(self, name: str, action):
        def handler(request, response):
            refusal = service_refusal(name, self.lifecycle_state())
            if refusal or self.link is None:
                response.success, response.message = False, refusal or "no link"
            else:
                response.success, response.message = self.link.act(action)
            return response

        return handler

    def _stamp_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _publish_samples(self, samples: list[Sample]) -> None:
        for s in samples:
            self._publish_state(
                self._writer.write(s.stamp_ns, s.x, s.x_dot, s.theta, s.theta_dot, s.force)
            )

    def _publish_diagnostics(self) -> None:
        link = self.link
        now = time.monotonic()
        if link is None:
            self._publish_status(
                OK,
                f"{self.lifecycle_state()}: no link to the board",
                "none",
                {"lifecycle": self.lifecycle_state(), "last_transition": self.transition_note},
            )
            return
        with link.lock:
            extra = {
                "lifecycle": self.lifecycle_state(),
                "last_transition": self.transition_note,
                "read_errors": link.read_errors,
                "write_errors": link.write_errors,
                "last_io_error": link.last_io_error or "none",
                "publish_dropped": self.out.dropped,
                "publish_errors": self.out.errors,
                "scheduling": self.scheduling.status,
            }
            report = driver_report(link.core, link.receiver.counters, self.diag_window, now, extra)
        self.diag_window = report.window
        self._publish_status(report.level, report.message, link.transport.describe, report.values)

    def _publish_status(self, level, message: str, hardware_id: str, values: dict) -> None:
        st = DiagnosticStatus(
            level=_LEVELS[level],
            name=f"{self.get_name()}: testbed",
            message=message,
            hardware_id=hardware_id,
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._publish_diag(arr)

    def _log(self, events: list[str]) -> None:
        log = self.get_logger()
        for e in events:  # one call site per severity: rclpy ties a severity to its caller's line
            if e.startswith("FAULT"):
                log.error(e)
            elif e.startswith(GAP_STARTED):
                self._gap_log.warning(e)
            elif e.startswith(GAP_ENDED):
                self._gap_log.info(e)
            else:
                log.info(e)

    def destroy_node(self) -> None:
        self._close_link("driver destroyed")
        self.out.stop()
        super().destroy_node()


main = main_for(DriverNode)
