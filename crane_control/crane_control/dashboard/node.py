"""The dashboard node ``crane_dashboard`` (executable ``dashboard``): the page's ROS side.

It keeps out of the 1 kHz loop's way: ``controller_state`` is a polled subscription (no
callback: the executor is not woken by it), taken as raw bytes at ``rate``; the newest
record is decoded with the contract's codec and hands the JSON to the
server's thread (:mod:`crane_control.dashboard.server`), which sends it to each page without
ever blocking this thread. Every parameter change a page asks for goes through the target
node's own ``set_parameters`` service, every button through its Trigger service; requests
come from the server's thread through a queue and every answer is polled here, so nothing
waits on the executor. Wire format: docs/dashboard.md.
"""

from __future__ import annotations

import queue
import sys
import time
from collections.abc import Sequence
from importlib import resources

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterEvent
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_parameter_events,
)
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from crane_control.dashboard.protocol import clean, coerce_value, dumps, state_message
from crane_control.dashboard.remotes import Remote, fqn, trigger_services
from crane_control.dashboard.server import DashboardServer
from crane_control.dashboard.settings import CRANE_NODES, LOOPBACK_HOSTS, NODE_NAME, SCHEMA
from crane_control.laws import LAW_NAMES
from crane_msgs_py.controller_state import RecordDecoder
from crane_msgs_py.qos import DIAGNOSTICS_QOS
from crane_msgs_py.runtime.executor import PolledSubscription, StartupError, run_nodes
from crane_msgs_py.runtime.params import LiveParameters
from crane_msgs_py.topics import CONTROLLER_STATE, DIAGNOSTICS, PARAMETER_EVENTS

EVENT_LATENCY_S = 0.01
"""How long the dashboard's events may wait before their callbacks run [s]: nothing of the
page is urgent, and 1000 controller_state records a second then cost ~100 wake-ups of this
thread, not 1000."""

DIAGNOSTICS_PERIOD_S = 0.5
"""The page's diagnostics are sent at most this often [s]."""

DIAGNOSTICS_STALE_S = 5.0
"""A status not repeated for this long is shown STALE (level 3): its node may be gone [s]."""

STALE = 3

REQUEST_TIMEOUT_S = 5.0
"""A set or a service call without an answer after this long is reported as failed [s]."""

RECORDS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""controller_state for the page: only the newest record counts, so a short queue (the
publisher's is RECORD_QOS, reliable: a reliable reader matches it)."""


class RawPolledSubscription(PolledSubscription):
    """A :class:`PolledSubscription` whose messages are taken as serialised bytes."""

    def take_raw(self) -> bytes | None:
        got = self._sub.handle.take_message(self._type, True)
        return None if got is None else got[0]


STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/dashboard.js": ("dashboard.js", "text/javascript; charset=utf-8"),
    "/dashboard.css": ("dashboard.css", "text/css; charset=utf-8"),
    "/favicon.svg": ("favicon.svg", "image/svg+xml"),
}


def load_static() -> dict[str, tuple[bytes, str]]:
    """The page's files, read once from the package: the server never touches the disk."""
    folder = resources.files("crane_control.dashboard") / "static"
    return {path: ((folder / name).read_bytes(), ctype) for path, (name, ctype) in STATIC.items()}


class DashboardNode(Node):
    """Serves the dashboard page and connects it to the crane nodes on the graph."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.params = LiveParameters(self, validate=lambda _v: "", apply=lambda _v: None)
        p = self.params
        p.declare_schema(SCHEMA)
        p.refuse_unknown_overrides()
        host, port = str(p.get("host")), int(p.get("port"))  # type: ignore[arg-type]
        self.event_latency_ns = round(EVENT_LATENCY_S * 1e9)
        self.events_handled = 0
        self.records = 0
        self.bad_records = 0
        self._latest: bytes | None = None
        self._sent_buf: bytes | None = None
        self._decoder = RecordDecoder()
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._pending: list[tuple[object, float, int, dict, str]] = []
        self._remotes: dict[str, Remote] = {}
        self._triggers: dict[str, object] = {}
        self._diag: dict[str, dict] = {}
        self._diag_dirty = False
        self._diag_sent = 0.0
        self._graph_period = float(p.get("graph_period"))  # type: ignore[arg-type]
        self._next_graph = 0.0

        self.server = DashboardServer(host, port, load_static(), self._on_request)
        try:
            self.server.start()
        except OSError as e:
            raise StartupError(str(e)) from e
        url = f"http://{host if ':' not in host else f'[{host}]'}:{self.server.port}/"
        if host not in LOOPBACK_HOSTS:
            self.get_logger().warning(
                f"serving on {host}, not the loopback: anyone who can reach {url} can change "
                "every crane parameter and press every button (there is no login)"
            )
        self.get_logger().info(f"dashboard on {url}")
        self.server.broadcast(
            dumps({"type": "hello", "node": self.get_fully_qualified_name(), "url": url}),
            sticky="hello",
        )

        # Polled, not a callback: the executor never hears of the 1000 records a second;
        # the tick takes what queued and keeps the newest (docs/dashboard.md, "Cost").
        self._records_sub = RawPolledSubscription(
            self, Float64MultiArray, CONTROLLER_STATE, RECORDS_QOS
        )
        self.create_subscription(
            DiagnosticArray, DIAGNOSTICS, self._on_diagnostics, DIAGNOSTICS_QOS
        )
        events_qos = qos_profile_parameter_events
        self.create_subscription(
            ParameterEvent, PARAMETER_EVENTS, self._on_parameter_event, events_qos
        )
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / float(p.get("rate")), self._on_tick, clock=steady)  # type: ignore[arg-type]

    def on_shutdown(self) -> None:
        self.server.stop()
        self._records_sub.destroy()

    # -- callbacks: no work beyond keeping what came --

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.events_handled += 1
        for st in msg.status:
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            self._diag[st.name] = {
                "name": st.name,
                "node": st.name.split(":", 1)[0].strip(),
                "level": level,
                "message": st.message,
                "received": time.monotonic(),
            }
        self._diag_dirty = True

    def _on_parameter_event(self, msg: ParameterEvent) -> None:
        self.events_handled += 1
        r = self._remotes.get(msg.node)
        if r is None or not r.loaded:
            return
        for q in [*msg.new_parameters, *msg.changed_parameters]:
            e = r.entries.get(q.name)
            if e is None:  # a new declaration: the table is fetched again
                r.restart()
                continue
            self._set_value(r, q.name, parameter_value_to_python(q.value))

    def _on_request(self, client: int, request: dict) -> None:
        """From the server's thread: only queued."""
        self._requests.put((client, request))

    # -- the tick, at ``rate`` --

    def _on_tick(self) -> None:
        self.events_handled += 1
        now = time.monotonic()
        take = self._records_sub.take_raw
        while (got := take()) is not None:
            self.records += 1
            self._latest = got
        buf = self._latest
        if buf is not None and buf is not self._sent_buf and self.server.clients:
            self._sent_buf = buf
            try:
                labels, values = self._decoder.decode(buf)
                text = dumps(state_message(labels, values, LAW_NAMES))
            except ValueError:
                self.bad_records += 1
            else:
                self.server.broadcast(text, latest="state")
        if now >= self._next_graph:
            self._next_graph = now + self._graph_period
            self._look_at_graph()
        for r in self._remotes.values():
            if r.online and r.step(now):
                self.server.broadcast(dumps(r.table()), sticky="parameters:" + r.fqn)
        while True:
            try:
                client, request = self._requests.get_nowait()
            except queue.Empty:
                break
            self._handle(client, request, now)
        self._poll_pending(now)
        stale = any(
            now - d["received"] > DIAGNOSTICS_STALE_S and d["level"] != STALE
            for d in self._diag.values()
        )
        if (self._diag_dirty or stale) and now - self._diag_sent >= DIAGNOSTICS_PERIOD_S:
            self._diag_dirty, self._diag_sent = False, now
            status = []
            for k in sorted(self._diag):
                d = self._diag[k]
                if now - d["received"] > DIAGNOSTICS_STALE_S and d["level"] != STALE:
                    d["level"] = STALE
                    d["message"] = f"no status for {DIAGNOSTICS_STALE_S:g} s; last: {d['message']}"
                status.append({k: v for k, v in d.items() if k != "received"})
            self.server.broadcast(
                dumps({"type": "diagnostics", "status": status}), sticky="diagnostics"
            )

    def _look_at_graph(self) -> None:
        present = {
            fqn(ns, name): (name, ns)
            for name, ns in self.get_node_names_and_namespaces()
            if name in CRANE_NODES
        }
        changed = False
        for key, (name, ns) in present.items():
            r = self._remotes.get(key)
            if r is None:
                r = self._remotes[key] = Remote(key, name, ns, AsyncParameterClient(self, key))
                changed = True
            elif not r.online:
                r.online, changed = True, True
                r.restart()
            services = trigger_services(self, r)
            if services != r.services:
                r.services, changed = services, True
        for key, r in self._remotes.items():
            if key not in present and r.online:
                r.online, changed = False, True
        if changed:
            nodes = [
                {"node": r.fqn, "online": r.online, "services": r.services}
                for r in sorted(self._remotes.values(), key=lambda r: r.fqn)
            ]
            self.server.broadcast(dumps({"type": "graph", "nodes": nodes}), sticky="graph")

    # -- requests --

    def _reply(self, client: int, msg: dict, request: dict) -> None:
        if "id" in request:
            msg["id"] = request["id"]
        self.server.send_to(client, dumps(msg))

    def _remote(self, name: str) -> tuple[Remote | None, str]:
        r = self._remotes.get(name)
        if r is None:
            known = ", ".join(sorted(self._remotes)) or "none yet"
            return None, f"unknown node {name!r}: the page reaches only crane nodes ({known})"
        if not r.online:
            return None, f"{name} is not on the graph now"
        return r, ""

    def _handle(self, client: int, req: dict, now: float) -> None:
        kind = req["type"]
        if kind == "refresh":
            for r in self._remotes.values():
                r.restart()
            return
        r, reason = self._remote(str(req["node"]))
        if kind == "set_parameter":
            name = str(req["name"])
            result = {"type": "parameter_result", "node": req["node"], "name": name}
            e = r.entries.get(name) if r is not None else None
            if r is not None and e is None:
                reason = f"{r.fqn} has no parameter {name!r}" + (
                    "" if r.loaded else " (its parameters are still being fetched)"
                )
            value = None
            if e is not None:
                value, reason = coerce_value(str(e["type"]), req["value"])
            if reason:
                self._reply(client, {**result, "successful": False, "reason": reason}, req)
                return
            param = Parameter(name, Parameter.Type(TYPE_IDS[str(e["type"])]), value)
            fut = r.client.set_parameters([param])
            self._pending.append((fut, now, client, req, "set"))
            return
        service = str(req["service"])
        result = {"type": "service_result", "node": req["node"], "service": service}
        if r is not None and service not in r.services:
            reason = f"{r.fqn} has no Trigger service {service!r} (it has: {r.services})"
        if reason:
            self._reply(client, {**result, "successful": False, "message": reason}, req)
            return
        full = f"{r.fqn}/{service}"
        cli = self._triggers.get(full)
        if cli is None:
            cli = self._triggers[full] = self.create_client(Trigger, full)
        if not cli.service_is_ready():
            self._reply(
                client, {**result, "successful": False, "message": f"{full} is not ready"}, req
            )
            return
        self._pending.append((cli.call_async(Trigger.Request()), now, client, req, "call"))

    def _poll_pending(self, now: float) -> None:
        keep = []
        for item in self._pending:
            fut, sent, client, req, kind = item
            if not fut.done():
                if now - sent > REQUEST_TIMEOUT_S:
                    fut.cancel()
                    self._finish(client, req, kind, None, "no answer")
                else:
                    keep.append(item)
                continue
            try:
                self._finish(client, req, kind, fut.result(), "")
            except Exception as e:
                self._finish(client, req, kind, None, f"failed: {e}")
        self._pending = keep

    def _finish(self, client: int, req: dict, kind: str, response, error: str) -> None:
        node = str(req["node"])
        if kind == "call":
            ok = bool(response.success) if response is not None else False
            message = response.message if response is not None else f"{node}: {error}"
            msg = {"type": "service_result", "node": node, "service": req["service"]}
            self._reply(client, {**msg, "successful": ok, "message": message}, req)
            return
        name = str(req["name"])
        if response is not None and response.results:
            ok, reason = bool(response.results[0].successful), response.results[0].reason
        else:
            ok, reason = False, f"{node}: {error or 'empty answer'}"
        r = self._remotes.get(node)
        if kind == "get":
            if response is not None and response.values and r is not None:
                self._set_value(r, name, parameter_value_to_python(response.values[0]))
            return
        kept = r.entries[name]["value"] if r is not None and name in r.entries else None
        if r is not None and r.online:
            # what the node keeps now, fetched, so every page snaps to it
            fut = r.client.get_parameters([name])
            self._pending.append((fut, time.monotonic(), client, req, "get"))
        msg = {"type": "parameter_result", "node": node, "name": name, "successful": ok}
        self._reply(client, {**msg, "reason": reason, "value": kept}, req)

    def _set_value(self, r: Remote, name: str, value: object) -> None:
        e = r.entries.get(name)
        if e is None:
            return
        e["value"] = clean(value)
        self.server.broadcast(
            dumps({"type": "parameter_value", "node": r.fqn, "name": name, "value": e["value"]})
        )
        self.server.remember("parameters:" + r.fqn, dumps(r.table()))


TYPE_IDS = {"bool": 1, "int": 2, "double": 3, "string": 4, "byte_array": 5, "bool_array": 6}
TYPE_IDS.update({"int_array": 7, "double_array": 8, "string_array": 9})


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run crane_control dashboard``: 0 after a signal, 2 on a bad parameter or a
    port that cannot be bound."""
    return run_nodes([DashboardNode], args if args is not None else sys.argv)


if __name__ == "__main__":
    sys.exit(main())
