"""What runs around every law: its constants and state, the bumpless-transfer bias, options.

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
from typing import ClassVar

from crane_control.laws.base import ControlLaw, GainSpec, GainValue
from crane_sim.model import REST, CraneParams, PlantState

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


class CachedLaw(ControlLaw):
    """A law written as three plain functions, run with its gains and nominal plant.

    A subclass names them, each a ``staticmethod`` of plain floats and tuples:

    * ``constants(gains, plant) -> c``: the gains and nominal-plant values the law reads,
      computed once per gain or plant change (never per step);
    * ``start(state, target, c) -> z``: the law's internal state at the start of a move;
    * ``step(state, dt, target, c, z) -> (force, z, record)``: one control step, the
      paper's equations; ``record`` holds the values of the fields of ``Record``.

    ``Record`` is a NamedTuple naming the record's fields with their units; ``labels`` is
    derived from it (plus ``f_transfer_n``, the bias below). ``step`` returns a plain
    tuple in that order rather than a ``Record``: building a NamedTuple per step is too
    costly on the node's path (docs/decisions.md). The functions are
    plain Python: the controller node calls them directly, and the offline fast path
    (:mod:`crane_control.compiled`) compiles the very same functions.

    This class keeps ``c`` and ``z`` between steps and adds what is handled once, around
    every law: the bumpless-transfer bias of the module docstring, ``set_target`` keeping
    the law's state (every law here documents that choice), and the atomic refresh of
    gains and plant. ``ControlLaw.__init__`` applies the gains before it stores the plant;
    this class makes the plant available from the start and refreshes once more at the
    end.
    """

    Record: ClassVar[type] = tuple

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "Record" in cls.__dict__:
            cls.labels = (*cls.Record._fields, "f_transfer_n")

    @staticmethod
    def constants(gains: Mapping[str, GainValue], plant: CraneParams) -> tuple:
        """The gains and nominal-plant values ``step`` reads, as one tuple."""
        return ()

    @staticmethod
    def start(state: PlantState, target: float, c: tuple) -> tuple:
        """The internal state at the start of a move (integrators, estimates)."""
        return ()

    @staticmethod
    def step(state: PlantState, dt: float, target: float, c: tuple, z: tuple) -> tuple:
        """One control step: ``(force [N], next z, record values)``."""
        raise NotImplementedError

    def __init__(
        self, gains: Mapping[str, GainValue] | None = None, plant: CraneParams | None = None
    ) -> None:
        self.plant = plant if plant is not None else CraneParams()
        self._bias = 0.0  # [N] transfer bias still applied
        self._bias_rec = (0.0,)  # the same, as the record's last field
        self._tau = float(TRANSFER_TAU.default)
        self._c: tuple = ()
        self._z: tuple = ()
        self._rec: tuple = (0.0,) * (len(self.labels) - 1)
        self._step = self.step  # an instance attribute: one look-up less per update
        super().__init__(gains, plant)
        self._gains_changed()
        self._z = self.start(REST, 0.0, self._c)

    def _gains_changed(self) -> None:
        self._tau = float(self.gains.get("transfer_tau", 0.0))
        if self._tau <= 0.0:
            self._set_bias(0.0)
        self._c = self.constants(self.gains, self.plant)
        self._refresh()

    def _refresh(self) -> None:
        """Hook: adapt the internal state ``_z`` to new constants (a smaller bound)."""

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

    # --- run -------------------------------------------------------------------------

    def reset(self, state: PlantState, target: float) -> None:
        """New move: the law's ``start`` state, no transfer bias."""
        self.target = target
        self._z = self.start(state, target, self._c)
        self._set_bias(0.0)

    def set_target(self, state: PlantState, target: float) -> None:
        """New p_d while running: the law's state is kept (see each law's docstring)."""
        self.target = target

    def update(self, state: PlantState, dt: float) -> float:
        f, self._z, self._rec = self._step(state, dt, self.target, self._c, self._z)
        if self._bias:
            return f + self._transfer(dt)
        return f

    def record(self) -> tuple[float, ...]:
        return self._rec + self._bias_rec

    @property
    def run_constants(self) -> tuple:
        """``c``: what ``constants`` gave for the current gains and nominal plant."""
        return self._c

    @property
    def internal_state(self) -> tuple:
        """``z``: the law's integrators and estimates after the last update."""
        return self._z

    def restore(self, target: float, z: tuple, record: tuple) -> None:
        """Leave the law as a run of ``step`` that ended in ``z`` with ``record`` (without
        the bias field) leaves it, with no transfer bias: the compiled path's hand-back."""
        self.target, self._z, self._rec = target, tuple(z), tuple(record)
        self._set_bias(0.0)

    def named_record(self) -> dict[str, float]:
        """The last update's record by label (``labels``), for reading and tests."""
        return dict(zip(self.labels, self.record(), strict=True))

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
            self._set_bias(b)
        return b

    def _set_bias(self, b: float) -> None:
        self._bias = b
        self._bias_rec = (b,)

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
                self._set_bias(last_force - f0)
                self.update(state, 0.0)  # the record shows the bias from the start
