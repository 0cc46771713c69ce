"""One control step per plant sample: the pure core of the controller node.

The node (``controller_node``) and the offline simulation (``simulate``) both drive this
class, so a run through ROS in lock-step and a run on the pure model give the same
numbers. No rclpy here.

What it guarantees, per sample:

* dt comes from the samples' stamps (integer nanoseconds, so no precision is lost on
  epoch-sized wall-clock stamps), never from the time a callback ran;
* a zero stamp (an unset header), a duplicate, an out-of-order or an old stamp is dropped
  and counted, and produces no command (``step`` returns None), so dt is never <= 0;
* a run of ``resync_after`` consecutive stamps older than the last accepted one is not a
  glitch but a new time base (the plant was restarted, a bag replays from its start): the
  sample that completes the run is accepted and starts a new move, so one bogus stamp
  from the future cannot silence the controller for good;
* a gap longer than ``max_gap`` [s] (the plant stopped, then resumed) is not integrated:
  the step after it uses dt = 0, so integrators and estimates do not wind up over the gap;
  a shorter gap (a few late samples, then a burst) is integrated with its true dt;
* the first sample of a run (and the first after :meth:`ControlLoop.restart`) starts the
  move (``law.reset``) and uses dt = 0;
* a non-finite law output, or an exception raised by the law, becomes 0 N (counted,
  episode flagged) and the law restarts from the next sample, since its internal state
  can no longer be trusted;
* every force is clamped to +-``max_force`` (counted, with the episode flagged so the
  node reports it once, not once per sample);
* a law switch is bumpless (:meth:`ControlLoop.switch_law`): the new law starts as at the
  start of a move, and the loop adds a *transfer bias* that makes its first force the last
  force sent and then fades (see below). The record the node publishes is the law's own
  record followed by this bias, ``f_transfer_n`` (:meth:`ControlLoop.record`).

Bumpless transfer
-----------------
The laws of the paper cannot absorb a force difference in their integrators without
moving their equilibrium: APD-SMC and the enhanced coupling controller act on
``x - gamma*int(theta)``, and since the linearised swing equation (30) integrates to
``l*theta_dot + x_dot + g*int(theta) = const`` (friction does not enter it), every offset
given to ``int(theta)`` at the switch reappears as a final position offset of
``gamma * offset`` = (force difference) / k_p. So the new law starts exactly as ``reset``
starts it (its integrators anchored so it still converges to p_d) and the loop adds

.. math::  F = F_{law} + b\\,e^{-(t - t_s)/\\tau_{tr}}, \\qquad b = F_{last} - F_{law}(t_s)

with ``tau_tr`` the new law's gain ``transfer_tau`` [s] (every law has it,
:data:`~crane_control.laws.base.TRANSFER_TAU`; 0 disables the bias, and the force then
jumps to the new law's value). The bias is ours, not the paper's (the paper never switches
laws); a new move (first sample, restart, clock reset, a law error) clears it.

Reference
---------
The law tracks p_d(t) of the loop's ``reference`` (:mod:`crane_control.reference`): the
law's target is set to p_d(t) before every update. A move's path is planned at its first
sample, from the trolley position there to ``target``, and again after :meth:`restart`,
a clock reset, a new target (:meth:`ControlLoop.set_target`: a new shaped move from where
the trolley is) or a new reference; the law's own restart after a non-finite output keeps
the path. The time along it is the stamp minus the first sample's, so the offline paths
(:func:`crane_control.reference.samples`) get the same values.
"""

from __future__ import annotations

import math

from crane_control.laws.base import TRANSFER_TAU, ControlLaw
from crane_control.loop_results import LoopCounters, StepResult
from crane_control.reference import STEP, ReferenceSpec, evaluate, plan
from crane_sim.model import PlantState

DEFAULT_MAX_FORCE = 100.0
"""Default saturation |F| [N]."""

DEFAULT_MAX_GAP = 0.02
"""Default longest sample gap that is still integrated [s] (20 periods at 1 kHz)."""

DEFAULT_RESYNC_AFTER = 20
"""Consecutive old stamps after which the loop accepts a new time base."""

TRANSFER_LABEL = "f_transfer_n"
"""The record field the loop appends to every law's record: the transfer bias [N]."""

_BIAS_NEGLIGIBLE = 1e-9  # [N] a bias below this is dropped (saves the exp per step)

LOOP_SETTINGS = {
    # name: (unit, upper bound) -- each must be finite, > 0 and <= the bound
    "max_force": ("N", 1e5),
    "max_gap": ("s", 10.0),
}


def validate_loop_setting(name: str, value: object) -> str:
    """Reason ``value`` is unacceptable for the loop setting ``name``, or ""."""
    unit, hi = LOOP_SETTINGS[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"{name} must be a number [{unit}], got {value!r}"
    if not math.isfinite(value):
        return f"{name} must be finite [{unit}], got {value!r}"
    if not 0.0 < value <= hi:
        return f"{name} must be > 0 and <= {hi:g} {unit}, got {value!r}"
    return ""


def command_force(raw: float, max_force: float) -> float:
    """The force [N] sent for the law output ``raw``: 0 N when it is not finite (nan or
    +-inf), else ``raw`` clamped to +-``max_force``. The node's loop and the offline fast
    path (:mod:`crane_control.compiled`) both apply this one rule."""
    if raw - raw != 0.0:  # nan or +-inf (cheaper than math.isfinite on the hot path)
        return 0.0
    return max_force if raw > max_force else (-max_force if raw < -max_force else raw)


def record_labels(law: ControlLaw) -> tuple[str, ...]:
    """The labels of the record published while ``law`` runs: its own, then the bias."""
    return (*law.labels, TRANSFER_LABEL)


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
        Longest sample gap [s] that is still integrated, > 0.
    resync_after : int
        Consecutive old stamps after which a new time base is accepted, >= 1.
    catch_law_errors : bool
        Turn an exception raised by the law into 0 N (the node: a law bug must not stop the
        controller). ``simulate`` passes False so a law bug shows as a traceback.
    reference : ReferenceSpec
        The path p_d(t) to ``target`` (module docstring); the default is the step.

    Attributes
    ----------
    counters : LoopCounters
    last_error : str
        The last exception the law raised, as text ("" if none).
    labels : tuple of str
        The names of :meth:`record` (:func:`record_labels` of the active law).
    """

    def __init__(
        self,
        law: ControlLaw,
        target: float = 0.6,
        max_force: float = DEFAULT_MAX_FORCE,
        max_gap: float = DEFAULT_MAX_GAP,
        resync_after: int = DEFAULT_RESYNC_AFTER,
        catch_law_errors: bool = True,
        reference: ReferenceSpec = STEP,
    ) -> None:
        for name, value in (("max_force", max_force), ("max_gap", max_gap)):
            reason = validate_loop_setting(name, value)
            if reason:
                raise ValueError(reason)
        if not math.isfinite(target):
            raise ValueError(f"target must be finite [m], got {target!r}")
        if isinstance(resync_after, bool) or not isinstance(resync_after, int) or resync_after < 1:
            raise ValueError(f"resync_after must be an integer >= 1, got {resync_after!r}")
        self.law = law
        self.labels = record_labels(law)
        self.target = float(target)  # the end of the move [m]
        self.reference = reference.checked()
        self.reference_position = self.target  # p_d(t) [m] of the last step
        self.reference_velocity = 0.0  # p_d'(t) [m/s] of the last step
        self._replan = True  # plan the path at the next sample
        self._plan: tuple = plan(STEP, self.target, self.target)
        self._plan_ns = 0
        self.max_force = float(max_force)  # [N]
        self.max_gap = float(max_gap)  # [s]
        self.resync_after = resync_after
        self.catch_law_errors = catch_law_errors
        self.counters = LoopCounters()
        self.last_stamp_ns: int | None = None  # [ns] last accepted stamp
        self.last_state: PlantState | None = None
        self.last_force = 0.0  # [N] last command produced
        self.last_error = ""
        self._result = StepResult()
        self._restart = True
        self._backward = 0  # consecutive old stamps
        self._saturating = False
        self._nonfinite = False
        self._bias = 0.0  # [N] transfer bias still applied
        self._bias_rec = (0.0,)  # the same, as the record's last field

    def step(self, state: PlantState, stamp_ns: int) -> StepResult | None:
        """One validated sample in (its stamp in integer nanoseconds), one command out, or
        None for a sample dropped because of its stamp."""
        c = self.counters
        if stamp_ns <= 0:
            c.zero_stamps += 1
            return None
        last = self.last_stamp_ns
        restart = self._restart or last is None
        if last is not None and stamp_ns <= last:
            if stamp_ns == last:
                c.duplicate_stamps += 1
                return None
            self._backward += 1
            if self._backward < self.resync_after:
                c.old_stamps += 1
                return None
            c.clock_resets += 1  # accepted, so not counted as an old stamp
            restart = True
            self._replan = True
        self._backward = 0
        if restart:
            dt = 0.0
        else:
            dt = (stamp_ns - last) * 1e-9
            if dt > self.max_gap:
                c.gaps += 1
                dt = 0.0
        self.last_stamp_ns = stamp_ns
        self.last_state = state
        law = self.law
        if self.reference.kind != "step":
            self._follow(state, stamp_ns, restart)
        if self.catch_law_errors:
            try:
                if restart:
                    self._start(state)
                raw = float(law.update(state, dt))
            except Exception as e:  # a law bug: command zero, count it, start afresh
                c.law_errors += 1
                self.last_error = f"{type(e).__name__} in law '{law.name}': {e}"
                raw = math.nan
        else:
            if restart:
                self._start(state)
            raw = float(law.update(state, dt))
        if self._bias:
            raw += self._transfer(dt)

        r = self._result
        r.dt = dt
        r.force_raw = raw
        m = self.max_force
        # The common case, inside the limits (so finite), is sent as it is; the rest goes
        # through command_force, the rule the compiled path shares.
        force = raw if -m <= raw <= m else command_force(raw, m)
        if raw - raw != 0.0:  # nan or +-inf: 0 N is sent
            c.nonfinite_forces += 1
            r.nonfinite = True
            r.new_nonfinite_episode = not self._nonfinite
            if r.new_nonfinite_episode:
                c.nonfinite_episodes += 1
            self._nonfinite = True
            self._restart = True  # the law's state is suspect: reset it on the next sample
            saturated = False
        else:
            r.nonfinite = r.new_nonfinite_episode = False
            self._nonfinite = False
            saturated = force != raw
        r.force = force
        r.saturated = saturated
        if saturated:
            c.saturated_steps += 1
            r.new_saturation_episode = not self._saturating
            if r.new_saturation_episode:
                c.saturation_episodes += 1
        else:
            r.new_saturation_episode = False
        self._saturating = saturated
        c.steps += 1
        self.last_force = force
        return r

    def _start(self, state: PlantState) -> None:
        self.counters.restarts += 1
        self._restart = False
        self._set_bias(0.0)
        self.law.reset(state, self.reference_position)

    def _follow(self, state: PlantState, stamp_ns: int, restart: bool) -> None:
        """Plan the path if due (from a finite position only), then hand p_d(t) to the law."""
        x = state[0]
        if self._replan and x - x == 0.0:
            self._plan = plan(self.reference, x, self.target)
            self._plan_ns, self._replan = stamp_ns, False
        if self._replan:  # no position to start from yet: aim at the target
            p, v = self.target, 0.0
        else:
            p, v, _ = evaluate(self._plan, (stamp_ns - self._plan_ns) * 1e-9)
        self.reference_position, self.reference_velocity = p, v
        if not restart:
            self.law.target = p

    def record(self) -> tuple[float, ...]:
        """The record of the last step, named by :attr:`labels`: the law's record, then
        the transfer bias [N] added to its force."""
        return self.law.record() + self._bias_rec

    # --- bumpless transfer (module docstring) ------------------------------------------

    @property
    def transfer_bias(self) -> float:
        """The transfer bias [N] added at the last step (0 when none is active)."""
        return self._bias

    def _transfer(self, dt: float) -> float:
        """The bias [N] for this step: decayed by exp(-dt/tau) with the active law's
        ``transfer_tau``, dropped when that is 0 or the bias is negligible."""
        b = self._bias
        tau = self.law.gains.get(TRANSFER_TAU.name, 0.0)
        if not tau > 0.0:
            b = 0.0
        elif dt > 0.0:
            b *= math.exp(-dt / tau)
            if abs(b) < _BIAS_NEGLIGIBLE:
                b = 0.0
        if b != self._bias:
            self._set_bias(b)
        return b

    def _set_bias(self, b: float) -> None:
        self._bias = b
        self._bias_rec = (b,)

    def _switch_in(self, law: ControlLaw, state: PlantState, last_force: float) -> None:
        """Start ``law`` at ``state`` as a new move, with the bias ``last_force - F``."""
        self._set_bias(0.0)
        law.reset(state, self.reference_position)
        tau = law.gains.get(TRANSFER_TAU.name, 0.0)
        if tau > 0.0 and math.isfinite(last_force):
            f0 = float(law.update(state, 0.0))  # dt = 0: no integrator or estimate moves
            if math.isfinite(f0):
                self._set_bias(last_force - f0)

    # --- run-time changes (all take effect on the next step) ---------------------------

    @property
    def running(self) -> bool:
        """A move is in progress (a sample was accepted since the last restart)."""
        return self.last_state is not None and not self._restart

    @property
    def saturating(self) -> bool:
        """The last command was clamped (a saturation episode is in progress)."""
        return self._saturating

    def set_target(self, target: float) -> None:
        """A new p_d [m] starts a new move from the last state (the law decides what that
        means for its integrators; see each law's ``set_target``)."""
        if not math.isfinite(target):
            raise ValueError(f"target must be finite [m], got {target!r}")
        self.target = float(target)
        if self.reference.kind == "step":
            self.reference_position = self.target
        else:  # a new shaped move from where the trolley is, planned at the next sample
            self._replan = True
            if self.running:
                self.reference_position = self.last_state[0]
        if self.running:
            self._guarded(self.law.set_target, self.last_state, self.reference_position)

    def set_reference(self, reference: ReferenceSpec) -> None:
        """A new reference (ValueError with the reason if it cannot be planned): the path
        is planned again at the next sample, from where the trolley is to the target."""
        self.reference = reference.checked()
        self._replan = True
        if reference.kind == "step":
            self.reference_position, self.reference_velocity = self.target, 0.0

    def switch_law(self, law: ControlLaw) -> None:
        """Hand over to ``law`` at the last state: it starts there as a new move, plus the
        fading transfer bias that makes its first force the last force sent (module
        docstring). Before the first sample the new law simply starts with it. Saturation
        applies to the new law's output as to any other."""
        self.law = law
        self.labels = record_labels(law)
        if self.running:
            self._guarded(self._switch_in, law, self.last_state, self.last_force)

    def restart(self) -> None:
        """Clear integrators and estimates: the next sample starts a new move (dt = 0)."""
        self._restart = True
        self._replan = True

    def _guarded(self, fn, *args) -> None:
        if not self.catch_law_errors:
            fn(*args)
            return
        try:
            fn(*args)
        except Exception as e:  # the law could not take over: start it afresh instead
            self.counters.law_errors += 1
            self.last_error = f"{type(e).__name__} in law '{self.law.name}': {e}"
            self._restart = True
