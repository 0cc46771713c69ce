"""What :class:`crane_control.loop.ControlLoop` reports: its counters and the result of
one step (pure; re-exported by :mod:`crane_control.loop`)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["LoopCounters", "StepResult"]


@dataclass(slots=True)
class LoopCounters:
    """What the loop dropped or changed, for /diagnostics and the log (since start)."""

    steps: int = 0  # commands produced
    zero_stamps: int = 0  # stamp 0: an unset header
    duplicate_stamps: int = 0  # equal to the last accepted stamp
    old_stamps: int = 0  # out of order: older than the last accepted stamp
    clock_resets: int = 0  # accepted new time bases (see resync_after)
    gaps: int = 0  # resumes after a gap > max_gap (not integrated)
    nonfinite_forces: int = 0  # law outputs (or law errors) replaced by 0 N
    nonfinite_episodes: int = 0  # runs of consecutive non-finite outputs
    law_errors: int = 0  # exceptions raised by the law (included in nonfinite_forces)
    saturated_steps: int = 0
    saturation_episodes: int = 0  # runs of consecutive saturated steps
    restarts: int = 0  # moves started (first sample, restart(), clock reset, law error)

    @property
    def dropped(self) -> int:
        """Samples that produced no command because of their stamp."""
        return self.zero_stamps + self.duplicate_stamps + self.old_stamps


class StepResult:
    """The outcome of one accepted sample. :meth:`ControlLoop.step` returns the same
    object every time (no allocation per step): read it before the next step."""

    __slots__ = (
        "dt",
        "force",
        "force_raw",
        "new_nonfinite_episode",
        "new_saturation_episode",
        "nonfinite",
        "saturated",
    )

    def __init__(self) -> None:
        self.force = 0.0  # [N] command to publish (finite, clamped)
        self.force_raw = 0.0  # [N] law output before the clamp (nan if not finite)
        self.saturated = False  # the clamp changed the force
        self.dt = 0.0  # [s] the dt the law integrated with
        self.new_saturation_episode = False  # first saturated step after unsaturated ones
        self.nonfinite = False  # the law's output was replaced by 0 N
        self.new_nonfinite_episode = False
