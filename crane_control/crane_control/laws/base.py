"""The small interface every control law implements, and its gains' schema.

A law is a plain object: ``reset`` it to a state and a target, then call ``update`` once
per control step with the measured state and the step ``dt`` [s]; it returns the force
[N] and keeps its internal record (``labels`` / ``record()``, a tuple with named fields)
for logging. What is the same for every law -- the first sample, finiteness, saturation,
a bumpless law switch -- is done once, around it, by :mod:`crane_control.loop`. No rclpy
here: the controller node declares each gain (:data:`GainSpec`, a schema
:class:`~crane_msgs_py.runtime.schema.Param`) as a ROS parameter ``<law>.<name>``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import ClassVar

from crane_msgs_py.runtime.schema import Param, by_name, check_values
from crane_sim.model import CraneParams, PlantState

GainValue = float | bool | tuple[float, ...]

GainSpec = Param
"""One tunable gain or option of a law: a :class:`crane_msgs_py.runtime.schema.Param`, named
without the law's prefix (``k_p``; the node declares it as ``<law>.k_p``).

``GainSpec(name, default, unit, description, lo, hi, strict_lo=False)``: the default is a
float (a double parameter), a tuple of floats for a vector gain (``sigma``, a double array
of that length; ``lo`` and ``hi`` bound every element) or a bool for an option
(``use_sign``: a ROS boolean, no range).
"""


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
        return check_values(
            by_name(cls.GAINS),
            gains,
            exact=False,
            unknown=lambda n: f"law '{cls.name}' has no gain '{n}'",
        )

    def set_gains(self, gains: Mapping[str, GainValue]) -> None:
        """Apply validated gains; they take effect on the next ``update``."""
        reason = self.validate(gains)
        if reason:
            raise ValueError(reason)
        for k, v in gains.items():
            self.gains[k] = self.gain_spec(k).coerce(v)  # type: ignore[union-attr]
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
