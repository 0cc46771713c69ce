"""The simulator's pure timing: sample stamps and deadlines, round trips, the match gate,
the realtime pacer."""

import itertools
import math

import pytest

from crane_sim.pacing import (
    CATCH_UP_STEPS_PER_TICK,
    CATCH_UP_WAIT_NS,
    AnswerTiming,
    RealtimePacer,
    SampleClock,
    SettleGate,
)

MS = 1_000_000  # [ns]


def test_stamps_are_k_dt_from_the_time_base_exactly():
    c = SampleClock(1000.0)
    assert [c.take() for _ in range(5)] == [0, MS, 2 * MS, 3 * MS, 4 * MS]
    c3 = SampleClock(3000.0)  # dt = 333333.33 ns: stamps never drift from k dt
    stamps = [c3.take() for _ in range(3001)]
    assert stamps[3000] == 1_000_000_000
    assert {b - a for a, b in itertools.pairwise(stamps)} == {333_333, 333_334}


def test_realtime_samples_are_due_on_their_deadlines():
    c = SampleClock(1000.0)
    c.start(mono_ns=10 * MS, stamp_ns=500 * MS)
    assert c.due(10 * MS) == 1
    assert c.take() == 500 * MS
    assert c.due(10 * MS + MS // 2) == 0  # half a step later: nothing due
    assert c.due(11 * MS) == 1
    assert c.take() == 501 * MS
    assert c.due(13 * MS + 200_000) == 2  # a late tick: samples 2 and 3
    assert [c.take(), c.take()] == [502 * MS, 503 * MS]
    assert c.overruns == 0 and c.max_late_ns == 1_200_000


def test_a_backlog_is_caught_up_a_few_steps_per_tick_with_unchanged_stamps():
    c = SampleClock(1000.0, max_catch_up_steps=250, steps_per_tick=4)
    c.start(0, 0)
    c.take()
    stamps, ticks = [], 0
    now = 100 * MS + 300_000  # a 100 ms pause: samples 1..100 are due
    while (n := c.due(now)) > 0:
        ticks += 1
        assert n <= 4
        stamps += [c.take() for _ in range(n)]
    assert stamps == [k * MS for k in range(1, 101)]
    assert ticks == 25 and c.overruns == 0 and c.skipped_steps == 0


def test_a_backlog_over_max_catch_up_is_skipped_and_the_stamps_jump_to_the_clock():
    c = SampleClock(1000.0, max_catch_up_steps=250, steps_per_tick=4)
    c.start(mono_ns=0, stamp_ns=1_000 * MS)
    for _ in range(3):
        c.due(c.offset_ns(c.n))
        c.take()
    pause_end = 400 * MS + 500_000  # samples 3..400 due: 398 > 250
    assert c.due(pause_end) == 1
    assert c.overruns == 1 and c.skipped_steps == 397
    assert c.take() == 1_000 * MS + pause_end  # the stamp tracks the clock again
    assert c.due(pause_end + MS - 1) == 0
    assert c.due(pause_end + MS) == 1
    assert c.take() == 1_000 * MS + pause_end + MS  # dt apart again


def test_the_sample_clock_refuses_a_bad_rate_and_an_unstarted_due():
    with pytest.raises(ValueError, match="rate must be a finite rate > 0 Hz"):
        SampleClock(0.0)
    with pytest.raises(RuntimeError, match="before start"):
        SampleClock(1000.0).due(0)


def test_answer_timing_measures_round_trips_and_counts_missed_updates():
    t = AnswerTiming()
    t.published(0)
    t.answered(150_000)  # 150 us
    t.answered(160_000)  # a second command for the same sample is not a round trip
    t.published(1_000_000)
    t.published(2_000_000)  # the sample at 1 ms was never answered: one missed update
    t.answered(2_400_000)  # 400 us
    s = t.summary()
    assert (s["samples"], s["answers"], s["missed_updates"]) == (3, 2, 1)
    assert s["rtt_p50_us"] == 160.0  # upper edge of the 150-160 us bin
    assert s["rtt_p99_us"] == 410.0


def test_answer_timing_without_answers_reports_nan_not_zero():
    assert math.isnan(AnswerTiming().percentile_us(50))


def test_the_match_gate_opens_only_after_the_match_held_for_the_settle_time():
    gate = SettleGate(0.25)
    assert not gate.update(False, 0.0)
    assert not gate.update(True, 1.0)  # matched: the wait begins
    assert not gate.update(True, 1.2)
    assert not gate.update(False, 1.3)  # lost again: start over
    assert not gate.update(True, 1.4)
    assert not gate.update(True, 1.64)
    assert gate.update(True, 1.65)  # held 0.25 s without a break


# --- RealtimePacer: when the realtime samples go out ----------------------------------------


class PacedPlant:
    """A simulator stand-in on a simulated monotonic clock: each step publishes one sample
    (timed by AnswerTiming); a controller answers ``answer_after_ns`` later (None: never)."""

    def __init__(self, answer_after_ns: int | None) -> None:
        self.clock = SampleClock(1000.0, max_catch_up_steps=250, steps_per_tick=4)
        self.clock.start(0, 0)
        self.timing = AnswerTiming()
        self.answer_after_ns = answer_after_ns
        self.answer_at: int | None = None
        self.steps: list[tuple[int, int]] = []  # (time, lateness) [ns]
        self.now = 0
        self.pacer = RealtimePacer(self.clock, self.timing, self._step, take_answers=self._take)

    def _step(self, late_ns: int) -> None:
        self.steps.append((self.now, late_ns))
        self.clock.take()
        self.timing.published(self.now, late_ns)
        if self.answer_after_ns is not None:
            self.answer_at = self.now + self.answer_after_ns

    def _take(self, now: int) -> None:
        if self.answer_at is not None and now >= self.answer_at:
            self.timing.answered(self.answer_at)
            self.answer_at = None

    def run(self, until_ns: int) -> None:
        """Call the pacer when it asks to be called (and when an answer arrives)."""
        wake = self.now
        while wake <= until_ns:
            self.now = wake
            before = len(self.steps)
            wake = self.pacer(wake)
            assert len(self.steps) - before <= CATCH_UP_STEPS_PER_TICK  # never a burst
            assert wake >= self.now
            if self.answer_at is not None and self.answer_at < wake:
                wake = self.answer_at
        self.now = until_ns


def test_on_time_the_pacer_steps_exactly_on_the_deadlines_and_holds_until_the_next():
    p = PacedPlant(answer_after_ns=200_000)
    p.run(5 * MS)
    assert p.steps == [(k * MS, 0) for k in range(6)]
    assert p.pacer(5 * MS + 300_000) == 6 * MS and p.pacer.hold_ns == 700_000
    assert p.timing.missed == 0


def test_after_a_stall_the_backlog_goes_at_the_answer_rate_each_step_with_its_own_answer():
    p = PacedPlant(answer_after_ns=100_000)
    p.run(MS)
    p.now = 21 * MS  # the machine paused 20 ms: samples 2..21 are due
    p.run(30 * MS)
    after = [t for t, _ in p.steps if t >= 21 * MS]
    assert len(p.steps) == 31  # caught up: every sample up to 30 ms went out
    assert after[20:23] == [23 * MS, 23_100_000, 24 * MS]  # caught up, back on the deadlines
    # Every sample after the stall waits for its predecessor's answer, the first one too:
    # no step goes with the force of the one before it.
    assert p.timing.missed == 0
    gaps = [b - a for a, b in itertools.pairwise(after[:21])]
    assert gaps == [100_000] * 20  # one round trip (100 us) apart: ~10x real time


def test_a_wake_up_late_by_more_than_a_period_does_not_step_twice_with_one_force():
    # on these VMs the loop's thread is now and then woken a millisecond late: the sample
    # due meanwhile waits for the answer to the one sent on waking, not a missed update
    p = PacedPlant(answer_after_ns=60_000)
    p.run(3 * MS)
    p.now = 4 * MS + 200_000  # sample 4 due at 4 ms, woken 1.2 ms late; sample 5 due at 5 ms
    p.run(8 * MS)
    times = [t for t, _ in p.steps]
    assert times[4:] == [4_200_000, 5 * MS, 6 * MS, 7 * MS, 8 * MS]
    p.now = 9 * MS + 1_200_000  # samples 9 and 10 due
    p.run(12 * MS)
    times = [t for t, _ in p.steps]
    assert times[9:11] == [10_200_000, 10_260_000]  # the second one after its answer
    assert p.timing.missed == 0


def test_after_a_stall_without_answers_the_pacer_runs_at_twice_real_time_not_in_a_burst():
    p = PacedPlant(answer_after_ns=None)
    p.run(MS)
    p.now = 21 * MS
    p.run(31 * MS)
    after = [t for t, _ in p.steps if t >= 21 * MS]
    gaps = [b - a for a, b in itertools.pairwise(after)]
    assert gaps == [CATCH_UP_WAIT_NS] * len(gaps)  # one wait apart: 2x real time
    assert len(after) == 21
