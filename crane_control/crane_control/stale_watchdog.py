"""Reports once when a stream of samples stops: the controller's stale-input watchdog."""

from __future__ import annotations

import math
import time

from rclpy.clock import Clock
from rclpy.node import Node

_NS_PER_S = 1_000_000_000


class StaleWatchdog:
    """Calls ``on_stale(age)`` once when ``feed`` has not been called for ``timeout`` [s].

    A one-shot rclpy timer on the steady clock. Re-arming it on every sample would wake the
    executor's timer thread each time (a few % of a core at 1 kHz), so ``feed`` re-arms
    it only when its deadline is less than ``timeout / 2`` away (about ``2 / timeout`` times a
    second while samples flow). When the timer then fires before ``timeout`` has passed since
    the last sample, it re-arms itself for exactly the rest, so the report still comes
    ``timeout`` after the last sample, never earlier. After a report the timer stays off
    until the next ``feed``.
    """

    MIN_REARM_NS = 100_000  # [ns] shortest re-arm: no busy timer for a nearly-due deadline

    def __init__(self, node: Node, timeout: float, on_stale, clock: Clock) -> None:
        self._on_stale = on_stale
        self._timer = node.create_timer(timeout, self._fire, clock=clock, autostart=False)
        self._period_ns = self._timer.timer_period_ns
        self.last: float | None = None  # [s] time.monotonic() of the last feed
        self.stale = False
        self._armed_at = -math.inf  # [s] deadline - timeout of the armed timer
        self.set_timeout(timeout)

    def set_timeout(self, timeout: float) -> None:
        self.timeout = float(timeout)  # [s]
        self._full_ns = round(self.timeout * _NS_PER_S)
        self._half = 0.5 * self.timeout
        if self.last is not None and not self.stale:
            self._arm(time.monotonic(), self._full_ns)

    @property
    def period_ns(self) -> int:
        """The full timeout as the timer holds it [ns]."""
        return self._full_ns

    def feed(self, now: float) -> None:
        """A sample arrived at ``now`` [s, time.monotonic()] (the hot path: cheap)."""
        self.last = now
        if now - self._armed_at > self._half:
            self._arm(now, self._full_ns)

    def _arm(self, now: float, period_ns: int) -> None:
        t = self._timer
        if period_ns != self._period_ns:
            t.timer_period_ns = period_ns
            self._period_ns = period_ns
        t.reset()
        self._armed_at = now - (self._full_ns - period_ns) * 1e-9

    def _fire(self) -> None:
        if self.last is None or self.stale:
            self._timer.cancel()
            return
        now = time.monotonic()
        age = now - self.last
        rest_ns = self._full_ns - round(age * _NS_PER_S)
        if rest_ns > 0:  # a sample came after the timer was armed: wait for the rest
            self._arm(now, max(rest_ns, self.MIN_REARM_NS))
            return
        self._timer.cancel()
        self.stale = True
        self._armed_at = -math.inf  # the next feed re-arms at once
        self._on_stale(age)
