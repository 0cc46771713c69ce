"""crane_msgs_py.runtime.executor: a polled subscription bypasses the executor; the loop lets
events wait when every node allows it and still runs them. No timing is judged here
(scripts/bench measures it): only what arrives, in which order, and that it arrives."""

from __future__ import annotations

import contextlib
import os
import time

import pytest
from rclpy.node import Node
from std_msgs.msg import Float64

from crane_control.tools.procstat import rss_kb
from crane_msgs_py.qos import CONTROL_QOS
from crane_msgs_py.runtime.childproc import die_with_parent
from crane_msgs_py.runtime.executor import (
    DRAIN_IDLE_CALLS,
    PolledSubscription,
    drain,
    make_executor,
)

pytestmark = [pytest.mark.node, pytest.mark.timeout(60)]


def _spin_until(ex, predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        ex.spin_once(timeout_sec=0.01)
    return predicate()


@contextlib.contextmanager
def _polled_pair(ros_context, name: str):
    """A node with a polled subscription to ``name`` and a publisher to it, on an events
    executor, matched; everything destroyed afterwards."""
    node = Node(f"{name}_test", context=ros_context)
    polled = PolledSubscription(node, Float64, name, CONTROL_QOS)
    pub = node.create_publisher(Float64, name, CONTROL_QOS)
    ex = make_executor(context=ros_context)
    ex.add_node(node)
    try:
        assert _spin_until(ex, lambda: polled.get_publisher_count() >= 1, 10.0)
        yield node, polled, pub, ex
    finally:
        ex.shutdown()
        polled.destroy()
        node.destroy_node()


def test_a_polled_subscription_is_taken_by_its_owner_in_order_with_arrival_times(ros_context):
    with _polled_pair(ros_context, "polled_topic") as (node, polled, pub, ex):
        assert polled._sub not in list(node.subscriptions)  # the executor never sees it
        before = time.monotonic_ns()
        for k in range(3):
            pub.publish(Float64(data=float(k)))
        got = []

        def take_all() -> bool:
            now = time.monotonic_ns()
            item = polled.take(now)
            while item is not None:
                msg, arrived = item
                assert arrived <= now
                got.append((msg.data, arrived))
                item = polled.take(now)
            return len(got) == 3

        assert _spin_until(ex, take_all, 10.0), got
        assert [d for d, _ in got] == [0.0, 1.0, 2.0]
        # arrival from the middleware's reception stamp (system clock): after the first
        # publish, give or take a clock adjustment of this VM
        assert all(a >= before - 50_000_000 for _, a in got), (before, got)
        assert polled.take(time.monotonic_ns()) is None


CHILD = """
import sys
from rclpy.node import Node
from std_msgs.msg import Float64
from crane_msgs_py.qos import CONTROL_QOS
from crane_msgs_py.runtime.executor import run_nodes

class Patient(Node):
    event_latency_ns = 3_600 * 10**9  # after its first turn the loop never drains by itself

    def __init__(self):
        super().__init__("patient_listener")
        self.got = []
        self.events_handled = 0  # the drain runs queued events until this stops moving
        self.create_subscription(Float64, "patient_topic", self.on_msg, CONTROL_QOS)

    def on_msg(self, m):
        self.events_handled += 1
        self.got.append(m)

    def on_shutdown(self):
        print("GOT", [m.data for m in self.got], flush=True)

print("READY", flush=True)
sys.exit(run_nodes([Patient], sys.argv[:1]))
"""


def test_a_polled_message_keeps_its_arrival_time_when_the_callers_clock_reading_is_stale(
    ros_context,
):
    # The loop reads the clock, then other work runs (a garbage collection) before the
    # plant takes its commands: the arrival must not move back by that delay, or an answer
    # that came in time would look older than the sample it answers.
    with _polled_pair(ros_context, "polled_stale") as (_, polled, pub, _ex):
        before = time.monotonic_ns()
        pub.publish(Float64(data=1.0))
        time.sleep(0.1)  # delivered meanwhile
        stale = time.monotonic_ns()
        time.sleep(0.3)  # what ran between the clock reading and the take
        item = polled.take(stale)
        assert item is not None
        _, arrived = item
        assert arrived <= stale
        assert arrived >= before - 50_000_000, (arrived - before) / 1e6  # not 300 ms early


def test_events_let_wait_are_still_run_when_the_node_is_stopped(ros_context, tmp_path):
    import signal
    import subprocess
    import sys

    child = subprocess.Popen(
        [sys.executable, "-c", CHILD],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        preexec_fn=die_with_parent,
    )
    node = Node("patient_talker", context=ros_context)
    pub = node.create_publisher(Float64, "patient_topic", CONTROL_QOS)
    ex = make_executor(context=ros_context)
    ex.add_node(node)
    try:
        assert _spin_until(ex, lambda: pub.get_subscription_count() >= 1, 30.0)
        time.sleep(0.5)  # its loop has made its first turn: from now on events only queue
        for k in range(5):
            pub.publish(Float64(data=float(k)))
        _spin_until(ex, lambda: False, 1.0)  # delivered to its reader meanwhile
        child.send_signal(signal.SIGINT)
        out, _ = child.communicate(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        ex.shutdown()
        node.destroy_node()
    assert child.returncode == 0, out
    assert "GOT [0.0, 1.0, 2.0, 3.0, 4.0]" in out.decode(), out


def test_a_background_spin_reports_a_failing_callback_and_goes_on_until_stopped(ros_context):
    from crane_msgs_py.runtime.executor import BackgroundSpin

    node = Node("background_spin_test", context=ros_context)
    calls: list[int] = []

    def tick() -> None:
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("boom")

    node.create_timer(0.01, tick)
    ex = make_executor(context=ros_context)
    ex.add_node(node)
    errors: list[Exception] = []
    spin = BackgroundSpin(ex, on_error=errors.append)
    try:
        end = time.monotonic() + 20.0
        while len(calls) < 3 and time.monotonic() < end:
            time.sleep(0.01)
        assert len(calls) >= 3 and spin.alive()
        assert [str(e) for e in errors] == ["boom"]
    finally:
        spin.stop()
        ex.shutdown()
        node.destroy_node()
    assert not spin.alive()


def test_a_background_publisher_sends_every_message_in_order_and_counts_what_it_drops(
    ros_context,
):
    # The message object is reused between calls, as the driver's JointStateWriter does:
    # what leaves must be what it held at the call.
    from crane_msgs_py.runtime.background_publisher import BackgroundPublisher

    node = Node("background_publisher_test", context=ros_context)
    got: list[float] = []
    node.create_subscription(Float64, "bg_pub_test", lambda m: got.append(m.data), CONTROL_QOS)
    pub = node.create_publisher(Float64, "bg_pub_test", CONTROL_QOS)
    ex = make_executor(context=ros_context)
    ex.add_node(node)
    out = BackgroundPublisher("bg_pub_test")
    try:
        publish = out.publisher(pub)
        assert _spin_until(ex, lambda: pub.get_subscription_count() == 1, 10.0)
        msg = Float64()
        for i in range(50):
            msg.data = float(i)
            publish(msg)
        assert _spin_until(ex, lambda: len(got) == 50, 10.0), got
        assert got == [float(i) for i in range(50)]
        assert out.errors == 0 and out.dropped == 0
        out.limit = 0  # a middleware blocked for good: nothing more is queued
        publish(msg)
        assert out.dropped == 1 and out.pending() == 0
    finally:
        out.stop()
        ex.shutdown()
        node.destroy_node()


class _Queue:
    """A stand-in executor: spin_once runs the oldest queued callable, if any."""

    def __init__(self, events) -> None:
        self.events = list(events)
        self.calls = 0

    def spin_once(self, timeout_sec=None) -> None:
        self.calls += 1
        if self.events:
            self.events.pop(0)()


class _Counting:
    events_handled = 0


def test_a_drain_runs_every_queued_event_a_node_counts_then_stops():
    node = _Counting()

    def event():
        node.events_handled += 1

    q = _Queue([event] * 50)
    assert drain(q.spin_once, [node]) == 50 + DRAIN_IDLE_CALLS
    assert node.events_handled == 50 and not q.events


def test_a_drain_goes_on_past_one_uncounted_event_and_stops_after_two():
    node = _Counting()

    def counted():
        node.events_handled += 1

    q = _Queue([counted, lambda: None, counted, lambda: None, lambda: None, counted])
    drain(q.spin_once, [node])
    assert node.events_handled == 2  # stopped at the two uncounted ones in a row
    assert len(q.events) == 1  # the last one waits for the next drain


def test_a_drain_of_nodes_that_count_nothing_makes_two_calls():
    q = _Queue([lambda: None] * 5)
    assert drain(q.spin_once, [object()]) == DRAIN_IDLE_CALLS
    assert len(q.events) == 5 - DRAIN_IDLE_CALLS


def test_draining_the_events_executor_does_not_grow_memory(ros_context):
    # The loop drains every 10-20 ms for hours. Its former way,
    # spin_until_future_complete(never, 0.0), keeps ~31 bytes per call in these wheels
    # (50 000 calls: ~1.5 MB); spin_once(0.0) keeps nothing.
    node = Node("drain_probe", context=ros_context)
    ex = make_executor(context=ros_context)
    ex.add_node(node)
    try:
        for _ in range(2000):  # warm-up: allocator pools, first-call caches
            drain(ex.spin_once, [node])
        before = rss_kb(os.getpid())
        for _ in range(50_000):
            drain(ex.spin_once, [node])
        grown = rss_kb(os.getpid()) - before
    finally:
        ex.shutdown()
        node.destroy_node()
    assert grown < 500, f"RSS grew by {grown} kB over 50 000 drains"


def test_the_objects_of_start_up_are_frozen_so_a_full_collection_skips_them():
    import gc

    from crane_msgs_py.runtime.executor import freeze_startup_objects

    gc.unfreeze()
    try:
        junk = [[i] for i in range(1000)]  # alive at start-up, like a node's schema
        freeze_startup_objects()
        assert gc.get_freeze_count() >= len(junk)
    finally:
        gc.unfreeze()
