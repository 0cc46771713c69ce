"""scripts/bench's target mover: keeps the suite's trolley moving during a phase."""

from __future__ import annotations

import time

MOVE_PERIOD_S = 10.0
"""The suite's target toggles 0.6 m <-> 0 m this often, so the trolley keeps moving [s]."""
TARGETS = (0.0, 0.6)


class TargetMover:
    """Toggles the controller's target_position through its parameter service."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.parameter_client import AsyncParameterClient

        from crane_msgs_py.runtime.executor import make_executor

        self._ctx = Context()
        rclpy.init(context=self._ctx)
        self._node = rclpy.create_node("bench_mover", context=self._ctx)
        self._client = AsyncParameterClient(self._node, "crane_controller")
        self._ex = make_executor("events", context=self._ctx)
        self._ex.add_node(self._node)
        self.start()

    def start(self) -> None:
        """A new phase: the first move MOVE_PERIOD_S from now, counted from 0."""
        self._next = time.monotonic() + MOVE_PERIOD_S
        self._k = 0
        self.moves = 0

    def tick(self) -> None:
        from rclpy.parameter import Parameter

        self._ex.spin_once(timeout_sec=0.0)
        now = time.monotonic()
        if now >= self._next and self._client.services_are_ready():
            self._next = now + MOVE_PERIOD_S
            target = TARGETS[self._k % 2]
            self._k += 1
            self._client.set_parameters([Parameter("target_position", value=target)])
            self.moves += 1

    def close(self) -> None:
        import rclpy

        self._node.destroy_node()
        rclpy.try_shutdown(context=self._ctx)
