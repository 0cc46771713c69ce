"""What the simulator reports on ``/diagnostics``, without ROS: its problems and its values.

The ``crane_sim`` node asks :class:`SimDiagnostics` for a :class:`Report` once per
diagnostics period and turns it into one ``DiagnosticStatus`` (WARN when there is a
problem); the key/value names are those listed in ``docs/sim.md``. Counters that grow for
ever (overruns, ignored commands) are reported as totals and, in the problems, as what is
new since the previous report; the achieved rate is measured over that window too.
"""

from __future__ import annotations

from typing import NamedTuple

from crane_sim.pacing import AnswerTiming, SampleClock
from crane_sim.plant import Plant


class LockstepView(NamedTuple):
    """Lock-step mode as the node sees it at the time of a report."""

    started: bool  # peers matched, state 0 published
    finished: bool  # lockstep_steps reached
    answer_wait: float  # [s] wall time since the latest sample went out
    last_stamp_s: float  # [s] stamp of that sample


class Report(NamedTuple):
    """One diagnostics period: problems (empty when all is well), the key/value pairs, and
    whether the command timeout holds (the node logs its transitions)."""

    problems: list[str]
    pairs: list[tuple[str, str]]
    timed_out: bool


class SimDiagnostics:
    """The simulator's /diagnostics content, one :meth:`report` per period.

    Parameters
    ----------
    mode, rate : str, float
        The node's clock mode and step rate [Hz] (reported as they are).
    plant, samples, timing : Plant, SampleClock, AnswerTiming
        The node's objects, read at each report (``samples.max_late_ns`` is zeroed by it).
    now : float
        Monotonic time [s] at which the first window begins.
    """

    def __init__(
        self, mode: str, rate: float, plant: Plant, samples: SampleClock, timing: AnswerTiming,
        now: float,
    ) -> None:  # fmt: skip
        self.mode = mode
        self.rate = rate
        self.plant = plant
        self.samples = samples
        self.timing = timing
        self._last_mono = now
        self._last_published = 0
        self._last_overruns = 0
        self._last_ignored = 0

    def report(self, now: float, published: int, lockstep: LockstepView | None) -> Report:
        """The report at monotonic time ``now`` [s], ``published`` samples out so far;
        ``lockstep`` is None in realtime mode."""
        plant, samples = self.plant, self.samples
        window = max(now - self._last_mono, 1e-9)
        rate = (published - self._last_published) / window
        new_overruns = samples.overruns - self._last_overruns
        new_ignored = plant.commands_ignored - self._last_ignored
        self._last_mono = now
        self._last_published = published
        self._last_overruns = samples.overruns
        self._last_ignored = plant.commands_ignored
        max_late_ms = samples.max_late_ns * 1e-6
        samples.max_late_ns = 0

        problems: list[str] = []
        if lockstep is not None:
            state, timed_out = _lockstep_problems(lockstep, plant.command_timeout, problems)
        else:
            timed_out = plant.timed_out
            state = "running"
            if timed_out:
                age = plant.command_age
                problems.append(
                    "command timeout: no force_command received yet, applying 0 N"
                    if age is None
                    else f"command timeout: last force_command {age:.3g} s ago, applying 0 N"
                )
            if new_overruns:
                problems.append(f"{new_overruns} overrun(s): backlog over max_catch_up skipped")
        if new_ignored:
            problems.append(f"ignored {new_ignored} non-finite force_command(s)")

        age = plant.command_age
        pairs = [
            ("mode", self.mode),
            ("state", state),
            ("rate_target_hz", f"{self.rate:g}"),
            ("rate_achieved_hz", f"{rate:.1f}"),
            ("samples_published", str(published)),
            ("steps_since_reset", str(plant.steps)),
            ("plant_time_s", f"{plant.t:.3f}"),
            ("overruns", str(samples.overruns)),
            ("skipped_steps", str(samples.skipped_steps)),
            ("max_lateness_ms", f"{max_late_ms:.3f}"),
            ("command_timeout", "true" if timed_out else "false"),
            ("command_age_s", "none" if age is None else f"{age:.3f}"),
            ("commands_received", str(plant.commands_received)),
            ("commands_ignored_nonfinite", str(plant.commands_ignored)),
            ("applied_force_n", f"{plant.applied_force():g}"),
            ("disturbance_active", "true" if plant.disturbance_active() else "false"),
        ]
        if lockstep is not None:
            pairs.append(("answer_wait_s", f"{lockstep.answer_wait:.3f}"))
        tm = self.timing
        pairs += [
            ("rtt_p50_us", f"{tm.percentile_us(50):.0f}"),
            ("rtt_p99_us", f"{tm.percentile_us(99):.0f}"),
            ("missed_updates", str(tm.missed)),
            ("missed_pct", f"{100.0 * tm.missed / max(1, tm.judged):.3f}"),
            ("late_p99_us", f"{tm.lateness.percentile_us(99):.0f}"),
        ]
        return Report(problems, pairs, timed_out)


def _lockstep_problems(ls: LockstepView, timeout: float, problems: list[str]) -> tuple[str, bool]:
    """Lock-step: the state name and whether the answer is overdue (it never stops the
    plant, which waits for the answer, but it is reported); appends the problems."""
    timed_out = ls.started and not ls.finished and timeout > 0.0 and ls.answer_wait > timeout
    if ls.finished:
        state = "finished"
    elif not ls.started:
        state = "waiting for a joint_states subscriber and a force_command publisher"
        problems.append(state)
    else:
        state = "running"
    if timed_out:
        problems.insert(
            0,
            f"command timeout: no answer to the sample stamped "
            f"{ls.last_stamp_s:.3f} s for {ls.answer_wait:.3g} s",
        )
    return state, timed_out
