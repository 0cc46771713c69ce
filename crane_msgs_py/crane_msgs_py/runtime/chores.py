"""Chores: a node's periodic work that may wait a little, run in the slack of the control step.

Flushing the log and publishing /diagnostics must happen every period, but not at an exact
time. As rclpy timers they ran whenever they fell due; in the in-process bringup, on the
control loop's one thread, the logger's flush (~250 µs for 10 rows) and the 1 Hz
diagnostics (300-400 µs per node) fell due between a sample and its answer, and pushed
the answer past the plant's next step (docs/performance.md, session 10).

A node makes them with :meth:`Chores.every`: an rclpy timer on the steady clock, so the node
works under any executor. :func:`crane_msgs_py.runtime.executor.run_nodes` takes them
before it spins (:meth:`Chores.take`) and runs them itself with a :class:`ChoreRunner`:
at most one before each of the plant's steps, once the plant's latest sample is answered
(``loop_settled()`` of the node that paces the loop) and the next step is at least
:data:`ROOM_NS` away. Without a paced plant in the process they run when due. A chore held
back for :data:`MAX_DELAY_NS` runs anyway: a plant whose answers stop coming must not
stop the log.

Why a fixed room and not each chore's measured cost: a chore held back runs later with
more to do (a flush carries the rows of the whole wait), so a cost estimate that grew
would keep it held back until forced, at any moment, which is the worst outcome. Right
after the answer is the best moment there is; the room only keeps chores out of the
steps whose answer came late.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from rclpy.clock import Clock, ClockType

ROOM_NS = 500_000
"""A chore starts only when the plant's next step is at least this far away [ns]: the
suite's chores take 200-400 µs (docs/performance.md)."""

MAX_DELAY_NS = 20_000_000
"""A chore due for this long runs whatever the loop is doing [ns]."""


class Chore:
    """One periodic job: ``callback()`` every ``period_ns``."""

    __slots__ = ("callback", "due_ns", "period_ns", "timer")

    def __init__(self, period_ns: int, callback: Callable[[], None], timer=None) -> None:
        if period_ns <= 0:
            raise ValueError(f"a chore's period must be > 0 ns, got {period_ns}")
        self.period_ns = period_ns
        self.callback = callback
        self.due_ns = 0
        self.timer = timer


class Chores:
    """The chores of one node (attribute ``chores``, found by ``run_nodes``)."""

    def __init__(self, node) -> None:
        self._node = node
        self._clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._list: list[Chore] = []

    def every(self, period_s: float, callback: Callable[[], None]) -> None:
        """Run ``callback`` every ``period_s`` seconds of steady time (not sim time: a
        paused simulation must not hold back the log's flushing)."""
        timer = self._node.create_timer(period_s, callback, clock=self._clock)
        self._list.append(Chore(round(period_s * 1e9), callback, timer))

    def take(self) -> list[Chore]:
        """For the loop that will run them: the node's timers for them are destroyed."""
        for c in self._list:
            if c.timer is not None:
                self._node.destroy_timer(c.timer)
                c.timer = None
        return list(self._list)


def take_chores(nodes: Sequence[object]) -> list[Chore]:
    """Every chore of ``nodes`` (their ``chores`` attribute), taken from their timers."""
    out: list[Chore] = []
    for n in nodes:
        c = getattr(n, "chores", None)
        if isinstance(c, Chores):
            out += c.take()
    return out


class ChoreRunner:
    """Runs chores when the loop has room for them (see the module's text)."""

    def __init__(
        self,
        chores: Sequence[Chore],
        now_ns: int,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.chores = list(chores)
        self._clock = clock
        self.forced = 0  # runs after MAX_DELAY_NS (for the probe and the tests)
        self._window = None  # the plant step before which a chore last ran
        for c in self.chores:
            c.due_ns = now_ns + c.period_ns

    def run_one(self, now_ns: int, room_ns: int | None) -> bool:
        """Run the earliest due chore if ``room_ns`` (the time to the plant's next step;
        None: no plant to keep clear of; below 0: not now, the step is not settled) is at
        least :data:`ROOM_NS`, or if it has waited :data:`MAX_DELAY_NS`; returns whether one
        ran. At most one runs in the room before one step (what is left after it is a
        guess, and a plant step comes every millisecond)."""
        pick = None
        for c in self.chores:
            if c.due_ns <= now_ns and (pick is None or c.due_ns < pick.due_ns):
                pick = c
        if pick is None:
            return False
        step = None if room_ns is None else now_ns + room_ns  # the step the room is before
        fits = room_ns is None or (room_ns >= ROOM_NS and step != self._window)
        if not fits:
            if now_ns - pick.due_ns < MAX_DELAY_NS:
                return False
            self.forced += 1
        if step is not None and room_ns >= 0:
            self._window = step
        try:
            pick.callback()
        finally:
            end = self._clock()
            due = pick.due_ns + pick.period_ns
            pick.due_ns = due if due > end else end + pick.period_ns
        return True

    def next_wake(self, now_ns: int) -> int | None:
        """When the loop should look again for the chores' sake [monotonic ns]: the next
        due time, or for a chore due but held back, when it will run anyway (room comes
        with an event or the plant's step, which wake the loop themselves)."""
        wake = None
        for c in self.chores:
            t = c.due_ns if c.due_ns > now_ns else c.due_ns + MAX_DELAY_NS
            if wake is None or t < wake:
                wake = t
        return wake
