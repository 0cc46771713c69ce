"""``driver`` (node ``crane_driver``): the real testbed behind the simulator's topic contract.

Publishes ``joint_states`` (one per device frame, 1 kHz, stamped with the sample time)
and subscribes ``force_command``, exactly like ``crane_sim``'s ``sim``, so the controller
and logger cannot tell which plant runs. The wire protocol is
``docs/testbed-protocol.md`` (:mod:`crane_sim.testbed_protocol`), over serial (pyserial)
or UDP; every decision about force is :class:`~crane_control.driver_core.DriverCore`'s.

Threads. Device I/O runs in one reader thread that blocks in ``read`` for at most
:data:`READ_TIMEOUT` and, per device frame, updates the core, runs the watchdog, sends
the keep-alive command and publishes the sample. So the safety path (a frame arrives or
the read times out -> watchdog -> 0 N on the wire) does not wait for the executor, and
a stalled executor, which stops ``force_command`` from being delivered, trips the
command watchdog instead of freezing the last force. The executor thread handles
``force_command`` (forwarded to the board at once while armed: one period less loop
delay than waiting for the next frame), the services, parameters and /diagnostics.
One lock serialises the core and the sender, so frames leave in decision order.
A polled non-blocking socket in a 1 kHz timer would tie the watchdog to the executor,
the very thing that may be stalled.
"""

from __future__ import annotations

import ipaddress
import math
import select
import socket
import threading
import time
import traceback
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
from crane_control.driver_core import GAP_ENDED, GAP_STARTED, DriverCore
from crane_control.driver_faults import Mode
from crane_msgs_py.convert import JointStateWriter
from crane_msgs_py.qos import CONTROL_QOS, DIAGNOSTICS_QOS
from crane_msgs_py.runtime.executor import BackgroundPublisher, StartupError, main_for
from crane_msgs_py.runtime.params import LiveParameters
from crane_msgs_py.runtime.realtime import request_fifo_for_process
from crane_msgs_py.topics import DIAGNOSTICS, FORCE_COMMAND, JOINT_STATES
from crane_sim.testbed_link import Receiver, Sender
from crane_sim.testbed_protocol import (
    DEVICE_TO_HOST,
    Arm,
    DeviceState,
    Disarm,
    Heartbeat,
    Message,
    MotorCommand,
    Status,
)

READ_TIMEOUT = 0.002
"""Longest the reader blocks without data, so the watchdog runs at >= 500 Hz [s]; it
wakes earlier when a watchdog deadline falls inside (``DriverCore.watchdog_deadline``)."""

DEADLINE_SLACK = 50e-6
"""The reader wakes this long after a watchdog deadline, so the check finds it passed [s]."""

MIN_WAIT = 1e-4
"""Shortest read wait [s]: a deadline already due never turns the reader into a busy loop
(which, under SCHED_FIFO, would take a whole core)."""

HEARTBEAT_PERIOD = 0.05
"""HEARTBEAT interval, sent whatever else is going on [s]."""

SHUTDOWN_REPEATS = 3
"""0 N + DISARM are sent this many times at shutdown (a lost datagram must not matter)."""


# --- transports -------------------------------------------------------------------------


class UdpTransport:
    """One frame per datagram, to and from the board's address only (connected socket).

    Binds to 127.0.0.1 when the board's address is a loopback one (the emulator), else to
    every interface, on ``local_port`` (0: any free port; the board answers the source).
    """

    stream = False

    def __init__(self, host: str, port: int, local_port: int) -> None:
        try:
            addr = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
        except OSError as e:
            raise StartupError(f"udp_host '{host}' does not resolve: {e}") from e
        loopback = ipaddress.ip_address(addr[0]).is_loopback
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # A deep receive queue rides out a stall of this process (1 s of frames).
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.sock.bind(("127.0.0.1" if loopback else "0.0.0.0", local_port))
            self.sock.connect(addr)
        except OSError as e:
            self.sock.close()
            raise StartupError(
                f"cannot use UDP {addr[0]}:{port} from local port {local_port}: {e}"
            ) from e
        # Non-blocking, waited on with select(): a socket timeout would also apply to
        # each datagram of the drain loop below and stall it.
        self.sock.setblocking(False)
        self.describe = f"udp {addr[0]}:{port} (local port {self.sock.getsockname()[1]})"

    def read(self, timeout: float) -> list[bytes]:
        if not select.select([self.sock], [], [], timeout)[0]:
            return []
        out = []
        for _ in range(256):  # drain what queued up, without waiting
            try:
                out.append(self.sock.recv(2048))
            except (BlockingIOError, ConnectionRefusedError):  # refused: no board (yet)
                break
        return out

    def write(self, data: bytes) -> None:
        try:
            self.sock.send(data)
        except (ConnectionRefusedError, BlockingIOError):
            pass  # no board listening (yet), or a full queue: the watchdogs handle both

    def close(self) -> None:
        self.sock.close()


class SerialTransport:
    """A byte stream through pyserial (a USB-serial adapter, or a pty from the emulator)."""

    stream = True

    def __init__(self, port: str, baud_rate: int) -> None:
        import serial  # pyserial; imported here so a UDP-only install need not have it

        try:
            # Non-blocking, waited on with select() for the time read() is given.
            self.ser = serial.Serial(
                port, baud_rate, timeout=0, write_timeout=0.01, exclusive=True
            )
        except (serial.SerialException, OSError, ValueError) as e:
            raise StartupError(
                f"cannot open serial port '{port}' at {baud_rate} baud: {e} (is the board "
                "plugged in, and is your user in the 'dialout' group?)"
            ) from e
        self.ser.reset_input_buffer()  # drop whatever queued before we listened
        self.describe = f"serial {port} @ {baud_rate} baud"

    def read(self, timeout: float) -> list[bytes]:
        if not select.select([self.ser.fileno()], [], [], timeout)[0]:
            return []
        data = self.ser.read(self.ser.in_waiting or 1)
        return [data] if data else []

    def write(self, data: bytes) -> None:
        self.ser.write(data)

    def close(self) -> None:
        self.ser.close()


# --- the node ---------------------------------------------------------------------------


class DriverNode(Node):
    """The hardware driver. See the module docstring; parameters in ``docs/driver.md``."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._lock = threading.Lock()
        self._core: DriverCore | None = None  # None while parameters are being declared
        self.params = LiveParameters(self, self._validate, self._apply)
        self.params.declare_schema(SCHEMA)
        self.params.refuse_unknown_overrides()  # before the link to the board is opened
        conn = {p.name: self.params.get(p.name) for p in SCHEMA}
        config = DriverConfig(**{n: conn[n] for n in PARAMS_BY_NAME})  # type: ignore[arg-type]
        reason = config.validate()
        if reason:
            raise StartupError(reason)
        self._core = DriverCore(config, time.monotonic())

        if conn["transport"] == "udp":
            self._transport = UdpTransport(
                conn["udp_host"], conn["udp_port"], conn["udp_local_port"]
            )
        else:
            self._transport = SerialTransport(conn["serial_port"], conn["baud_rate"])
        self._receiver = Receiver(DEVICE_TO_HOST, stream=self._transport.stream)
        self._sender = Sender()
        self._sent_since_frame = False
        self._last_heartbeat = -math.inf
        self._read_errors = 0
        self._write_errors = 0
        self._last_io_error = ""
        self._diag_prev = (time.monotonic(), 0, 0, 0)
        # Not the node's logger, so not published on /rosout: a command gap comes when the
        # middleware may hold every publish of this process back (a participant joining),
        # and a log call waiting there would hold the GIL and stop the device thread.
        self._gap_log = get_logger(f"{self.get_logger().name}.command_gap")

        self._writer = JointStateWriter()
        self._pub = self.create_publisher(JointState, JOINT_STATES, CONTROL_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.create_subscription(Float64, FORCE_COMMAND, self._on_force, CONTROL_QOS)
        self.create_service(Trigger, "~/arm", self._srv(lambda c, t: c.arm(t)))
        self.create_service(Trigger, "~/disarm", self._srv(lambda c, t: c.disarm()))
        self.create_service(Trigger, "~/reset", self._srv(lambda c, t: c.reset(t)))
        self.create_service(
            Trigger, "~/emergency_stop", self._srv(lambda c, t: c.emergency_stop(t))
        )
        self.create_timer(1.0, self._publish_diagnostics)

        with self._lock:  # whatever a previous host left behind: 0 N, disarmed
            self._send(MotorCommand(0.0))
            self._send(Disarm())
        # The whole process, middleware threads included: the watchdog's clock starts when
        # the executor hands over a force_command, so a receive thread or an executor kept
        # waiting by other load would make a dead controller's last command look fresh.
        priority = conn["realtime_priority"]
        granted, self._rt_status = request_fifo_for_process(priority)
        if priority and not granted:
            self.get_logger().warning(self._rt_status)
        elif granted:
            self.get_logger().info(self._rt_status)
        # joint_states and /diagnostics leave from a thread of their own with the GIL
        # released: a publish that the middleware blocks (a new participant joining can
        # hold it for 333 ms) must not stop the device thread, which also needs the GIL.
        self._out = BackgroundPublisher("crane_driver_pub")  # inherits the scheduling
        self._publish_state = self._out.publisher(self._pub)
        self._publish_diag = self._out.publisher(self._diag_pub)
        self._stop = threading.Event()  # the device thread inherits the scheduling
        self._thread = threading.Thread(target=self._io_loop, name="crane_driver_io", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"driver on {self._transport.describe}: disarmed, sending 0 N; call ~/arm to drive"
        )

    # --- parameters ---------------------------------------------------------------------

    def _validate(self, values: dict[str, object]) -> str:
        """The rules beyond each value's own check (done by the schema): a link name not
        empty; the core's cross-checks and calibration-while-armed once it runs."""
        reason = check_connection({n: v for n, v in values.items() if n in CONNECTION_PARAMS})
        if reason or self._core is None:  # declaring: one name at a time
            return reason
        driver = {n: v for n, v in values.items() if n in PARAMS_BY_NAME}
        with self._lock:
            return self._core.check_update(driver)

    def _apply(self, values: dict[str, object]) -> None:
        driver = {n: v for n, v in values.items() if n in PARAMS_BY_NAME}
        if self._core is None or not driver:
            return
        with self._lock:
            self._core.set_config(replace(self._core.config, **driver))

    # --- device I/O (reader thread) -----------------------------------------------------

    def _io_loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._io_once()
            except Exception as e:  # a bug here must not leave an armed driver unwatched
                now = time.monotonic()
                with self._lock:
                    self._core.internal_error(now, f"reader thread: {e!r}")
                    self._after_change(now)
                    events = self._core.drain_events()
                self._log(events)
                self.get_logger().error(traceback.format_exc())
                time.sleep(0.1)

    def _io_once(self) -> None:
        """One read (<= READ_TIMEOUT), then everything the frames and the clock call for."""
        core = self._core
        with self._lock:
            wait = core.watchdog_deadline() - time.monotonic()
        try:
            # Wake at a watchdog deadline, not up to READ_TIMEOUT after it.
            chunks = self._transport.read(min(READ_TIMEOUT, max(MIN_WAIT, wait + DEADLINE_SLACK)))
        except Exception as e:  # a pulled USB cable, a closed socket: keep watching
            chunks = []
            self._read_errors += 1
            self._last_io_error = f"read: {e}"
            time.sleep(READ_TIMEOUT)
        now = time.monotonic()
        host_ns = self.get_clock().now().nanoseconds
        samples = []
        with self._lock:
            for data in chunks:
                for r in self._receiver.feed(data):
                    if isinstance(r.msg, DeviceState):
                        samples.append(core.on_device_state(r.msg, now, host_ns))
            core.tick(now)
            self._after_change(now)
            if samples:
                if not self._sent_since_frame:  # keep-alive: >= 1 command per batch read
                    self._send_force(core.wire_force(now))
                self._sent_since_frame = False
            if now - self._last_heartbeat >= HEARTBEAT_PERIOD:
                self._last_heartbeat = now
                self._send(Heartbeat(int(now * 1000)))
            events = core.drain_events()
        for s in samples:
            self._publish_state(
                self._writer.write(s.stamp_ns, s.x, s.x_dot, s.theta, s.theta_dot, s.force)
            )
        self._log(events)

    # --- executor callbacks -------------------------------------------------------------

    def _on_force(self, msg: Float64) -> None:
        now = time.monotonic()
        with self._lock:
            core = self._core
            core.on_force_command(msg.data, now)
            if core.mode is Mode.ARMED:
                self._send_force(core.wire_force(now))
            self._after_change(now)
            events = core.drain_events()
        self._log(events)

    def _srv(self, action):
        def handler(request, response):
            now = time.monotonic()
            with self._lock:
                ok, message = action(self._core, now)
                self._after_change(now)
                events = self._core.drain_events()
            self._log(events)
            response.success, response.message = ok, message
            return response

        return handler

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        with self._lock:
            core = self._core
            cc, lc = core.counters, self._receiver.counters
            mode, faults = core.mode, list(core.faults.values())
            status, sample, raw = core.status, core.sample, core.last_state
            last_frame, out = core.last_frame_time, core.out
            t0, frames0, cmds0, gaps0 = self._diag_prev
            cmd_gap, frame_gap = core.take_gaps()
            self._diag_prev = (now, cc.frames, cc.commands, cc.command_gaps)
            new_gaps, in_gap = cc.command_gaps - gaps0, core.in_command_gap
            values = {
                "mode": mode.value,
                "faults": core.fault_names(),
                "fault_reasons": "; ".join(f"{f.fault.value}: {f.reason}" for f in faults),
                "device_status": ", ".join(b.name for b in Status if b in status) or "none",
                "loop_rate_hz": f"{(cc.frames - frames0) / max(now - t0, 1e-9):.1f}",
                "command_rate_hz": f"{(cc.commands - cmds0) / max(now - t0, 1e-9):.1f}",
                "command_gap_max_ms": f"{1e3 * cmd_gap:.1f}",
                "frame_gap_max_ms": f"{1e3 * frame_gap:.1f}",
                "command_gaps": cc.command_gaps,
                "in_command_gap": "yes" if in_gap else "no",
                "device_frame_age_ms": "none"
                if last_frame is None
                else f"{1e3 * (now - last_frame):.1f}",
                "force_out_n": f"{out:.3f}",
                "applied_force_n": "none" if sample is None else f"{sample.force:.3f}",
                "x_m": "none" if sample is None else f"{sample.x:.5f}",
                "theta_rad": "none" if sample is None else f"{sample.theta:.5f}",
                "trolley_counts": "none" if raw is None else raw.trolley_counts,
                "swing_counts": "none" if raw is None else raw.swing_counts,
                "bad_checksums": lc.bad_checksum,
                "bad_headers": lc.bad_header,
                "bad_versions": lc.bad_version,
                "unknown_types": lc.unknown_type,
                "invalid_payloads": lc.invalid_payload,
                "garbage_bytes": lc.garbage_bytes,
                "dropped_frames": lc.dropped,
                "out_of_order_frames": lc.out_of_order,
                "sequence_restarts": lc.seq_restarts,
                "frames_ok": lc.frames_ok,
                "watchdog_trips": cc.watchdog_trips,
                "fault_trips": cc.fault_trips,
                "nonfinite_commands": cc.nonfinite_commands,
                "saturated_outputs": cc.saturated_outputs,
                "travel_blocked_outputs": cc.travel_blocked_outputs,
                "slew_limited_outputs": cc.slew_limited_outputs,
                "device_restarts": cc.device_restarts,
                "arms": cc.arms,
                "read_errors": self._read_errors,
                "write_errors": self._write_errors,
                "last_io_error": self._last_io_error or "none",
                "publish_dropped": self._out.dropped,
                "publish_errors": self._out.errors,
                "scheduling": self._rt_status,
            }
        if mode is Mode.FAULT:
            level, text = DiagnosticStatus.ERROR, f"fault: {values['faults']}"
        elif in_gap or new_gaps:
            level = DiagnosticStatus.WARN
            text = (
                f"{mode.value}, 0 N: no force_command for command_timeout"
                if in_gap
                else f"{mode.value}: {new_gaps} command gap(s) since the last report, 0 N in each"
            )
        elif last_frame is None:
            level, text = DiagnosticStatus.WARN, "no device frame yet"
        elif now - last_frame > core.config.device_timeout:
            level, text = DiagnosticStatus.WARN, "device frames stale"
        else:
            level, text = DiagnosticStatus.OK, mode.value
        st = DiagnosticStatus(
            level=level,
            name=f"{self.get_name()}: testbed",
            message=text,
            hardware_id=self._transport.describe,
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._publish_diag(arr)

    # --- sending (caller holds the lock) ------------------------------------------------

    def _send(self, msg: Message) -> None:
        _, data = self._sender.frame(msg)
        try:
            self._transport.write(data)
        except Exception as e:  # the watchdog on the board handles a link that is gone
            self._write_errors += 1
            self._last_io_error = f"write: {e}"

    def _send_force(self, wire_force: float) -> None:
        self._send(MotorCommand(wire_force))
        self._sent_since_frame = True

    def _after_change(self, now: float) -> None:
        """0 N at once after a fault or disarm; ARM / DISARM when the board disagrees."""
        core = self._core
        if core.take_zero_request():
            self._send_force(0.0)
        req = core.device_arm_request(now)
        if req is not None:
            self._send(Arm() if req else Disarm())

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
        if self._core is None or not hasattr(self, "_thread"):
            return
        with self._lock:
            self._core.disarm("driver shutting down")
            self._core.take_zero_request()
            for _ in range(SHUTDOWN_REPEATS):
                self._send_force(0.0)
                self._send(Disarm())
        self._stop_io()
        self.get_logger().info("driver stopped: 0 N and DISARM sent")

    def _stop_io(self) -> None:
        if not hasattr(self, "_thread"):
            return
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self._out.stop()  # before the publishers it uses are destroyed
        try:
            self._transport.close()
        except Exception:
            pass

    def destroy_node(self) -> None:
        self._stop_io()
        super().destroy_node()


main = main_for(DriverNode)
