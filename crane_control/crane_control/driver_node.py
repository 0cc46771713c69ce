"""``driver`` (node ``crane_driver``): the real testbed behind the simulator's topic contract.

Publishes ``joint_states`` (one per device frame, 1 kHz, stamped with the sample time)
and subscribes ``force_command``, exactly like ``crane_sim``'s ``sim``, so the controller
and logger cannot tell which plant runs. The wire protocol is
``docs/testbed-protocol.md`` (:mod:`crane_sim.testbed_protocol`), over serial (pyserial)
or UDP (:mod:`crane_control.driver_transport`); every decision about force is
:class:`~crane_control.driver_core.DriverCore`'s.

Threads. Device I/O runs in a thread of its own (:class:`~crane_control.driver_link.DeviceLink`,
which says why), so the watchdog does not wait for the executor. The executor thread handles
``force_command`` (forwarded to the board at once while armed), the services, the
parameters (:data:`crane_control.driver_config.SCHEMA`) and /diagnostics
(:mod:`crane_control.driver_diagnostics`); ``joint_states`` and /diagnostics leave from a
publishing thread (:class:`~crane_msgs_py.runtime.executor.BackgroundPublisher`).
"""

from __future__ import annotations

import time
from dataclasses import replace

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.logging import get_logger
from rclpy.node import Node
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
from crane_control.driver_link import DeviceLink, Outlets
from crane_control.driver_transport import open_transport
from crane_msgs_py.convert import JointStateWriter
from crane_msgs_py.qos import CONTROL_QOS, DIAGNOSTICS_QOS
from crane_msgs_py.runtime.executor import BackgroundPublisher, StartupError, main_for
from crane_msgs_py.runtime.params import LiveParameters
from crane_msgs_py.runtime.realtime import request_fifo_for_process
from crane_msgs_py.topics import DIAGNOSTICS, FORCE_COMMAND, JOINT_STATES

_LEVELS = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}

SERVICES = {
    "arm": lambda core, now: core.arm(now),
    "disarm": lambda core, now: core.disarm(),
    "reset": lambda core, now: core.reset(now),
    "emergency_stop": lambda core, now: core.emergency_stop(now),
}
"""``~/<name>`` (std_srvs/Trigger): what each does to the core; it answers (ok, message)."""


class DriverNode(Node):
    """The hardware driver. See the module docstring; parameters in ``docs/driver.md``."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.link: DeviceLink | None = None  # None while parameters are being declared
        self.params = LiveParameters(self, self._validate, self._apply)
        self.params.declare_schema(SCHEMA)
        self.params.refuse_unknown_overrides()  # before the link to the board is opened
        values = {p.name: self.params.get(p.name) for p in SCHEMA}
        config = DriverConfig(**{n: values[n] for n in PARAMS_BY_NAME})  # type: ignore[arg-type]
        reason = config.validate()
        if reason:
            raise StartupError(reason)
        core = DriverCore(config, time.monotonic())
        transport = open_transport(values)
        self.diag_window = Window(time.monotonic())
        # Not the node's logger, so not published on /rosout: a command gap comes when the
        # middleware may hold every publish of this process back (a participant joining),
        # and a log call waiting there would hold the GIL and stop the device thread.
        self._gap_log = get_logger(f"{self.get_logger().name}.command_gap")

        self._writer = JointStateWriter()
        pub = self.create_publisher(JointState, JOINT_STATES, CONTROL_QOS)
        diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        outlets = Outlets(
            self._publish_samples, self._log, self.get_logger().error, self._stamp_ns
        )
        link = DeviceLink(core, transport, outlets)
        self.create_subscription(Float64, FORCE_COMMAND, self._on_force, CONTROL_QOS)
        for name, action in SERVICES.items():
            self.create_service(Trigger, f"~/{name}", self._service(link, action))
        self.create_timer(1.0, self._publish_diagnostics)

        link.reset_board()  # whatever a previous host left behind: 0 N, disarmed
        # The whole process, middleware threads included: the watchdog's clock starts when
        # the executor hands over a force_command, so a receive thread or an executor kept
        # waiting by other load would make a dead controller's last command look fresh.
        priority = values["realtime_priority"]
        granted, self.rt_status = request_fifo_for_process(priority)
        if priority and not granted:
            self.get_logger().warning(self.rt_status)
        elif granted:
            self.get_logger().info(self.rt_status)
        # joint_states and /diagnostics leave from a thread of their own with the GIL
        # released: a publish that the middleware blocks (a new participant joining can
        # hold it for 333 ms) must not stop the device thread, which also needs the GIL.
        self.out = BackgroundPublisher("crane_driver_pub")  # inherits the scheduling
        self._publish_state = self.out.publisher(pub)
        self._publish_diag = self.out.publisher(diag_pub)
        self.link = link
        link.start()  # the device thread inherits the scheduling
        self.get_logger().info(
            f"driver on {transport.describe}: disarmed, sending 0 N; call ~/arm to drive"
        )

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
        self.link.command(msg.data)

    @staticmethod
    def _service(link: DeviceLink, action):
        def handler(request, response):
            response.success, response.message = link.act(action)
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
        with link.lock:
            extra = {
                "read_errors": link.read_errors,
                "write_errors": link.write_errors,
                "last_io_error": link.last_io_error or "none",
                "publish_dropped": self.out.dropped,
                "publish_errors": self.out.errors,
                "scheduling": self.rt_status,
            }
            report = driver_report(link.core, link.receiver.counters, self.diag_window, now, extra)
        self.diag_window = report.window
        st = DiagnosticStatus(
            level=_LEVELS[report.level],
            name=f"{self.get_name()}: testbed",
            message=report.message,
            hardware_id=link.transport.describe,
            values=[KeyValue(key=k, value=str(v)) for k, v in report.values.items()],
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

    # --- life cycle ---------------------------------------------------------------------

    def on_shutdown(self) -> None:
        """Called by the runtime before the node is destroyed: 0 N and DISARM, then stop."""
        if self.link is None:
            return
        self.link.shut_down("driver shutting down")
        self.out.stop()  # before the publishers it uses are destroyed
        self.get_logger().info("driver stopped: 0 N and DISARM sent")

    def destroy_node(self) -> None:
        if self.link is not None:
            self.link.stop()
            self.out.stop()
        super().destroy_node()


main = main_for(DriverNode)
