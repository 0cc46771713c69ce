"""How every node of the suite runs: one events executor, signals handled by us.

Why not ``rclpy.spin``: on these wheels (rclpy 7.1.6) ``EventsExecutor.spin`` with no
timeout busy-loops, delivers nothing and ignores SIGINT/SIGTERM, so we loop on
``spin_once(timeout_sec=...)``. Why our own signal handlers: rclpy's default handler
shuts the context down first, which invalidates publishers, so a controller could not send
its last zero-force command. We install handlers that only set a flag; the loop then
ends, the node's ``on_shutdown()`` runs with the context still valid (the controller
publishes F = 0, the simulator and driver apply 0), and the process exits 0.

Why the loop and not ``spin_until_future_complete`` on a never-done future with a
timeout: the loop paces nodes that hand it their deadlines (:func:`run_nodes`), and it
can let events wait. On these VMs a thread that blocks and is woken costs 40-140 us of
CPU (docs/performance.md), far more than any callback of the suite, so what a node costs
is mostly how often its threads wake. Two rules follow:

- a deadline the loop waits for itself costs one wake-up of this thread, where an rclpy
  timer costs two (the events executor's timer thread, then this one);
- when every node of the executor says its events may wait (:func:`run_nodes`:
  ``event_latency_ns``), the loop sleeps instead of waiting in the executor, so events
  that arrive meanwhile are only queued (no wake-up), and then runs every queued callback
  in one go (the logger; the simulator for everything but its commands, which it takes
  itself at each step from a :class:`PolledSubscription`, with their reception stamps).

How the queued callbacks are run (:func:`drain`): one ``spin_once(timeout_sec=0.0)`` at a
time, not one ``spin_until_future_complete(never_done_future, 0.0)``, which runs them all
in one call but leaks: in these wheels each call of the events executor's
``spin_until_future_complete`` or ``spin_once_until_future_complete`` keeps ~31 bytes,
``spin_once`` nothing (docs/performance.md, change 9).
"""

from __future__ import annotations

import gc
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from crane_msgs_py.runtime.chores import ChoreRunner, take_chores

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


def _latency(n: Node) -> int:
    return getattr(n, "event_latency_ns", 0)


DRAIN_IDLE_CALLS = 2
"""A drain ends after this many ``spin_once(0)`` calls in a row that handled no counted
event (see :func:`drain`)."""

DRAIN_MAX_CALLS = 10_000
"""At most this many ``spin_once(0)`` calls per drain (~5 s of two 1 kHz topics), so a
flood cannot hold the loop; what is left runs at the next drain."""


def _handled(nodes: Sequence[Node]) -> int:
    return sum(getattr(n, "events_handled", 0) for n in nodes)


def drain(spin_once: Callable[..., None], nodes: Sequence[Node]) -> int:
    """Run the callbacks queued in the executor (``spin_once`` is its bound method), one
    ``spin_once(timeout_sec=0.0)`` at a time; returns the number of calls.

    ``spin_once`` runs at most one callback and does not say whether it ran one, so a node
    that lets its events wait counts the ones it handles in an int attribute
    ``events_handled`` (the logger: every message and timer callback). The drain stops
    after :data:`DRAIN_IDLE_CALLS` calls in a row that moved no node's count: for a node
    without a count, after that many calls (enough for the simulator, whose queued events
    are services, parameters and a 1 Hz timer). An empty call costs a few µs, no wake-up.
    """
    idle = calls = 0
    count = _handled(nodes)
    while idle < DRAIN_IDLE_CALLS and calls < DRAIN_MAX_CALLS:
        spin_once(timeout_sec=0.0)
        calls += 1
        now = _handled(nodes)
        if now == count:
            idle += 1
        else:
            idle, count = 0, now
    return calls


def _settled(nodes: Sequence[Node]) -> list[Callable[[], bool]]:
    """``loop_settled()`` of the nodes that pace the loop and say when their step is done."""
    return [f for n in nodes if (f := getattr(n, "loop_settled", None)) is not None]


def _spin(ex, nodes: Sequence[Node], stop: threading.Event) -> None:
    """The executor loop: per turn, one chore (when there is room for it), or one
    callback (or the pacing deadline, or the timeout); or, while every node lets its events
    wait, a sleep, and every queued callback once the shortest wait allowed has passed."""
    pacers = _take_pacers(nodes)
    settled = _settled(nodes) if pacers else []
    spin_once = ex.spin_once
    sleep = time.sleep
    ok = rclpy.ok
    monotonic_ns = time.monotonic_ns
    check_ns = round(CHECK_PERIOD_S * 1e9)
    timeout_ns = round(SPIN_TIMEOUT_S * 1e9)
    next_check = 0
    next_drain = 0
    now = monotonic_ns()
    chores = take_chores(nodes)
    runner = ChoreRunner(chores, now) if chores else None
    while True:
        wait = timeout_ns
        room = None
        if pacers:
            soonest = now + wait
            for pace in pacers:
                wake = pace(now)
                if wake is not None and wake < soonest:
                    soonest = wake
            now = monotonic_ns()  # a step takes time: wait from after it
            wait = soonest - now
            room = wait if all(f() for f in settled) else -1
        hold = min(map(_latency, nodes))
        chore_ran = False
        if runner is not None:
            chore_ran = runner.run_one(now, room)  # then pace again before anything waits
            if not chore_ran:
                t = runner.next_wake(now)
                if t is not None and t - now < wait:
                    wait = t - now
        if chore_ran:
            pass
        elif hold <= 0:
            spin_once(timeout_sec=wait * 1e-9 if wait > 0 else 0.0)
        elif now >= next_drain:
            drain(spin_once, nodes)
            next_drain = monotonic_ns() + hold
        else:
            if next_drain - now < wait:
                wait = next_drain - now
            if wait > 0:
                sleep(wait * 1e-9)
        now = monotonic_ns()
        if now >= next_check:
            next_check = now + check_ns
            if stop.is_set() or not ok() or any(getattr(n, "finished", False) for n in nodes):
                if hold > 0 and ok():
                    # Events that were let wait are still queued: run them, or a record
                    # the logger had already received would be lost at Ctrl-C.
                    drain(spin_once, nodes)
                return


def freeze_startup_objects() -> None:
    """Collect once, then move every object alive into the collector's permanent generation
    (``gc.freeze``): the modules, the nodes, the schemas stay for the process's life. A
    full collection then only looks at what came since, where it otherwise walked all of
    them: 13-18 ms on the loop's thread a few seconds into the in-process bringup, 15
    samples late (docs/performance.md, session 10)."""
    gc.collect()
    gc.freeze()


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

    A node may have periodic work that can wait a little (flushing, diagnostics): made
    with :class:`crane_msgs_py.runtime.chores.Chores` as its attribute ``chores``, it is
    taken from the node's timers and run by the loop, in the room between the plant's steps
    (after the latest sample's answer, when the pacing node's ``loop_settled()`` is true,
    and when the next step is at least ``chores.ROOM_NS`` away; see that module).

    A node may say how long its incoming events (messages, timers, service requests) may
    wait before their callbacks run: attribute ``event_latency_ns`` (int, read every turn;
    absent or 0: at once). While every node's is above 0, the loop sleeps (waking only for
    the pacing) and events only queue up; once the smallest of them has passed since the
    last time, it runs every queued callback. Otherwise it waits in the executor and runs
    each callback as it comes. A stop request is noticed within about
    :data:`SPIN_TIMEOUT_S` either way.

    A start value (``--params-file``, ``-p``) that its node does not declare is a
    :class:`StartupError` naming the closest declared name
    (:func:`crane_msgs_py.runtime.params.unknown_overrides`): raised by the node itself once it
    has declared its parameters, or, with several nodes (where a ``-p`` without node
    prefix reaches all of them and one declaring it is enough), here once all are built.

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
        from crane_msgs_py.runtime.params import shared_start, unknown_overrides  # (imports us)

        with shared_start(len(factories) > 1):
            for f in factories:
                nodes.append(f())
        unknown = unknown_overrides(nodes)
        if unknown:
            raise StartupError("; ".join(unknown))
        ex = make_executor(executor)
        for n in nodes:
            ex.add_node(n)
        freeze_startup_objects()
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


class BackgroundSpin:
    """Spins ``executor`` in a daemon thread until :meth:`stop`: for a test's or a
    script's own listening node while its main thread does other things (not for the
    suite's nodes, which :func:`run_nodes` spins). An exception from a callback ends the
    thread, unless ``on_error`` is given: it gets the exception, and spinning goes on
    after a pause of :data:`SPIN_TIMEOUT_S`."""

    def __init__(self, executor, on_error: Callable[[Exception], None] | None = None) -> None:
        self._ex = executor
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._ex.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            except Exception as e:
                if self._on_error is None:
                    raise
                self._on_error(e)
                time.sleep(SPIN_TIMEOUT_S)

    def alive(self) -> bool:
        return self._thread.is_alive()

    def stop(self, timeout: float = 10.0) -> bool:
        """Ends the thread (within about :data:`SPIN_TIMEOUT_S`); the executor stays.

        Returns whether the thread has ended. Shut the executor down and destroy its nodes
        only then: rclpy does not support destroying them under a spinning executor (a
        segfault, not an exception)."""
        self._stop.set()
        self._thread.join(timeout=timeout)
        return not self._thread.is_alive()


class PolledSubscription:
    """A subscription the executor never sees: its owner takes the messages when it wants
    them (:meth:`take`), each with the time the middleware received it.

    Made with ``node.create_subscription`` (same topic resolution, QoS and graph
    presence), then withdrawn from the node's entities before the node is added to an
    executor, so no executor sets a listener on it: an arriving message wakes no thread of
    this process beyond the middleware's own receive thread. For a plant that only needs
    the latest command at its next step (crane_sim's realtime mode): on these VMs a
    wake-up costs more CPU than the whole callback (:mod:`crane_msgs_py.runtime.executor`).
    Destroyed by :meth:`destroy` (the node does not know it any more).
    """

    def __init__(self, node: Node, msg_type, topic: str, qos, raw: bool = False) -> None:
        """``raw``: :meth:`take` returns the serialised bytes, not a message object."""
        self._sub = node.create_subscription(msg_type, topic, _unused_callback, qos, raw=raw)
        node._subscriptions.remove(self._sub)  # rclpy's list of the node's subscriptions
        self._take = self._sub.handle.take_message
        self._type = msg_type
        self._raw = raw

    def take(self, now_ns: int) -> tuple[object, int] | None:
        """The oldest message not taken yet and when it arrived [monotonic ns, at most
        ``now_ns``, which is ``time.monotonic_ns()`` of the caller], or None.

        The middleware stamps the arrival in system time; it is turned into monotonic time
        with both clocks read here, together. Not with ``now_ns``: the caller read it
        before the take, and whatever ran since (a garbage collection, a slow take) would
        make the arrival that much earlier than it was, before the sample it answers in the
        in-process bringup, so a missed update was counted for an answer that had come in
        time (docs/performance.md, session 10)."""
        got = self._take(self._type, self._raw)
        if got is None:
            return None
        msg, info = got
        rx = info.get("received_timestamp") or 0  # system time [ns]
        if rx <= 0:
            return msg, now_ns
        arrived = time.monotonic_ns() - (time.time_ns() - rx)
        return msg, (arrived if arrived < now_ns else now_ns)

    def get_publisher_count(self) -> int:
        return self._sub.get_publisher_count()

    def destroy(self) -> None:
        self._sub.destroy()


def _unused_callback(_msg) -> None:  # pragma: no cover - never called: no executor knows it
    pass


def main_for(factory: Callable[[], Node]) -> Callable[[Sequence[str] | None], int]:
    """Build a console-script ``main(args=None)`` for one node class or factory."""

    def main(args: Sequence[str] | None = None) -> int:
        return run_nodes([factory], args if args is not None else sys.argv)

    return main
