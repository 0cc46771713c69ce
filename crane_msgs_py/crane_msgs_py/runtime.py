"""How every node of the suite runs: one events executor, signals handled by us.

Why not ``rclpy.spin``: on these wheels (rclpy 7.1.6) ``EventsExecutor.spin`` with no
timeout busy-loops, delivers nothing and ignores SIGINT/SIGTERM, so we loop on
``spin_once(timeout_sec=...)``. Why our own signal handlers: rclpy's default handler
shuts the context down first, which invalidates publishers, so a controller could not send
its last zero-force command. We install handlers that only set a flag; the loop then
ends, the node's ``on_shutdown()`` runs with the context still valid (the controller
publishes F = 0, the simulator and driver apply 0), and the process exits 0.

Why ``spin_once`` and not ``spin_until_future_complete`` on a never-done future with a
timeout (which stays in C++ for the whole timeout): measured with ``scripts/bench``
(docs/performance.md), the two cost the same CPU within the noise of this VM, and only
``spin_once`` gives the loop control after every callback, which the pacing of
:func:`run_nodes` needs: on these VMs a thread wake-up costs tens of microseconds of CPU,
and a deadline the loop waits for itself costs one, where an rclpy timer costs two (the
events executor's timer thread, then this one).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

SPIN_TIMEOUT_S = 0.05
"""Longest the executor waits for a callback before the loop looks at the stop flag [s]."""

CHECK_PERIOD_S = 0.01
"""The loop looks at the stop flag, ``rclpy.ok()`` and the nodes' ``finished`` at most
this often [s] (not after every callback: at 1 kHz those checks would cost more than the
callbacks' own bookkeeping). A stop request is noticed within about SPIN_TIMEOUT_S."""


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


def _take_pacers(nodes: Sequence[Node]) -> list[Callable[[int], int | None]]:
    """The pacing functions of the nodes that hand their pacing to the loop (see
    :func:`run_nodes`)."""
    pacers = []
    for n in nodes:
        take = getattr(n, "take_pacing", None)
        pace = take() if take is not None else None
        if pace is not None:
            pacers.append(pace)
    return pacers


def _spin(ex, nodes: Sequence[Node], stop: threading.Event) -> None:
    """The executor loop: one callback (or the pacing deadline, or the timeout) per turn."""
    pacers = _take_pacers(nodes)
    spin_once = ex.spin_once
    ok = rclpy.ok
    monotonic_ns = time.monotonic_ns
    check_ns = round(CHECK_PERIOD_S * 1e9)
    next_check = 0
    now = monotonic_ns()
    while True:
        timeout = SPIN_TIMEOUT_S
        for pace in pacers:
            wake = pace(now)
            if wake is not None:
                wait = (wake - now) * 1e-9
                if wait < timeout:
                    timeout = wait if wait > 0.0 else 0.0
        spin_once(timeout_sec=timeout)
        now = monotonic_ns()
        if now >= next_check:
            next_check = now + check_ns
            if stop.is_set() or not ok():
                return
            for n in nodes:
                if getattr(n, "finished", False):
                    return


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    args: Sequence[str] | None = None,
    executor: str = "events",
) -> int:
    """Create the nodes, spin them on one executor until SIGINT/SIGTERM, shut down cleanly.

    Each node may define ``on_shutdown()``: it is called before the node is destroyed,
    while publishing still works, in reverse creation order (the last node created stops
    first: with ``[logger, controller, plant]`` the plant publishes its final state, the
    controller its zero force, then the logger closes). A node whose attribute
    ``finished`` becomes true ends the loop (within :data:`CHECK_PERIOD_S`).

    A node may also hand its pacing to the loop: ``take_pacing()`` is called once before
    spinning and returns None (the node keeps its own timers) or ``pace(now_ns)``. The loop
    then calls ``pace`` with ``time.monotonic_ns()`` after every callback and when the time
    it returned (monotonic ns, or None for no wish) comes, waiting in the executor until
    then. A deadline met this way costs one wake-up of this thread, where an rclpy timer
    costs two (the events executor's timer thread, then this one).

    Returns the process exit status: 0 after a signal, 2 after a :class:`StartupError`
    (its message printed to stderr).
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
        _spin(ex, nodes, stop)
    except StartupError as e:
        print(f"error: {e}", file=sys.stderr)
        rc = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for n in reversed(nodes):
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
