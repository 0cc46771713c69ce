"""The driver's end of the link to the board: framing, the lock, and the device thread.

Device I/O runs in one thread (:meth:`DeviceLink.start`) that blocks in ``read`` for at
most :data:`READ_TIMEOUT` and, per device frame, updates the core, runs the watchdog, sends
the keep-alive command and hands the sample over for publishing. So the safety path (a
frame arrives or the read times out -> watchdog -> 0 N on the wire) does not wait for the
executor, and a stalled executor, which stops ``force_command`` from being delivered, trips
the command watchdog instead of freezing the last force. The executor's callbacks (a
``force_command``, a service, a parameter, /diagnostics) take the same :attr:`DeviceLink.lock`,
which serialises the core and the sender, so frames leave in decision order. A polled
non-blocking socket in a 1 kHz timer would tie the watchdog to the executor, the very
thing that may be stalled.

Every decision about force is :class:`~crane_control.driver_core.DriverCore`'s; this
module moves its decisions onto the wire. No rclpy: the node passes in what to do with a
sample and with the core's events (:class:`Outlets`).
"""

from __future__ import annotations

import math
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, TypeVar

from crane_control.driver_core import DriverCore, Sample
from crane_control.driver_faults import Mode
from crane_sim import testbed_protocol as wire
from crane_sim.testbed_link import Receiver, Sender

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

T = TypeVar("T")


class Transport(Protocol):
    """What the device thread needs of a link (:mod:`crane_control.driver_transport`)."""

    stream: bool  # a byte stream (serial: the decoder finds the frames) or one frame per datagram
    describe: str  # for the log and /diagnostics' hardware_id

    def read(self, timeout: float) -> list[bytes]: ...
    def write(self, data: bytes) -> None: ...
    def close(self) -> None: ...


@dataclass(frozen=True, slots=True)
class Outlets:
    """Where the link's output goes (the node's publisher and log)."""

    publish: Callable[[list[Sample]], None]  # the samples of one read, in order
    log: Callable[[list[str]], None]  # the core's events (FAULT..., a command gap, ...)
    error: Callable[[str], None]  # a traceback of the device thread
    stamp_ns: Callable[[], int]  # the clock that stamps the samples [ns]


class DeviceLink:
    """The transport, the frame decoder and encoder, and the device thread around ``core``.

    The I/O counters (:attr:`read_errors`, :attr:`write_errors`, :attr:`last_io_error`)
    and :attr:`receiver`'s link counters are for /diagnostics; read them holding
    :attr:`lock`.
    """

    def __init__(self, core: DriverCore, transport: Transport, outlets: Outlets) -> None:
        self.core = core
        self.transport = transport
        self.lock = threading.Lock()
        self.receiver = Receiver(wire.DEVICE_TO_HOST, stream=transport.stream)
        self.read_errors = 0
        self.write_errors = 0
        self.last_io_error = ""
        self._out = outlets
        self._sender = Sender()
        self._sent_since_frame = False
        self._last_heartbeat = -math.inf
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- the executor's side --------------------------------------------------------------

    def act(self, action: Callable[[DriverCore, float], T]) -> T:
        """``action(core, now)`` under the lock, then what it calls for on the wire (0 N,
        ARM / DISARM) and its events to the log. Returns what ``action`` returned."""
        now = time.monotonic()
        with self.lock:
            result = action(self.core, now)
            self._after_change(now)
            events = self.core.drain_events()
        self._out.log(events)
        return result

    def command(self, force: float) -> None:
        """A ``force_command``: to the core, and while armed to the board at once (one
        period less loop delay than waiting for the next frame)."""

        def forward(core: DriverCore, now: float) -> None:
            core.on_force_command(force, now)
            if core.mode is Mode.ARMED:
                self._send_force(core.wire_force(now))

        self.act(forward)

    def reset_board(self) -> None:
        """0 N and DISARM, whatever a previous host left behind."""
        with self.lock:
            self._send(wire.MotorCommand(0.0))
            self._send(wire.Disarm())

    # --- the device thread ----------------------------------------------------------------

    def start(self) -> None:
        """Start the device thread (it inherits the calling thread's scheduling)."""
        self._thread = threading.Thread(target=self._io_loop, name="crane_driver_io", daemon=True)
        self._thread.start()

    def _io_loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.io_once()
            except Exception as e:  # a bug here must not leave an armed driver unwatched
                reason = f"reader thread: {e!r}"
                self.act(lambda core, now, why=reason: core.internal_error(now, why))
                self._out.error(traceback.format_exc())
                time.sleep(0.1)

    def io_once(self) -> None:
        """One read (<= READ_TIMEOUT), then everything the frames and the clock call for."""
        core = self.core
        with self.lock:
            wait = core.watchdog_deadline() - time.monotonic()
        try:
            # Wake at a watchdog deadline, not up to READ_TIMEOUT after it.
            chunks = self.transport.read(min(READ_TIMEOUT, max(MIN_WAIT, wait + DEADLINE_SLACK)))
        except Exception as e:  # a pulled USB cable, a closed socket: keep watching
            chunks = []
            self.read_errors += 1
            self.last_io_error = f"read: {e}"
            time.sleep(READ_TIMEOUT)
        now = time.monotonic()
        stamp = self._out.stamp_ns()
        samples = []
        with self.lock:
            for data in chunks:
                for r in self.receiver.feed(data):
                    if isinstance(r.msg, wire.DeviceState):
                        samples.append(core.on_device_state(r.msg, now, stamp))
            core.tick(now)
            self._after_change(now)
            if samples:
                if not self._sent_since_frame:  # keep-alive: >= 1 command per batch read
                    self._send_force(core.wire_force(now))
                self._sent_since_frame = False
            if now - self._last_heartbeat >= HEARTBEAT_PERIOD:
                self._last_heartbeat = now
                self._send(wire.Heartbeat(int(now * 1000)))
            events = core.drain_events()
        if samples:
            self._out.publish(samples)
        self._out.log(events)

    # --- sending (caller holds the lock) --------------------------------------------------

    def _send(self, msg: wire.Message) -> None:
        _, data = self._sender.frame(msg)
        try:
            self.transport.write(data)
        except Exception as e:  # the watchdog on the board handles a link that is gone
            self.write_errors += 1
            self.last_io_error = f"write: {e}"

    def _send_force(self, wire_force: float) -> None:
        self._send(wire.MotorCommand(wire_force))
        self._sent_since_frame = True

    def _after_change(self, now: float) -> None:
        """0 N at once after a fault or disarm; ARM / DISARM when the board disagrees."""
        core = self.core
        if core.take_zero_request():
            self._send_force(0.0)
        req = core.device_arm_request(now)
        if req is not None:
            self._send(wire.Arm() if req else wire.Disarm())

    # --- life cycle -----------------------------------------------------------------------

    def shut_down(self, reason: str) -> None:
        """Disarm the core, send 0 N + DISARM :data:`SHUTDOWN_REPEATS` times, then stop."""
        with self.lock:
            self.core.disarm(reason)
            self.core.take_zero_request()
            for _ in range(SHUTDOWN_REPEATS):
                self._send_force(0.0)
                self._send(wire.Disarm())
        self.stop()

    def stop(self) -> None:
        """Stop the device thread (if started) and close the transport; idempotent."""
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=1.0)
        try:
            self.transport.close()
        except Exception:
            pass
