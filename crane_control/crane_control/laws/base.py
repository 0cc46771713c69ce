"""The small interface every control law implements, and the gain schema.

A law is a plain object: ``reset`` it to a state and a target, then call ``update`` once
per control step with the measured state and the step ``dt`` [s]; it returns the force
[N] and keeps its internal record (``labels`` / ``record()``, a tuple with named fields)
for logging. What is the same for every law -- the first sample, finiteness, saturation,
a bumpless law switch -- is done once, around it, by :mod:`crane_control.loop`. No rclpy
here: the controller node maps each :class:`GainSpec` to a ROS parameter
``<law>.<name>``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

from crane_sim.model import CraneParams, PlantState

GainValue = float | tuple[float, ...]


@dataclass(frozen=True, slots=True)
class GainSpec:
    """One tunable gain of a law: the schema the node turns into a ROS parameter.

    ``default`` is a float, or a tuple of floats for vector gains (``sigma``); ``lo`` and
    ``hi`` bound every element (inclusive) and become the parameter's
    ``floating_point_range``. ``strict_lo`` excludes ``lo`` itself (a gain that must be
    > 0 rather than >= 0).
    """

    name: str
    default: GainValue
    unit: str
    description: str
    lo: float
    hi: float
    strict_lo: bool = False
    read_only: bool = False

    @property
    def length(self) -> int:
        """0 for a scalar gain, else the number of elements."""
        return len(self.default) if isinstance(self.default, tuple) else 0

    def check(self, value: object) -> str:
        """Reason ``value`` is unacceptable for this gain, or ""."""
        vals: tuple[object, ...]
        if self.length:
            if not isinstance(value, (list, tuple)):
                return f"{self.name} must be a list of {self.length} numbers [{self.unit}]"
            if len(value) != self.length:
                return (
                    f"{self.name} must have {self.length} elements [{self.unit}], got {len(value)}"
                )
            vals = tuple(value)
        else:
            vals = (value,)
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                return f"{self.name} must be a number [{self.unit}], got {v!r}"
            if not math.isfinite(v):
                return f"{self.name} must be finite [{self.unit}], got {v!r}"
            if v < self.lo or (self.strict_lo and v == self.lo) or v > self.hi:
                op = ">" if self.strict_lo else ">="
                return (
                    f"{self.name} must be {op} {self.lo:g} and <= {self.hi:g} {self.unit}, "
                    f"got {v!r}"
                )
        return ""


TRANSFER_TAU = GainSpec(
    "transfer_tau",
    0.5,
    "s",
    "time constant of the bias that makes a law switch bumpless (0 = off; not in the paper)",
    0.0,
    60.0,
)
"""The gain every law carries for the loop's bumpless transfer (:mod:`crane_control.loop`):
appended to ``GAINS`` of every law class that does not list it."""


class ControlLaw(ABC):
    """Base class of the laws. Subclasses set ``name``, ``GAINS`` and ``labels``.

    Life cycle: ``law = Law(gains, plant)``; ``law.reset(state, target)`` at the start of
    a move; ``force = law.update(state, dt)`` each step; ``law.record()`` after it.
    ``dt`` is the time since the previous update [s], from the samples' stamps: >= 0, and
    exactly 0 on the first update after ``reset`` and after a gap the loop will not
    integrate (see :mod:`crane_control.loop`). Integrate with it; never divide by it.
    A law switch is the loop's: the new law is ``reset`` at the last state and the loop
    adds the fading transfer bias (its time constant is the law's gain ``transfer_tau``).
    """

    name: ClassVar[str] = ""
    GAINS: ClassVar[tuple[GainSpec, ...]] = ()
    labels: tuple[str, ...] = ()
    """Names of the internal record, snake_case with a unit suffix (``s_mps``)."""

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "GAINS" in cls.__dict__ and all(g.name != TRANSFER_TAU.name for g in cls.GAINS):
            cls.GAINS = (*cls.GAINS, TRANSFER_TAU)

    def __init__(
        self, gains: Mapping[str, GainValue] | None = None, plant: CraneParams | None = None
    ) -> None:
        self.gains: dict[str, GainValue] = self.default_gains()
        if gains:
            self.set_gains(gains)
        self.plant = plant if plant is not None else CraneParams()
        self.target = 0.0  # p_d [m]

    # --- gains -------------------------------------------------------------------------

    @classmethod
    def default_gains(cls) -> dict[str, GainValue]:
        return {g.name: g.default for g in cls.GAINS}

    @classmethod
    def gain_spec(cls, name: str) -> GainSpec | None:
        for g in cls.GAINS:
            if g.name == name:
                return g
        return None

    @classmethod
    def validate(cls, gains: Mapping[str, object]) -> str:
        """Reason the (partial) gain set is unacceptable, or "". Subclasses add
        cross-gain conditions by overriding and calling ``super().validate``."""
        for name, value in gains.items():
            spec = cls.gain_spec(name)
            if spec is None:
                return f"law '{cls.name}' has no gain '{name}'"
            reason = spec.check(value)
            if reason:
                return reason
        return ""

    def set_gains(self, gains: Mapping[str, GainValue]) -> None:
        """Apply validated gains; they take effect on the next ``update``."""
        reason = self.validate(gains)
        if reason:
            raise ValueError(reason)
        for k, v in gains.items():
            self.gains[k] = (
                tuple(float(e) for e in v) if isinstance(v, (list, tuple)) else float(v)
            )
        self._gains_changed()

    def _gains_changed(self) -> None:
        """Hook: refresh cached gain values (called after ``set_gains``)."""

    def set_plant(self, plant: CraneParams) -> None:
        """Nominal plant parameters the model-based laws use (not the simulator's)."""
        self.plant = plant.checked()
        self._gains_changed()

    # --- run ---------------------------------------------------------------------------

    @abstractmethod
    def reset(self, state: PlantState, target: float) -> None:
        """Start a move to ``target`` [m] from ``state``: clear integrators/estimates."""

    def set_target(self, state: PlantState, target: float) -> None:
        """A new target while running. Default: start a new move from ``state``."""
        self.reset(state, target)

    @abstractmethod
    def update(self, state: PlantState, dt: float) -> float:
        """One control step: the force [N] to hold until the next sample."""

    @abstractmethod
    def record(self) -> tuple[float, ...]:
        """Internal values of the last update, named by ``labels`` (a NamedTuple)."""
