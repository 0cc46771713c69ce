"""What a script sees of the ROS graph: whether the suite's nodes are up and matched, and
whether another run's nodes are already on the domain (rclpy, imported when used)."""

from __future__ import annotations

import time
from collections.abc import Callable

from crane_control.csvlog.settings import DIAGNOSTIC_NAME, RECORD_PUBLISHERS_KEY
from crane_control.tools.procs import Proc, ended
from crane_control.tools.service_call import one_attempt
from crane_msgs_py.topics import CONTROLLER_STATE, DIAGNOSTICS, FORCE_COMMAND, JOINT_STATES

DISCOVERY_WINDOW_S = 4.0
"""How long the graph is watched for crane nodes before anything starts [s]. A node
already on the domain becomes visible to a new participant only when it next announces
itself, and Fast DDS announces every 3 s (measured: docs/safety.md); the last second is
for a loaded machine's pauses and for the endpoints that follow."""

NAMES_SETTLE_S = 0.5
"""After a first sight of a crane node, how much longer to watch for the names [s]."""

NAMES_WAIT_S = 3.0
"""How long, at most, to wait for the names of endpoints seen before their node [s]:
rclpy reports such an endpoint's node as ``_NODE_NAME_UNKNOWN_`` until the node's own
announcement is in (seconds on a loaded machine)."""

UNKNOWN = "_NODE_NAME_UNKNOWN_"

MATCH_SETTLE_S = 0.5
"""After one side sees the other matched, how long the readers' own matching is given [s]:
a volatile reader that matches later misses what was sent before."""

CRANE_NODES = ("crane_sim", "crane_controller", "crane_logger", "crane_driver")
"""Node names of the suite: one of them on the domain means another run is there."""


def graph_ready(node) -> bool:
    """Whether ``node`` sees the controller's controller_state publisher, joint_states
    subscription and force_command publisher, and the logger's controller_state
    subscription on the ROS graph."""
    return (
        node.count_publishers("/" + CONTROLLER_STATE) >= 1
        and node.count_subscribers("/" + CONTROLLER_STATE) >= 1
        and node.count_subscribers("/" + JOINT_STATES) >= 1
        and node.count_publishers("/" + FORCE_COMMAND) >= 1
    )


def crane_nodes_seen(node) -> list[str]:
    """What of a crane run ``node`` sees on the graph: the suite's nodes by name, and any
    other node with a publisher or subscription on joint_states, force_command or
    controller_state (in any namespace)."""
    own = node.get_fully_qualified_name()

    def fq(ns: str, name: str) -> str:
        return ns.rstrip("/") + "/" + name

    found = [
        fq(ns, name)
        for name, ns in node.get_node_names_and_namespaces()
        if name in CRANE_NODES and fq(ns, name) != own
    ]
    topics = (JOINT_STATES, FORCE_COMMAND, CONTROLLER_STATE)
    for topic, _ in node.get_topic_names_and_types():
        if topic.rsplit("/", 1)[-1] not in topics:
            continue
        for kind, infos in (
            ("publisher", node.get_publishers_info_by_topic(topic)),
            ("subscriber", node.get_subscriptions_info_by_topic(topic)),
        ):
            for info in infos:
                who = fq(info.node_namespace, info.node_name)
                if who != own and who not in found:
                    found.append(f"{who} ({kind} of {topic})")
    return found


class Graph:
    """This process's view of the ROS graph: one node in a context of its own, with
    rclpy's signal handlers left out (Ctrl-C stays a KeyboardInterrupt here)."""

    def __init__(self, node_name: str = "experiment_runner") -> None:
        import rclpy
        import rclpy.context
        import rclpy.executors
        from rclpy.signals import SignalHandlerOptions

        self._ctx = rclpy.context.Context()
        rclpy.init(context=self._ctx, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(node_name, context=self._ctx, start_parameter_services=False)
        self._ex = rclpy.executors.SingleThreadedExecutor(context=self._ctx)
        self._ex.add_node(self.node)
        self.logger_matched = 0
        """controller_state publishers the logger's reader has matched, as it last said."""
        from diagnostic_msgs.msg import DiagnosticArray

        from crane_msgs_py.qos import DIAGNOSTICS_QOS

        self.node.create_subscription(
            DiagnosticArray, DIAGNOSTICS, self._on_diagnostics, DIAGNOSTICS_QOS
        )

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == DIAGNOSTIC_NAME:
                for kv in status.values:
                    if kv.key == RECORD_PUBLISHERS_KEY:
                        self.logger_matched = int(kv.value)

    def spin(self, seconds: float) -> None:
        self._ex.spin_once(timeout_sec=seconds)

    def crane_nodes(self, window: float) -> list[str]:
        """:func:`crane_nodes_seen` after watching the graph for ``window`` seconds (less
        when something is seen earlier)."""
        deadline = time.monotonic() + window
        while True:
            found = crane_nodes_seen(self.node)
            if found:
                # an endpoint can be seen before its node's name: a moment for the names
                time.sleep(NAMES_SETTLE_S)
                named = time.monotonic() + NAMES_WAIT_S
                while True:
                    found = crane_nodes_seen(self.node) or found
                    if not any(UNKNOWN in f for f in found) or time.monotonic() >= named:
                        return found
                    time.sleep(0.05)
            if time.monotonic() >= deadline:
                return found
            time.sleep(0.05)  # the graph is updated by the middleware's own threads

    def trigger(self, service: str, timeout: float, gone: Callable[[], str]) -> str:
        """Call the std_srvs/Trigger ``service`` of an idempotent kind (``/crane_sim/start``),
        asked again while no response comes (:func:`.service_call.one_attempt`); "" once
        it succeeded, else the reason (``gone()``'s, when it names one while waiting: a
        process that ended)."""
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, service)
        deadline = time.monotonic() + timeout
        try:
            while not client.service_is_ready():
                why = gone()
                if why:
                    return why
                if time.monotonic() >= deadline:
                    return f"{service} did not appear within {timeout:.0f} s"
                self.spin(0.05)
            while time.monotonic() < deadline:
                r = one_attempt(client, Trigger.Request(), deadline, lambda: self.spin(0.02))
                if r is not None:
                    return "" if r.success else f"{service} refused: {r.message}"
                why = gone()
                if why:
                    return why
            return f"{service} did not answer within {timeout:.0f} s"
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self._ctx.try_shutdown()


def wait_for_graph(graph: Graph, procs: list[Proc], timeout: float) -> str:
    """Wait until this process sees the controller's endpoints and the logger's
    controller_state subscription on the graph, and the logger says on /diagnostics that
    its reader has matched the controller's records; "" then, else the reason.

    The plant starts only then, so that under load (discovery can take seconds) the first
    records are not sent before the logger's reader is matched: a lost first record would
    shift a lock-step log against the pure model. The graph alone is not enough: what this
    process sees says nothing of when the logger's reader and the controller's writer
    match each other (measured under load: 2 s later).
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if graph_ready(graph.node) and graph.logger_matched >= 1:
            return ""
        why = ended(procs)
        if why:
            return why
        graph.spin(0.05)
    if graph_ready(graph.node):
        return (
            f"the logger did not report its reader matched to the controller's records "
            f"within {timeout:.0f} s (its /diagnostics status, key {RECORD_PUBLISHERS_KEY})"
        )
    return f"the logger and the controller did not appear within {timeout:.0f} s"
