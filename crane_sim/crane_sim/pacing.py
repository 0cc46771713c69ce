"""Realtime pacing and loop timing of the simulator, without ROS: pure integer-ns logic.

:class:`SampleClock` stamps the samples and gives their deadlines, :class:`RealtimePacer`
decides when each realtime sample goes out (on its deadline, and behind schedule as fast as
the answers allow), :class:`AnswerTiming` measures the round trip as the plant sees it and
:class:`SettleGate` waits until a match has held. The simulator node uses them, and so does
``scripts/bench_floor.py``, so the middleware floor is paced and timed exactly like the
suite. Time enters as monotonic integer nanoseconds (seconds for :class:`SettleGate`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

CATCH_UP_STEPS_PER_TICK = 4
"""Realtime: at most this many steps per pacing decision (a call of the loop's pacing or
one timer tick); the catch-up rule of :data:`CATCH_UP_WAIT_NS` spaces them."""

CATCH_UP_WAIT_NS = 500_000
"""Realtime catch-up [ns]: a sample whose deadline has passed while the previous sample
is still unanswered waits for that answer, but at most this long after the previous
sample could go. On time (deadlines 1 ms apart) this never delays a sample; behind
schedule (after a pause of the machine) the backlog is worked off at the round-trip rate
with every step using its own answer, and at 1 / CATCH_UP_WAIT (2x real time) when no
controller answers, never in one burst that would overflow depth-10 queues."""

CATCH_UP_POLL_NS = 100_000
"""Realtime, behind schedule: while a sample waits for its answer, the commands are
looked at this often [ns] (on time they are taken at each deadline)."""

EVENT_LATENCY_S = 0.01
"""Realtime under the run_nodes loop: how long the simulator's other events (services,
parameters, the diagnostics timer) may wait [s]; its commands do not go through the
executor (:class:`crane_msgs_py.runtime.executor.PolledSubscription`)."""


class SettleGate:
    """Opens once a condition has held for ``settle_s`` without a break.

    For "both directions are matched" before the first sample: discovery reports a match a
    little before the middleware delivers on it, so a sample sent at once can be lost. A
    break (the match lost again) starts the wait over.
    """

    def __init__(self, settle_s: float) -> None:
        self.settle_s = settle_s
        self._since: float | None = None  # [s] when the condition last began to hold

    def update(self, held: bool, now: float) -> bool:
        """The condition's state at ``now`` [s]; True once it has held for ``settle_s``."""
        if not held:
            self._since = None
            return False
        if self._since is None:
            self._since = now
            return False
        return now - self._since >= self.settle_s


class SampleClock:
    """Stamps of the samples and, in realtime mode, their deadlines (integer ns).

    Sample ``n`` (counted from :meth:`start`) has the stamp
    ``t0_stamp + round(n * 1e9 / rate)`` and the deadline ``t0_mono + round(n * 1e9 / rate)``
    on a monotonic clock, so consecutive stamps are one step apart (to the nanosecond for
    rates that do not divide 1e9) and never drift from ``n * dt``.

    Parameters
    ----------
    rate : float
        Samples per second [Hz], > 0.
    max_catch_up_steps : int
        Realtime: a backlog of more samples than this is not caught up (see :meth:`due`).
    steps_per_tick : int
        Realtime: at most this many samples per call of :meth:`due`.
    """

    def __init__(self, rate: float, max_catch_up_steps: int = 250, steps_per_tick: int = 4):
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"rate must be a finite rate > 0 Hz, got {rate!r}")
        self.period_ns = 1e9 / rate
        self.max_catch_up_steps = max(1, int(max_catch_up_steps))
        self.steps_per_tick = max(1, int(steps_per_tick))
        self.n = 0  # samples taken since the time base was (re)set
        self.t0_stamp_ns = 0
        self.t0_mono_ns: int | None = None
        self.overruns = 0
        self.skipped_steps = 0
        self.max_late_ns = 0  # worst lateness seen by due() [ns]; the caller may zero it

    def offset_ns(self, n: int) -> int:
        return round(n * self.period_ns)

    def start(self, mono_ns: int, stamp_ns: int) -> None:
        """Realtime: sample 0 is due at ``mono_ns`` and is stamped ``stamp_ns``."""
        self.t0_mono_ns = int(mono_ns)
        self.t0_stamp_ns = int(stamp_ns)
        self.n = 0

    @property
    def started(self) -> bool:
        return self.t0_mono_ns is not None

    def deadline_ns(self) -> int:
        """Realtime: the monotonic deadline [ns] of the next sample (after :meth:`start`)."""
        return self.t0_mono_ns + self.offset_ns(self.n)

    def take(self) -> int:
        """The stamp [ns] of the next sample; counts it."""
        stamp = self.t0_stamp_ns + self.offset_ns(self.n)
        self.n += 1
        return stamp

    def due(self, mono_ns: int) -> int:
        """Realtime: how many samples to produce now (then :meth:`take` each).

        Every sample whose deadline has passed is due, at most ``steps_per_tick`` per call,
        so a backlog is worked off over several calls. A backlog of more than
        ``max_catch_up_steps`` is dropped instead: one overrun is counted, the skipped
        samples are added to :attr:`skipped_steps`, and the time base restarts at
        ``mono_ns`` with the stamp moved on by the elapsed time (stamps keep tracking the
        clock; they jump by the skipped time). Returns 1 then.
        """
        if self.t0_mono_ns is None:
            raise RuntimeError("SampleClock.due() before start()")
        late = mono_ns - (self.t0_mono_ns + self.offset_ns(self.n))
        if late < 0:
            return 0
        if late > self.max_late_ns:
            self.max_late_ns = late
        backlog = int(late / self.period_ns) + 1
        if backlog > self.max_catch_up_steps:
            self.overruns += 1
            self.skipped_steps += backlog - 1
            self.t0_stamp_ns += self.offset_ns(self.n) + late
            self.t0_mono_ns = int(mono_ns)
            self.n = 0
            return 1
        return min(backlog, self.steps_per_tick)


class LatencyHistogram:
    """Durations in 10 us bins up to 50 ms (beyond: the last bin): percentiles of a long
    run at a fixed memory cost and one integer division per sample."""

    BIN_NS = 10_000
    BINS = 5_000

    def __init__(self) -> None:
        self.hist = [0] * self.BINS
        self.count = 0
        self.max_ns = 0

    def add(self, ns: int) -> None:
        b = ns // self.BIN_NS
        self.hist[(b if b < self.BINS else self.BINS - 1) if b > 0 else 0] += 1
        self.count += 1
        if ns > self.max_ns:
            self.max_ns = ns

    def percentile_us(self, q: float) -> float:
        """Upper edge of the bin holding the q-th percentile [us] (nan when empty)."""
        if not self.count:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.count))
        acc = 0
        for i, n in enumerate(self.hist):
            acc += n
            if acc >= rank:
                return (i + 1) * self.BIN_NS / 1000.0
        return self.BINS * self.BIN_NS / 1000.0


class AnswerTiming:
    """Round trip of the control loop as the plant sees it (for /diagnostics and bench).

    ``published(t, late)`` when a sample goes out, ``answered(t)`` when a force_command
    comes in (monotonic ns). The round trip is publish -> first command after it; a sample
    whose answer has not arrived when the next sample is published is a *missed update*
    (the plant steps on with the previous force). Counting starts at the first answer: the
    samples published before any controller answered (start-up, discovery) are counted
    apart (``samples_before_first_answer``), not as missed updates. ``late`` [ns], when
    given, is how long after its deadline the sample's step began (realtime pacing: the
    timer's jitter). Both go into :class:`LatencyHistogram` bins, so a long run costs no
    memory growth.
    """

    BIN_NS = LatencyHistogram.BIN_NS
    BINS = LatencyHistogram.BINS

    def __init__(self) -> None:
        self.rtt = LatencyHistogram()
        self.lateness = LatencyHistogram()
        self.hist = self.rtt.hist
        self.answers = 0
        self.missed = 0
        self.samples = 0
        self.samples_before_first_answer = 0
        self.judged = 0  # samples published after the first answer (each judges its predecessor)
        self.first_mono_ns: int | None = None  # first sample
        self.last_mono_ns: int | None = None  # latest sample
        self.last_answer_ns = 0  # latest answer (0: none yet)
        self._pending_ns: int | None = None

    def published(self, mono_ns: int, late_ns: int | None = None) -> None:
        if self.answers:
            self.judged += 1
            if self._pending_ns is not None:
                self.missed += 1
        else:
            self.samples_before_first_answer += 1
            if self.first_mono_ns is None:
                self.first_mono_ns = mono_ns
        self._pending_ns = mono_ns
        self.last_mono_ns = mono_ns
        self.samples += 1
        if late_ns is not None:
            self.lateness.add(late_ns)

    @property
    def pending(self) -> bool:
        """The latest sample is not answered yet."""
        return self._pending_ns is not None

    def answered(self, mono_ns: int) -> None:
        t = self._pending_ns
        if t is None or mono_ns < t:
            # a second command for the same sample, one before any sample, or one that
            # arrived before the latest sample went out (the late answer to an earlier one)
            return
        self._pending_ns = None
        self.last_answer_ns = mono_ns
        self.rtt.add(mono_ns - t)
        self.answers += 1

    def percentile_us(self, q: float) -> float:
        """Round trip: upper edge of the bin holding the q-th percentile [us] (nan without
        answers)."""
        return self.rtt.percentile_us(q)

    def rate_hz(self) -> float:
        """Samples per second of wall time, first to latest (nan before two samples)."""
        if self.first_mono_ns is None or self.last_mono_ns == self.first_mono_ns:
            return math.nan
        return (self.samples - 1) * 1e9 / (self.last_mono_ns - self.first_mono_ns)

    def summary(self) -> dict[str, float]:
        late = self.lateness
        return {
            "samples": self.samples,
            "answers": self.answers,
            "samples_before_first_answer": self.samples_before_first_answer,
            "missed_updates": self.missed,
            "missed_pct": 100.0 * self.missed / max(1, self.judged),
            "rtt_p50_us": self.percentile_us(50),
            "rtt_p99_us": self.percentile_us(99),
            "rtt_max_us": self.rtt.max_ns / 1000.0,
            "rate_hz": self.rate_hz(),
            "elapsed_s": (
                (self.last_mono_ns - self.first_mono_ns) * 1e-9
                if self.first_mono_ns is not None
                else 0.0
            ),
            "late_p50_us": late.percentile_us(50),
            "late_p99_us": late.percentile_us(99),
            "late_max_us": late.max_ns / 1000.0,
        }


class RealtimePacer:
    """When the realtime samples go out: on their deadlines, and behind schedule as fast as
    the answers allow (:data:`CATCH_UP_WAIT_NS`).

    ``pacer(now_ns)`` makes the steps that may go at ``now_ns`` (monotonic), at most
    :data:`CATCH_UP_STEPS_PER_TICK` per call, by calling ``step(late_ns)`` (which makes and
    publishes one step, calling ``timing.published``; ``late_ns`` is how long after its
    deadline it began), and returns the monotonic time [ns] at which to call it again.
    Call it again at once when an answer arrives behind schedule. A sample may go at
    ``max(deadline, t)``, ``t`` being when the previous sample was answered, or, while it is
    unanswered, when the previous one went plus the wait. From when it went, not from its
    deadline: after a late wake-up the next sample, due already, still waits for the answer
    to the one just sent (up to the wait) instead of following it at once with the same
    force, a missed update per late wake-up (the rule until 2026-12-22, in the bench's floor
    and in the suite alike). The backlog then goes at the answer rate, and a long stall
    never releases a burst.
    Shared by the simulator and ``scripts/bench_floor.py``, so the floor is paced exactly
    like the suite.

    ``take_answers(now_ns)``, when given, is called first: it takes the commands that
    arrived since the last call (calling ``timing.answered`` with their arrival times).
    While a sample waits for its answer behind schedule, the pacer is then due again
    within :data:`CATCH_UP_POLL_NS`. After each call, :attr:`hold_ns` is the time to the
    next deadline when it returned that deadline, else 0.
    """

    def __init__(
        self,
        clock: SampleClock,
        timing: AnswerTiming,
        step: Callable[[int], None],
        wait_ns: int = CATCH_UP_WAIT_NS,
        burst: int = CATCH_UP_STEPS_PER_TICK,
        take_answers: Callable[[int], None] | None = None,
    ) -> None:
        self.clock = clock
        self.timing = timing
        self.step = step
        self.take_answers = take_answers
        self.wait_ns = wait_ns
        self.burst = burst
        self._could_go = 0  # [ns] when the previous sample could go
        self.hold_ns = 0

    def __call__(self, now: int) -> int:
        if self.take_answers is not None:
            self.take_answers(now)
        wake = self._decide(now)
        if not self.hold_ns and wake > now + CATCH_UP_POLL_NS:
            wake = now + CATCH_UP_POLL_NS  # waiting for an answer: look again soon
        return wake

    def _decide(self, now: int) -> int:
        clock, timing = self.clock, self.timing
        self.hold_ns = 0
        for _ in range(self.burst):
            if not clock.due(now):
                deadline = clock.deadline_ns()
                self.hold_ns = deadline - now
                return deadline
            deadline = clock.deadline_ns()
            if timing.pending:
                t = self._could_go + self.wait_ns
            else:
                t = timing.last_answer_ns
            t = t if t > deadline else deadline
            if now < t:
                return t
            self.step(now - deadline)
            # From when it went, not when it could have: a step that went late (a late
            # wake-up) must not let the next one go at once, before its answer could come
            # (the plant would step twice with one force: a missed update per late wake-up).
            self._could_go = now
        return now  # more are due: again after one callback
