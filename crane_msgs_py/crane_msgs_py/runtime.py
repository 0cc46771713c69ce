"""How every node of the suite runs: one events executor, signals handled by us.

Why not ``rclpy.spin``: on these wheels (rclpy 7.1.6) ``EventsExecutor.spin()`` without a
timeout busy-loops, delivers nothing and ignores SIGINT/SIGTERM, so we loop on
``spin_once(timeout_sec=...)``. Why our own signal handlers: rclpy's default handler
shuts the context down first, which invalidates publishers, so a controller could not send
its last zero-force command. We install handlers that only set a flag; the loop then
ends, the node's ``on_shutdown()`` runs with the context still valid (the controller
publishes F = 0, the simulator and driver apply 0), and the process exits 0.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

SPIN_TIMEOUT_S = 0.05
"""Longest a stop request waits for the executor loop to notice it [s]."""


class StartupError(Exception):
    """A node cannot start (bad configuration, unwritable path): message for the user."""


def make_executor(kind: str = "events", context=None):
    """The executor the suite uses: ``events`` (default, measured best at 1 kHz) or
    ``single`` (rclpy's SingleThreadedExecutor, for comparison)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor '{kind}': use 'events' or 'single'")


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    args: Sequence[str] | None = None,
    executor: str = "events",
) -> int:
    """Create the nodes, spin them on one executor until SIGINT/SIGTERM, shut down cleanly.

    Each node may define ``on_shutdown()``: it is called (in order) before the node is
    destroyed, while publishing still works. Returns the process exit status: 0 after a
    signal, 2 after a :class:`StartupError` (its message printed to stderr).
    """
    stop = threading.Event()

    def _request_stop(signum, frame):
        stop.set()

    rclpy.init(
        args=list(args) if args is not None else None,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    previous = {s: signal.signal(s, _request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes: list[Node] = []
    rc = 0
    try:
        for f in factories:
            nodes.append(f())
        ex = make_executor(executor)
        for n in nodes:
            ex.add_node(n)
        while not stop.is_set() and rclpy.ok():
            ex.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            if any(getattr(n, "finished", False) for n in nodes):
                break
    except StartupError as e:
        print(f"error: {e}", file=sys.stderr)
        rc = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for n in nodes:
            hook = getattr(n, "on_shutdown", None)
            if hook is not None:
                try:
                    hook()
                except Exception as e:  # shutdown must go on for the other nodes
                    print(f"error in {n.get_name()}.on_shutdown: {e}", file=sys.stderr)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        for s, h in previous.items():
            signal.signal(s, h)
    return rc


def main_for(factory: Callable[[], Node]) -> Callable[[Sequence[str] | None], int]:
    """Build a console-script ``main(args=None)`` for one node class or factory."""

    def main(args: Sequence[str] | None = None) -> int:
        return run_nodes([factory], args if args is not None else sys.argv)

    return main
