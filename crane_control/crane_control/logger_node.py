"""The CSV logger node ``crane_logger`` (executable ``logger``): one row per control step.

A thin wrapper around :mod:`crane_control.csvlog`: it subscribes to ``controller_state``
(and, with ``plant_samples``, ``joint_states``) as raw CDR bytes, decodes them with the
contract's codec (the one the controller encodes with:
:mod:`crane_msgs_py.controller_state`; rclpy's message objects would cost more than the
whole logger), hands the values to :class:`~crane_control.csvlog.runlog.RunLog`, flushes it
from a timer, snapshots the parameters of the other nodes through their parameter services,
records ``/parameter_events`` and reports on ``/diagnostics`` (with the number of
controller_state publishers its reader has matched: ``record_publishers``).

Nothing is logged from the message callbacks: notes (lost records, a disk error) are
collected by the run log and reported from the flush timer. See ``docs/logger.md`` for the
parameters, the CSV format and the durability guarantees.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterEvent
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import qos_profile_parameter_events
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from crane_control.csvlog.files import RunFolderError, default_run_folder
from crane_control.csvlog.paramlog import ParamHistory, params_yaml
from crane_control.csvlog.runlog import RunLog
from crane_control.csvlog.settings import NODE_NAME, RECORD_PUBLISHERS_KEY, schema
from crane_control.laws import LAW_NAMES
from crane_msgs_py.cdr import joint_state_stamp
from crane_msgs_py.controller_state import CONTROLLER_STATE_HEADER, RecordDecoder
from crane_msgs_py.convert import stamp_to_seconds
from crane_msgs_py.qos import DIAGNOSTICS_QOS, LOGGING_QOS, RECORD_QOS
from crane_msgs_py.runtime.chores import Chores
from crane_msgs_py.runtime.executor import StartupError, run_nodes
from crane_msgs_py.runtime.params import LiveParameters
from crane_msgs_py.topics import (
    CONTROLLER_STATE,
    DIAGNOSTICS,
    JOINT_STATES,
    PARAMETER_EVENTS,
)

SNAPSHOT_POLL_S = 0.1
"""How often the parameter snapshot checks its pending requests [s]."""

SNAPSHOT_RETRY_S = 2.0
"""A parameter request without an answer after this long is sent again [s]."""

EVENT_LATENCY_S = 0.02
"""How long the logger's messages and timers may wait before their callbacks run [s]
(``event_latency_ns`` of :func:`crane_msgs_py.runtime.executor.run_nodes`; at most
``flush_period``). Nothing of the logger is urgent, and taking 2 x 20 records per wake-up
instead of one each saves ~2000 wake-ups of its main thread a second; the queues hold 1 s
(``LOGGING_QOS``, ``RECORD_QOS``). Measured in docs/performance.md."""


def _plain(v: object) -> object:
    """A parameter value as plain Python (lists, ints for bytes) for YAML and JSON."""
    if isinstance(v, bytes):
        return int.from_bytes(v, "little")
    if isinstance(v, (list, tuple)) or type(v).__name__ == "array":
        return [_plain(x) for x in v]
    return v


def _fqn(namespace: str, name: str) -> str:
    """Fully qualified node name, as ParameterEvent.node spells it."""
    if name.startswith("/"):
        return name
    return (namespace.rstrip("/") + "/" + name) if namespace != "/" else "/" + name


@dataclass
class _Remote:
    """One node whose parameters go into the snapshot."""

    name: str
    fqn: str
    client: AsyncParameterClient
    state: str = "wait"  # wait -> list -> get -> done
    future: object = None
    sent: float = 0.0
    names: list[str] = field(default_factory=list)


class CraneLogger(Node):
    """Writes the run folder: ``log.csv``, ``events.csv``, ``params.yaml``, ``summary.json``.

    Parameters: the schema of :mod:`crane_control.csvlog.settings` (all read-only: they
    shape the run folder, set them at start).
    """

    def __init__(self, flush_period: float | None = None, **kwargs) -> None:
        """``flush_period``: this instance's default of the parameter (the in-process
        bringup's; a params file or ``-p`` still sets it)."""
        super().__init__(NODE_NAME, **kwargs)
        self.params = LiveParameters(self, validate=lambda _v: "", apply=lambda _v: None)
        p = self.params
        p.declare_schema(schema(flush_period))
        p.refuse_unknown_overrides()  # before the run folder is created
        folder = str(p.get("output_dir")) or str(default_run_folder())
        try:
            self.log = RunLog(
                folder,
                CONTROLLER_STATE_HEADER,
                LAW_NAMES,
                float(p.get("duration")),
                plant_samples=bool(p.get("plant_samples")),
            )
        except RunFolderError as e:
            raise StartupError(str(e)) from e
        self._fsync_period = float(p.get("fsync_period"))
        self.event_latency_ns = round(min(EVENT_LATENCY_S, float(p.get("flush_period"))) * 1e9)
        # Callbacks run so far: run_nodes drains the queued events one at a time until
        # this stops moving (crane_msgs_py.runtime.executor.drain).
        self.events_handled = 0
        self._last_sync = time.monotonic()
        self._decoder = RecordDecoder()
        self._history = ParamHistory()
        self._last_diag_lost = 0
        self._error_reported = False
        self.record_publishers = 0  # controller_state publishers matched to our reader

        self._records_sub = self.create_subscription(
            Float64MultiArray, CONTROLLER_STATE, self._on_record, RECORD_QOS, raw=True
        )
        if p.get("plant_samples"):
            # the logger's deep queue (compatible with the plant's CONTROL_QOS publisher):
            # a depth-10 reader would drop samples in a 150 ms pause
            self.create_subscription(
                JointState, JOINT_STATES, self._on_sample, LOGGING_QOS, raw=True
            )
        self.create_subscription(
            ParameterEvent,
            PARAMETER_EVENTS,
            self._on_parameter_event,
            qos_profile_parameter_events,
        )
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        # On the steady clock: with use_sim_time a paused or slow simulation must not hold
        # back the flushing (durability is about wall time). The flush and the diagnostics
        # are chores: run_nodes runs them between the plant's steps.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.chores = Chores(self)
        self.chores.every(float(p.get("flush_period")), self._on_flush)
        self.chores.every(float(p.get("diagnostics_period")), self._publish_diagnostics)

        self._snapshot: dict[str, dict[str, object]] = {
            _fqn(self.get_namespace(), self.get_name()): {
                name: _plain(self.get_parameter(name).value)
                for name in self.list_parameters([], 0).names
            }
        }
        self._remotes: dict[str, _Remote] = {}
        for name in p.get("snapshot_nodes"):  # type: ignore[union-attr]
            name = str(name).strip()
            if not name or name == self.get_name():
                continue
            fqn = _fqn(self.get_namespace(), name)
            self._remotes[fqn] = _Remote(name, fqn, AsyncParameterClient(self, name))
        self._snapshot_deadline = time.monotonic() + float(p.get("snapshot_timeout"))
        self._snapshot_written = False
        self._snapshot_timer = self.create_timer(
            SNAPSHOT_POLL_S, self._snapshot_step, clock=steady
        )
        self.get_logger().info(
            f"logging to {self.log.folder} (flush every {p.get('flush_period')} s"
            + (f", finishing after {self.log.duration_s} s)" if self.log.duration_s else ")")
        )

    # -- for run_nodes --

    @property
    def snapshot_written(self) -> bool:
        """params.yaml is written (all of ``snapshot_nodes`` answered, or its timeout)."""
        return self._snapshot_written

    @property
    def finished(self) -> bool:
        """True once ``duration`` of records is logged: the runtime then stops the node."""
        return self.log.finished

    def on_shutdown(self) -> None:
        """Close the run folder; ``interrupted`` unless the logger finished by itself."""
        if not self._snapshot_written:
            self._write_snapshot()
        finished = self.log.finished
        s = self.log.close(
            interrupted=not finished, stop_reason="duration" if finished else "stopped"
        )
        self._report(self.log.take_notes())
        paired = s["records_without_plant_sample"]
        self.get_logger().info(
            f"closed {self.log.folder}: {s['rows_written']} rows, {s['lost_records']} lost "
            f"records, {s['plant_samples_without_record']} plant samples without a record, "
            + ("" if paired is None else f"{paired} records without a plant sample, ")
            + f"interrupted={s['interrupted']}"
        )
        if not s["plant_log_complete"]:
            self.get_logger().warning(str(s["plant_log_note"]))
        if "summary_error" in s:
            print(f"error: {s['summary_error']}", file=sys.stderr)

    # -- hot path: no logging, no I/O --

    def _on_record(self, buf: bytes) -> None:
        self.events_handled += 1
        try:
            labels, records = self._decoder.records(buf)  # one or a batch
        except ValueError as e:
            self.log.reject(str(e))
            return
        add = self.log.add_record
        for values in records:
            add(labels, values)

    def _on_sample(self, buf: bytes) -> None:
        self.events_handled += 1
        try:
            stamp = joint_state_stamp(buf)
        except ValueError:
            self.log.bad_sample()
            return
        self.log.add_sample(stamp)

    # -- timers --

    def _on_flush(self) -> None:
        self.events_handled += 1
        self.log.flush()
        if self._fsync_period > 0.0 and time.monotonic() - self._last_sync >= self._fsync_period:
            self._last_sync = time.monotonic()
            self.log.sync_soon()  # off this thread: in the bringup it is the control loop's
        notes = self.log.take_notes()
        if notes:
            self._report(notes)
        matched = self._records_sub.get_publisher_count()
        if matched != self.record_publishers:
            # reported at once: a script that starts the plant when the logger's reader is
            # matched (scripts/experiment) need not wait for the next period
            self.record_publishers = matched
            self._publish_diagnostics()

    def _report(self, notes: Sequence[tuple[str, str]]) -> None:
        log = self.get_logger()
        for level, msg in notes:
            if level == "error":
                log.error(msg)
            elif level == "warn":
                log.warning(msg)
            else:
                log.info(msg)
        if self.log.disk_error is not None and not self._error_reported:
            self._error_reported = True
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        self.events_handled += 1
        log = self.log
        s = log.summary(interrupted=False)
        lost = int(s["lost_records"])  # type: ignore[arg-type]
        if log.disk_error is not None:
            level, message = DiagnosticStatus.ERROR, f"logging stopped: {log.disk_error}"
        elif lost > self._last_diag_lost:
            level, message = DiagnosticStatus.WARN, f"{lost} records lost so far"
        elif log.malformed:
            level, message = DiagnosticStatus.WARN, f"malformed records: {log.malformed_reason}"
        else:
            level, message = DiagnosticStatus.OK, f"logging to {log.folder}"
        self._last_diag_lost = lost
        keys = (
            "rows_written",
            "lost_records",
            "gaps",
            "non_monotonic_dropped",
            "malformed_records",
            "plant_samples_without_record",
            "records_without_plant_sample",
            "rows_not_written",
            "output_dir",
        )
        status = DiagnosticStatus(
            level=level,
            name=f"{self.get_name()}: csv log",  # DIAGNOSTIC_NAME unless renamed
            message=message,
            hardware_id="",
            values=[KeyValue(key=k, value=str(s[k])) for k in keys if s[k] is not None]
            + [KeyValue(key=RECORD_PUBLISHERS_KEY, value=str(self.record_publishers))],
        )
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)

    # -- parameters: snapshot and events --

    def _snapshot_step(self) -> None:
        now = time.monotonic()
        for r in list(self._remotes.values()):
            if r.state == "wait":
                if r.client.services_are_ready():
                    r.state, r.sent = "list", now
                    r.future = r.client.list_parameters()
            elif r.future is not None and r.future.done():  # type: ignore[attr-defined]
                try:
                    result = r.future.result()  # type: ignore[attr-defined]
                except Exception:
                    result = None
                if result is None:
                    r.state, r.future = "wait", None
                elif r.state == "list":
                    r.names = list(result.result.names)
                    r.state, r.sent = "get", now
                    r.future = r.client.get_parameters(r.names)
                else:
                    values = {
                        n: _plain(parameter_value_to_python(v))
                        for n, v in zip(r.names, result.values, strict=False)
                    }
                    self._snapshot[r.fqn] = values
                    self._history.seed(r.fqn, values)
                    del self._remotes[r.fqn]
            elif now - r.sent > SNAPSHOT_RETRY_S:
                r.state, r.future = "wait", None
        if not self._remotes or now >= self._snapshot_deadline:
            self._write_snapshot()

    def _write_snapshot(self) -> None:
        self._snapshot_timer.cancel()
        self._snapshot_written = True
        missing = [r.name for r in self._remotes.values()]
        own = _fqn(self.get_namespace(), self.get_name())
        self._history.seed(own, self._snapshot[own])
        self.log.snapshot_nodes = sorted(self._snapshot)
        self.log.snapshot_missing = missing
        self.log.write_snapshot(
            params_yaml(self._snapshot, missing, when=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        )
        if missing:
            self.get_logger().warning(
                f"params.yaml has no parameters of {', '.join(missing)}: no answer"
            )

    def _on_parameter_event(self, msg: ParameterEvent) -> None:
        self.events_handled += 1

        def values(params) -> dict[str, object]:
            return {q.name: _plain(parameter_value_to_python(q.value)) for q in params}

        changes = self._history.changes(
            msg.node,
            values(msg.new_parameters),
            values(msg.changed_parameters),
            [q.name for q in msg.deleted_parameters],
        )
        self.log.add_parameter_event(stamp_to_seconds(msg.stamp), msg.node, changes)


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run crane_control logger``: 0 after a signal or ``duration``, 2 when the run
    folder cannot be created."""
    # With a file-size limit (ulimit -f) the kernel would kill the process with SIGXFSZ;
    # ignored, the write fails with EFBIG and is handled like a full disk.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    return run_nodes([CraneLogger], args if args is not None else sys.argv)


if __name__ == "__main__":
    sys.exit(main())
