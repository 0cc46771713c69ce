"""Chores: the periodic work that can wait runs in the room between the plant's steps."""

from __future__ import annotations

import time

import pytest

from crane_msgs_py.runtime.chores import (
    MAX_DELAY_NS,
    ROOM_NS,
    Chore,
    ChoreRunner,
    Chores,
    take_chores,
)

MS = 1_000_000
US = 1_000


class FakeClock:
    """Monotonic time that a chore's callback advances by what it 'costs'."""

    def __init__(self) -> None:
        self.t = 0

    def __call__(self) -> int:
        return self.t


def job(clock: FakeClock, cost_ns: int, log: list, name: str):
    def run() -> None:
        log.append((name, clock.t))
        clock.t += cost_ns

    return run


def runner_with(*chores: Chore, clock: FakeClock) -> ChoreRunner:
    return ChoreRunner(chores, 0, clock)


def test_a_chore_is_first_due_one_period_after_the_start_and_then_every_period():
    clock, log = FakeClock(), []
    r = runner_with(Chore(10 * MS, job(clock, 0, log, "flush")), clock=clock)
    for t in range(0, 35 * MS, MS):
        clock.t = t
        r.run_one(t, None)
    assert [t for _, t in log] == [10 * MS, 20 * MS, 30 * MS]


def test_a_due_chore_waits_while_the_latest_sample_is_unanswered():
    clock, log = FakeClock(), []
    r = runner_with(Chore(10 * MS, job(clock, 300 * US, log, "flush")), clock=clock)
    clock.t = 10 * MS
    assert not r.run_one(clock.t, -1)  # the loop's step is not settled
    assert log == []
    assert r.run_one(clock.t, 900 * US)  # the answer came: 900 us to the next step
    assert log == [("flush", 10 * MS)]


def test_a_chore_waits_when_the_next_step_is_closer_than_the_room_it_needs():
    clock, log = FakeClock(), []
    r = runner_with(Chore(10 * MS, job(clock, 400 * US, log, "diagnostics")), clock=clock)
    clock.t = 10 * MS
    assert not r.run_one(clock.t, ROOM_NS - 1)  # the answer came late: the step is near
    assert r.run_one(clock.t, ROOM_NS)
    assert len(log) == 1


def test_a_chore_held_back_for_the_longest_delay_runs_anyway_and_is_counted():
    # a plant whose answers stop coming must not stop the log
    clock, log = FakeClock(), []
    r = runner_with(Chore(10 * MS, job(clock, 0, log, "flush")), clock=clock)
    clock.t = 10 * MS + MAX_DELAY_NS - 1
    assert not r.run_one(clock.t, -1)
    clock.t += 1
    assert r.run_one(clock.t, -1)
    assert r.forced == 1


def test_only_one_chore_runs_in_the_room_before_one_step():
    clock, log = FakeClock(), []
    r = runner_with(
        Chore(1_000 * MS, job(clock, 300 * US, log, "a")),
        Chore(1_000 * MS, job(clock, 300 * US, log, "b")),
        clock=clock,
    )
    step = 1_000 * MS + 1 * MS  # the plant's next deadline
    clock.t = 1_000 * MS
    assert r.run_one(clock.t, step - clock.t)
    assert not r.run_one(clock.t, step - clock.t)  # room left, but the same step
    clock.t = step + 100 * US  # answered after the next step
    assert r.run_one(clock.t, step + MS - clock.t)
    assert [n for n, _ in log] == ["a", "b"]


def test_the_chore_due_longest_goes_first():
    clock, log = FakeClock(), []
    r = runner_with(
        Chore(20 * MS, job(clock, 0, log, "diagnostics")),
        Chore(10 * MS, job(clock, 0, log, "flush")),
        clock=clock,
    )
    clock.t = 20 * MS  # both due, the flush since 10 ms
    assert r.run_one(clock.t, None)
    assert r.run_one(clock.t, None)
    assert [n for n, _ in log] == ["flush", "diagnostics"]


def test_a_chore_keeps_its_phase_when_run_a_little_late_and_skips_what_it_missed():
    clock, log = FakeClock(), []
    r = runner_with(Chore(10 * MS, job(clock, 0, log, "flush")), clock=clock)
    clock.t = 13 * MS
    r.run_one(clock.t, None)
    assert r.chores[0].due_ns == 20 * MS
    clock.t = 55 * MS  # far behind: due again one period after it ran, not in a burst
    r.run_one(clock.t, None)
    assert r.chores[0].due_ns == 65 * MS


def test_next_wake_is_the_next_due_time_or_when_a_held_back_chore_will_be_forced():
    clock = FakeClock()
    r = runner_with(Chore(10 * MS, lambda: None), Chore(1_000 * MS, lambda: None), clock=clock)
    assert r.next_wake(0) == 10 * MS
    assert r.next_wake(11 * MS) == 10 * MS + MAX_DELAY_NS


def test_a_chore_needs_a_positive_period():
    with pytest.raises(ValueError, match="period"):
        Chore(0, lambda: None)


@pytest.mark.node
@pytest.mark.timeout(60)
def test_a_nodes_chores_are_timers_until_the_loop_takes_them(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    node = Node("chores_test", context=ros_context)
    try:
        got = []
        node.chores = Chores(node)
        node.chores.every(0.01, lambda: got.append(1))
        ex = SingleThreadedExecutor(context=ros_context)
        ex.add_node(node)
        for _ in range(20):  # another executor spins it: the timer runs the chore
            ex.spin_once(timeout_sec=0.05)
        assert got, "the chore's timer never ran"
        timers_before = len(list(node.timers))
        taken = take_chores([node, object()])
        assert [c.period_ns for c in taken] == [10 * MS]
        assert len(list(node.timers)) == timers_before - 1
        n = len(got)
        for _ in range(10):
            ex.spin_once(timeout_sec=0.02)
        assert len(got) == n  # the loop runs it now, not the timer
        ex.shutdown()
    finally:
        node.destroy_node()


class _Executor:
    """A stand-in executor: spin_once runs the oldest queued callable, or sleeps a little."""

    def __init__(self) -> None:
        self.queue: list = []

    def spin_once(self, timeout_sec=None) -> None:
        if self.queue:
            self.queue.pop(0)()
        elif timeout_sec:
            time.sleep(min(timeout_sec, 0.001))


class _Plant:
    """Paces the loop at 1 kHz; each sample's answer is an event the executor runs later."""

    event_latency_ns = 0

    def __init__(self, ex: _Executor, log: list, steps: int) -> None:
        self.ex, self.log, self.left = ex, log, steps
        self.pending = False
        self.finished = False
        self._next: int | None = None

    def take_pacing(self):
        return self._pace

    def _pace(self, now: int) -> int:
        if self._next is None:
            self._next = now
        if now >= self._next and not self.finished:
            self.log.append("sample")
            self.pending = True
            self.ex.queue.append(self._answer)
            self._next += MS
            self.left -= 1
            self.finished = self.left <= 0
        return self._next

    def _answer(self) -> None:
        self.log.append("answer")
        self.pending = False

    def loop_settled(self) -> bool:
        return not self.pending


class _Timers:
    """What Chores needs of a node."""

    def __init__(self) -> None:
        self.timers: list = []

    def create_timer(self, period, callback, clock=None):
        self.timers.append(callback)
        return callback

    def destroy_timer(self, timer) -> None:
        self.timers.remove(timer)


def test_under_run_nodes_loop_a_chore_runs_between_an_answer_and_the_next_sample(monkeypatch):
    import threading

    from crane_msgs_py.runtime import chores as chores_module
    from crane_msgs_py.runtime import executor

    # never forced here (a VM pause would force one and make this test flaky): the rule
    # under test is the room after the answer
    monkeypatch.setattr(chores_module, "MAX_DELAY_NS", 3_600 * 10**9)
    monkeypatch.setattr(executor.rclpy, "ok", lambda: True)
    ex, log = _Executor(), []
    plant = _Plant(ex, log, steps=60)
    worker = _Timers()
    worker.chores = Chores(worker)
    worker.chores.every(0.005, lambda: log.append("chore"))
    executor._spin(ex, [plant, worker], threading.Event())
    assert worker.timers == []  # the loop took the chore from its timer
    assert log.count("chore") >= 3, log
    for i, what in enumerate(log):
        if what == "chore":
            last = next(x for x in reversed(log[:i]) if x != "chore")
            assert last == "answer", f"a chore ran while a sample waited: {log[i - 3 : i + 1]}"
    # at most one chore before each sample
    assert "chore,chore" not in ",".join(log)
