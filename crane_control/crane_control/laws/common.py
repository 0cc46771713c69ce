"""A law written as three plain functions and a record type, run with its gains and plant.

Pure (``math`` only). Not a law itself; :class:`CachedLaw` sits between
:class:`~crane_control.laws.base.ControlLaw` and the laws of this package. What every law
shares at run time -- the first sample, finiteness, saturation and the bumpless transfer at
a law switch -- is the loop's (:mod:`crane_control.loop`), not this class's.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import ClassVar

from crane_control.laws.base import TRANSFER_TAU, ControlLaw, GainValue
from crane_sim.model import REST, CraneParams, PlantState

__all__ = ["TRANSFER_TAU", "CachedLaw"]


class CachedLaw(ControlLaw):
    """A law written as three plain functions, run with its gains and nominal plant.

    A subclass names them, each a ``staticmethod`` of plain floats and tuples:

    * ``constants(gains, plant) -> c``: the gains and nominal-plant values the law reads,
      computed once per gain or plant change (never per step);
    * ``start(state, target, c) -> z``: the law's internal state at the start of a move;
    * ``step(state, dt, target, c, z) -> (force, z, record)``: one control step, the
      paper's equations; ``record`` is a ``Record`` built with its field names.

    ``Record`` is a NamedTuple naming the record's fields with their units; ``labels`` is
    its field names. The functions are plain Python: the controller node calls them
    directly, and the offline fast path (:mod:`crane_control.compiled`) compiles the very
    same functions.

    This class keeps ``c`` and ``z`` between steps, ``set_target`` keeping the law's state
    (every law here documents that choice), and refreshes gains and plant atomically.
    ``ControlLaw.__init__`` applies the gains before it stores the plant; this class makes
    the plant available from the start and refreshes once more at the end.
    """

    Record: ClassVar[type] = tuple

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "Record" in cls.__dict__:
            cls.labels = tuple(cls.Record._fields)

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
        """One control step: ``(force [N], next z, Record)``."""
        raise NotImplementedError

    def __init__(
        self, gains: Mapping[str, GainValue] | None = None, plant: CraneParams | None = None
    ) -> None:
        self.plant = plant if plant is not None else CraneParams()
        self._c: tuple = ()
        self._z: tuple = ()
        self._rec: tuple = self.Record(*(0.0,) * len(self.labels))
        self._step = self.step  # an instance attribute: one look-up less per update
        super().__init__(gains, plant)
        self._gains_changed()
        self._z = self.start(REST, 0.0, self._c)

    def _gains_changed(self) -> None:
        self._c = self.constants(self.gains, self.plant)
        self._refresh()

    def _refresh(self) -> None:
        """Hook: adapt the internal state ``_z`` to new constants (a smaller bound)."""

    def set_gains(self, gains: Mapping[str, GainValue]) -> None:
        """Apply validated gains atomically: if the refresh fails (an LQR synthesis that
        does not converge), the old gains are restored and ValueError is raised."""
        with self._restored_on_failure("gains"):
            super().set_gains(gains)

    def set_plant(self, plant: CraneParams) -> None:
        """New nominal plant, atomically (restored if the refresh fails)."""
        with self._restored_on_failure("plant"):
            super().set_plant(plant)

    @contextmanager
    def _restored_on_failure(self, attr: str) -> Iterator[None]:
        """Put ``attr`` back, and the constants with it, when the body raises ValueError."""
        old = copy.copy(getattr(self, attr))
        try:
            yield
        except ValueError:
            setattr(self, attr, old)
            self._gains_changed()
            raise

    # --- run -------------------------------------------------------------------------

    def reset(self, state: PlantState, target: float) -> None:
        """New move: the law's ``start`` state."""
        self.target = target
        self._z = self.start(state, target, self._c)

    def set_target(self, state: PlantState, target: float) -> None:
        """New p_d while running: the law's state is kept (see each law's docstring)."""
        self.target = target

    def update(self, state: PlantState, dt: float) -> float:
        f, self._z, self._rec = self._step(state, dt, self.target, self._c, self._z)
        return f

    def record(self) -> tuple[float, ...]:
        return self._rec

    @property
    def run_constants(self) -> tuple:
        """``c``: what ``constants`` gave for the current gains and nominal plant."""
        return self._c

    @property
    def internal_state(self) -> tuple:
        """``z``: the law's integrators and estimates after the last update."""
        return self._z

    def restore(self, target: float, z: tuple, record: tuple) -> None:
        """Leave the law as a run of ``step`` that ended in ``z`` with ``record`` leaves
        it: the compiled path's hand-back."""
        self.target, self._z, self._rec = target, tuple(z), self.Record(*record)

    def named_record(self) -> dict[str, float]:
        """The last update's record by label (``labels``), for reading and tests."""
        return self._rec._asdict()
