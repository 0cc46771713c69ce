"""One control step per plant sample: the pure core of the controller node.

The node (``controller_node``) and the offline simulation (``simulate``) both drive this
class, so a run through ROS in lock-step and a run on the pure model give the same
numbers. No rclpy here.

What it guarantees, per sample:

* dt comes from the samples' stamps (integer nanoseconds, so no precision is lost on
  epoch-sized wall-clock stamps), never from the time a callback ran;
* a zero stamp (an unset header), a duplicate, an out-of-order or an old stamp is dropped
  and counted, and produces no command (``step`` returns None);
* a gap longer than ``max_gap`` [s] (the plant stopped, then resumed) is not integrated:
  the step after it uses dt = 0, so integrators and estimates do not wind up over the gap;
  a shorter gap (a few late samples, then a burst) is integrated with its true dt;
* the first sample of a run starts the move (``law.reset``) and uses dt = 0;
* a non-finite law output becomes 0 N (counted), and every force is clamped to
  +-``max_force`` (counted, with the episode flagged so the node reports it once).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from crane_control.laws.base import ControlLaw
from crane_sim.model import PlantState


@dataclass(slots=True)
class LoopCounters:
    """What the loop dropped or changed, for /diagnostics and the log."""

    steps: int = 0  # commands produced
    zero_stamps: int = 0
    stale_stamps: int = 0  # duplicate, out-of-order or older than the last sample
    gaps: int = 0  # resumes after a gap > max_gap (not integrated)
    nonfinite_forces: int = 0  # law outputs replaced by 0 N
    saturated_steps: int = 0
    saturation_episodes: int = 0  # runs of consecutive saturated steps


@dataclass(slots=True)
class StepResult:
    force: float  # [N] command to publish (finite, clamped)
    force_raw: float  # [N] law output before the clamp (nan if it was not finite)
    saturated: bool
    dt: float  # [s] the dt the law integrated with
    new_saturation_episode: bool = False
    nonfinite: bool = False


@dataclass
class ControlLoop:
    """Turns validated samples into forces with ``law``.

    Parameters
    ----------
    law : ControlLaw
        The active law (switch with :meth:`switch_law`).
    target : float
        p_d [m].
    max_force : float
        Saturation |F| <= max_force [N], > 0.
    max_gap : float
        Longest sample gap [s] that is still integrated (default 20 ms, 20 periods).
    """

    law: ControlLaw
    target: float = 0.6
    max_force: float = 100.0
    max_gap: float = 0.02
    counters: LoopCounters = field(default_factory=LoopCounters)
    last_stamp_ns: int | None = None
    last_state: PlantState | None = None
    last_force: float = 0.0
    _saturating: bool = False
    _restart: bool = True

    def step(self, state: PlantState, stamp_ns: int) -> StepResult | None:
        """One sample in, one command out (or None for a dropped sample)."""
        c = self.counters
        if stamp_ns <= 0:
            c.zero_stamps += 1
            return None
        last = self.last_stamp_ns
        if last is not None and stamp_ns <= last:
            c.stale_stamps += 1
            return None
        if self._restart or last is None:
            self.law.reset(state, self.target)
            self._restart = False
            dt = 0.0
        else:
            dt = (stamp_ns - last) * 1e-9
            if dt > self.max_gap:
                c.gaps += 1
                dt = 0.0
        self.last_stamp_ns = stamp_ns
        self.last_state = state

        raw = self.law.update(state, dt)
        nonfinite = not math.isfinite(raw)
        if nonfinite:
            c.nonfinite_forces += 1
            force = 0.0
        else:
            m = self.max_force
            force = m if raw > m else (-m if raw < -m else raw)
        saturated = force != raw and not nonfinite
        new_episode = False
        if saturated:
            c.saturated_steps += 1
            if not self._saturating:
                c.saturation_episodes += 1
                new_episode = True
        self._saturating = saturated
        c.steps += 1
        self.last_force = force
        return StepResult(force, raw, saturated, dt, new_episode, nonfinite)

    # --- run-time changes (all take effect on the next step) ---------------------------

    def set_target(self, target: float) -> None:
        """A new p_d starts a new move from the last state (the law decides what that
        means for its integrators; see each law's ``set_target``)."""
        self.target = target
        if self.last_state is not None and not self._restart:
            self.law.set_target(self.last_state, target)

    def switch_law(self, law: ControlLaw) -> None:
        """Hand over to ``law`` at the last state; the new law's ``switch_in`` decides how
        bumpless the transfer is."""
        if self.last_state is not None and not self._restart:
            law.switch_in(self.last_state, self.target, self.last_force)
        self.law = law

    def restart(self) -> None:
        """Clear integrators and estimates: the next sample starts a new move (dt = 0)."""
        self._restart = True
