"""crane_msgs_py.runtime: a polled subscription bypasses the executor; the loop lets
events wait when every node allows it and still runs them. No timing is judged here
(scripts/bench measures it): only what arrives, in which order, and that it arrives."""

from __future__ import annotations

import time

import pytest
from rclpy.node import Node
from std_msgs.msg import Float64

from crane_msgs_py.qos import CONTROL_QOS
from crane_msgs_py.runtime import PolledSubscription, make_executor

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


def _spin_until(ex, predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        ex.spin_once(timeout_sec=0.01)
    return predicate()


def test_a_polled_subscription_is_taken_by_its_owner_in_order_with_arrival_times(ros_context):
    node = Node("polled_test", context=ros_context)
    polled = PolledSubscription(node, Float64, "polled_topic", CONTROL_QOS)
    pub = node.create_publisher(Float64, "polled_topic", CONTROL_QOS)
    ex = make_executor(context=ros_context)
    ex.add_node(node)
    try:
        assert polled._sub not in list(node.subscriptions)  # the executor never sees it
        assert _spin_until(ex, lambda: polled.get_publisher_count() >= 1, 10.0)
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
    finally:
        ex.shutdown()
        polled.destroy()
        node.destroy_node()


def test_nodes_talk_over_udp_unless_the_user_chose_a_transport():
    from crane_msgs_py import middleware

    env: dict[str, str] = {}
    assert middleware.apply_defaults(env) == "UDPv4"
    assert env == {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
    mine = {"FASTDDS_BUILTIN_TRANSPORTS": "DEFAULT"}
    assert middleware.apply_defaults(mine) == "DEFAULT"  # the user's choice stands
