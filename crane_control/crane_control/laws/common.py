"""Pieces the laws share: cached plant values, the bumpless-transfer bias, 0/1 options.

Pure (``math`` only). Not a law itself; :class:`CachedLaw` sits between
:class:`~crane_control.laws.base.ControlLaw` and the laws of this package.

Bumpless transfer (every law here)
----------------------------------
At a law switch the loop calls ``switch_in(state, target, last_force)``. The laws of the
paper cannot absorb a force difference in their integrators without moving their
equilibrium: APD-SMC and the enhanced coupling controller act on ``x - gamma*int(theta)``,
and since the linearised swing equation (30) integrates to
``l*theta_dot + x_dot + g*int(theta) = const`` (friction does not enter it), every offset
given to ``int(theta)`` at the switch reappears as a final position offset of
``gamma * offset`` = (force difference) / k_p -- 0.2 m for a 10 N difference with
APD-SMC's k_p = 50 N/m. So ``switch_in`` starts the law exactly as ``reset`` does (its
integrators anchored so it still converges to p_d) and adds a *transfer bias*

.. math::  F = F_{law} + b\\,e^{-(t - t_s)/\\tau_{tr}}, \\qquad b = F_{last} - F_{law}(t_s)

which makes the first force equal the last force of the previous law (up to the change of
state over one sample) and then fades with the time constant ``transfer_tau`` [s]. The
bias is ours, not the paper's (the paper never switches laws); ``transfer_tau = 0``
disables it (the force then jumps to the new law's value). ``reset`` and ``set_target``
clear nothing but what their own docstrings say; ``reset`` clears the bias.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from crane_control.laws.base import ControlLaw, GainSpec, GainValue
from crane_sim.model import CraneParams, PlantState

TRANSFER_TAU = GainSpec(
    "transfer_tau",
    0.5,
    "s",
    "time constant of the bias that makes a law switch bumpless (0 = off; not in the paper)",
    0.0,
    60.0,
)
"""The transfer-bias time constant every law of this package carries."""

_BIAS_NEGLIGIBLE = 1e-9  # [N] a bias below this is dropped (saves the exp per step)


def check_option(name: str, value: object, meaning: str) -> str:
    """Reason a 0/1 option has another value, or "". GainSpec is float-only, so options
    are floats that must be exactly 0.0 or 1.0 (``meaning`` explains both)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"{name} must be 0.0 or 1.0 ({meaning}), got {value!r}"
    if value not in (0.0, 1.0):
        return f"{name} must be 0.0 or 1.0 ({meaning}), got {value!r}"
    return ""


class CachedLaw(ControlLaw):
    """A law that caches its gains and the nominal plant as plain floats.

    ``ControlLaw.__init__`` applies the gains before it stores the plant and does not call
    the ``_gains_changed`` hook afterwards; this class makes the plant available to the
    hook from the start and calls it once more at the end, so subclasses can read both
    ``self.gains`` and ``self.plant`` in ``_cache`` (their own refresh, called by
    ``_gains_changed`` after every ``set_gains`` and ``set_plant``).

    It also implements the bumpless transfer described in the module docstring: a
    subclass calls ``self._transfer(dt)`` once per ``update`` and adds the result to its
    force; ``switch_in`` sets the bias with ``update(state, 0.0)``, so ``update`` with
    ``dt = 0`` must leave every integrator and estimate unchanged (it must anyway: the loop
    uses dt = 0 on the first sample after a reset and after a gap).
    """

    def __init__(
        self, gains: Mapping[str, GainValue] | None = None, plant: CraneParams | None = None
    ) -> None:
        self.plant = plant if plant is not None else CraneParams()
        self._bias = 0.0  # [N] transfer bias still applied
        self._tau = float(TRANSFER_TAU.default)
        super().__init__(gains, plant)
        self._gains_changed()

    def _gains_changed(self) -> None:
        self._tau = float(self.gains.get("transfer_tau", 0.0))
        if self._tau <= 0.0:
            self._bias = 0.0
        p = self.plant
        # Nominal friction of eq. (3), for the laws that compensate it.
        self._f0 = p.friction_coulomb
        self._eps = p.friction_epsilon
        self._krx = p.friction_k_rx
        self._cache()

    def set_gains(self, gains: Mapping[str, GainValue]) -> None:
        """Apply validated gains atomically: if the refresh fails (an LQR synthesis that
        does not converge), the old gains are restored and ValueError is raised."""
        old = dict(self.gains)
        try:
            super().set_gains(gains)
        except ValueError:
            self.gains = old
            self._gains_changed()
            raise

    def set_plant(self, plant: CraneParams) -> None:
        """New nominal plant, atomically (restored if the refresh fails)."""
        old = self.plant
        try:
            super().set_plant(plant)
        except ValueError:
            self.plant = old
            self._gains_changed()
            raise

    def _cache(self) -> None:
        """Refresh the subclass's cached floats from ``self.gains`` and ``self.plant``."""

    def nominal_friction(self, x_dot: float) -> float:
        """f_rx [N] of eq. (3) with the *nominal* (controller's) friction parameters."""
        return self._f0 * math.tanh(x_dot / self._eps) - self._krx * abs(x_dot) * x_dot

    # --- bumpless transfer -------------------------------------------------------------

    def _transfer(self, dt: float) -> float:
        """The transfer bias [N] for this step (decays by exp(-dt/tau) per step)."""
        b = self._bias
        if b == 0.0:
            return 0.0
        if dt > 0.0:
            b *= math.exp(-dt / self._tau)
            if abs(b) < _BIAS_NEGLIGIBLE:
                b = 0.0
            self._bias = b
        return b

    @property
    def transfer_bias(self) -> float:
        """The transfer bias [N] applied at the last update (0 when none is active)."""
        return self._bias

    def switch_in(self, state: PlantState, target: float, last_force: float) -> None:
        """Take over at ``state`` from a law that applied ``last_force`` [N]: a plain
        :meth:`reset`, plus the transfer bias ``last_force - F(state)`` fading with
        ``transfer_tau`` (see the module docstring for why not an integrator offset)."""
        self.reset(state, target)
        if self._tau > 0.0 and math.isfinite(last_force):
            f0 = self.update(state, 0.0)
            if math.isfinite(f0):
                self._bias = last_force - f0
                self.update(state, 0.0)  # the record shows the bias from the start
