"""The parameters of the controller node ``crane_controller`` and their validation (pure).

The node (:mod:`crane_control.controller_node`) declares exactly what this module lists
(:func:`parameter_names`) and refuses a value with the reasons given here, so the
parameter-file checker (:mod:`crane_control.paramfiles`) and the tests can use both
without ROS. Parameters:

- ``law``: the active law, one of :data:`crane_control.laws.LAWS`;
- the settings of :data:`SETTINGS` (target, travel limits, saturation, gaps, stale input);
- ``plant.<field>``: the nominal plant of the model-based laws, the fields of
  :class:`~crane_sim.model.CraneParams` with the ranges of
  :data:`~crane_sim.model.PARAM_RANGES`;
- ``<law>.<gain>``: every gain of every law (:class:`~crane_control.laws.base.GainSpec`).

The target must lie within the travel limits ``[travel_min, travel_max]``: the rail of
about 1 m that the driver protects with the same limits (their defaults are the
driver's). A limit that would leave the current target outside is refused too; set
both in one request to move the rail and the target together.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import NamedTuple

from crane_control.driver_config import DriverConfig
from crane_control.laws import LAWS
from crane_control.laws.base import ControlLaw
from crane_control.loop import DEFAULT_MAX_FORCE, DEFAULT_MAX_GAP, LOOP_SETTINGS
from crane_control.loop import validate_loop_setting as _validate_loop_setting
from crane_sim.model import PARAM_UNITS, CraneParams, check_range, validate_params

NODE_NAME = "crane_controller"
DEFAULT_LAW = "apdsmc"
"""The paper's controller; ``main_apdsmc`` pins it independently of this constant."""
DEFAULT_TARGET = 0.6
"""p_d of the paper's experiment [m]."""
DEFAULT_STALE_TIMEOUT = 0.01
"""No sample for this long [s] is reported as stale input (10 periods at 1 kHz)."""
STALE_TIMEOUT_MAX = 10.0
TRAVEL_LIMIT = 100.0
"""|travel_min|, |travel_max|, |target_position| <= this [m] (the driver's own bound)."""
_DRIVER = DriverConfig()


class Setting(NamedTuple):
    """One double parameter of the node: default, unit, declared range, description."""

    default: float
    unit: str
    lo: float
    hi: float
    description: str


SETTINGS: dict[str, Setting] = {
    "target_position": Setting(
        DEFAULT_TARGET,
        "m",
        -TRAVEL_LIMIT,
        TRAVEL_LIMIT,
        "target trolley position p_d, within [travel_min, travel_max]; a new value starts "
        "a new move",
    ),
    "travel_min": Setting(
        _DRIVER.travel_min,
        "m",
        -TRAVEL_LIMIT,
        TRAVEL_LIMIT,
        "lowest target_position accepted (the rail's x-min end, as the driver's travel_min)",
    ),
    "travel_max": Setting(
        _DRIVER.travel_max,
        "m",
        -TRAVEL_LIMIT,
        TRAVEL_LIMIT,
        "highest target_position accepted (the rail's x-max end, as the driver's travel_max)",
    ),
    "max_force": Setting(
        DEFAULT_MAX_FORCE, "N", 0.0, LOOP_SETTINGS["max_force"][1], "force saturation, > 0"
    ),
    "max_gap": Setting(
        DEFAULT_MAX_GAP,
        "s",
        0.0,
        LOOP_SETTINGS["max_gap"][1],
        "longest sample gap still integrated; a longer one is skipped (dt = 0)",
    ),
    "stale_timeout": Setting(
        DEFAULT_STALE_TIMEOUT,
        "s",
        0.0,
        STALE_TIMEOUT_MAX,
        "no joint_states sample for this long is reported as stale input, > 0",
    ),
}
"""The node's double settings besides the plant and the gains."""

PLANT_PREFIX = "plant."
PLANT_DESCRIPTIONS = {
    "trolley_mass": "nominal trolley mass m_x",
    "payload_mass": "nominal payload mass m_p",
    "cable_length": "nominal cable length l",
    "gravity": "gravitational acceleration g",
    "friction_coulomb": "nominal Coulomb friction level f0rx of eq. (3)",
    "friction_epsilon": "velocity scale epsilon of the friction tanh, eq. (3)",
    "friction_k_rx": "quadratic friction coefficient k_rx of eq. (3)",
}
"""``plant.<field>``: ranges and units from :mod:`crane_sim.model`."""


def parameter_names(laws: Mapping[str, type[ControlLaw]] = LAWS) -> frozenset[str]:
    """Every parameter the node declares with the law registry ``laws`` (beside rclpy's
    own ``use_sim_time`` and the like)."""
    names = {"law", *SETTINGS, *(PLANT_PREFIX + f for f in PARAM_UNITS)}
    for law_name, cls in laws.items():
        names.update(f"{law_name}.{g.name}" for g in cls.GAINS)
    return frozenset(names)


# --- validation ---------------------------------------------------------------------------


def validate_one(name: str, value: object, laws: Mapping[str, type[ControlLaw]]) -> str:
    """Reason ``value`` is unacceptable for the node parameter ``name`` on its own, or "".
    Names the node does not own (``use_sim_time``, ...) are accepted."""
    if name == "law":
        if not isinstance(value, str) or value not in laws:
            return f"unknown law {value!r}: choose one of {', '.join(sorted(laws))}"
        return ""
    if name in ("max_force", "max_gap"):
        return _validate_loop_setting(name, value)
    if name in SETTINGS:
        s = SETTINGS[name]
        reason = check_range(name, value, s.unit, s.lo, s.hi)
        if not reason and name == "stale_timeout" and not value > 0.0:
            reason = f"stale_timeout must be > 0 and <= {STALE_TIMEOUT_MAX:g} s, got {value!r}"
        return reason
    if name.startswith(PLANT_PREFIX):
        field = name[len(PLANT_PREFIX) :]
        reason = validate_params({field: value})
        return f"plant.{reason}" if reason else ""
    law_name, dot, gain = name.partition(".")
    if dot and law_name in laws:
        reason = laws[law_name].validate({gain: value})
        return _qualify(law_name, gain, reason) if reason else ""
    return ""


def check_travel(values: Mapping[str, object], changed: Mapping[str, object]) -> str:
    """Reason ``travel_min < travel_max`` or ``travel_min <= target_position <=
    travel_max`` fails in the merged ``values``, or "". ``changed`` (the names being set)
    decides whom the reason blames: the target, or the limit that would exclude it."""
    lo, hi = values["travel_min"], values["travel_max"]
    target = values["target_position"]
    if not lo < hi:  # type: ignore[operator]
        return f"travel_min must be < travel_max, got {lo!r} m and {hi!r} m"
    if lo <= target <= hi:  # type: ignore[operator]
        return ""
    if "target_position" in changed:
        return (
            f"target_position must be within the travel limits [{lo:g}, {hi:g}] m "
            f"(travel_min, travel_max), got {target!r}"
        )
    limit = "travel_min" if target < lo else "travel_max"  # type: ignore[operator]
    return (
        f"{limit} {values[limit]!r} m would leave target_position {target:g} m outside the "
        f"travel limits [{lo:g}, {hi:g}] m; move the target first, or set both in one request"
    )


def plant_from(values: Mapping[str, object]) -> CraneParams:
    """The nominal plant from the ``plant.*`` values (ValueError with the reason if bad)."""
    return CraneParams(**{f: float(values[PLANT_PREFIX + f]) for f in PARAM_UNITS}).checked()


def gains_from(law: type[ControlLaw], values: Mapping[str, object]) -> dict[str, object]:
    """The gains of ``law`` from its ``<law>.<gain>`` values."""
    return {g.name: values[f"{law.name}.{g.name}"] for g in law.GAINS}


def build_law(cls: type[ControlLaw], values: Mapping[str, object]) -> ControlLaw:
    """A new instance of ``cls`` with the current gains and nominal plant.

    Raises ValueError (or whatever the law raises) when it cannot run with them.
    """
    plant = plant_from(values)
    law = cls(gains_from(cls, values), plant)
    law.set_plant(plant)  # model-based laws derive their terms from it (after the gains)
    return law


LawBuilder = Callable[[type[ControlLaw], Mapping[str, object]], ControlLaw]


def _qualify(law_name: str, gain: str, reason: str) -> str:
    """Prefix a law's reason with the parameter name (``apdsmc.k_p must be ...``)."""
    if gain and reason.startswith(gain):
        return f"{law_name}.{reason}"
    return f"{law_name}: {reason}"


def _trial(law_name: str, laws, values, make: LawBuilder) -> str:
    try:
        make(laws[law_name], values)
    except Exception as e:  # the law's own reason, whatever it raised
        return f"law '{law_name}' cannot run with these settings: {e}"
    return ""


def validate_config(
    values: Mapping[str, object],
    laws: Mapping[str, type[ControlLaw]],
    make: LawBuilder = build_law,
) -> str:
    """Reason a complete configuration (every parameter of the node) cannot run, or "".

    Checks every value on its own, the travel limits with the target, each law's full
    gain set (the cross-gain conditions of ``Law.validate``), and builds a trial instance
    of the active law with ``make``: a model-based law that cannot be synthesised for the
    nominal plant is refused here.
    """
    for name, value in values.items():
        reason = validate_one(name, value, laws)
        if reason:
            return reason
    reason = check_travel(values, {"target_position": values["target_position"]})
    if reason:
        return reason
    for law_name in sorted(laws):
        reason = laws[law_name].validate(gains_from(laws[law_name], values))
        if reason:
            return _qualify(law_name, "", reason)
    return _trial(str(values["law"]), laws, values, make)


def validate_set(
    proposed: Mapping[str, object],
    current: Mapping[str, object],
    laws: Mapping[str, type[ControlLaw]],
    complete: bool = True,
    make: LawBuilder = build_law,
) -> str:
    """Reason a set of parameters, applied together to ``current``, is unacceptable, or "".

    Every proposed name is checked on its own; then, when ``current`` is ``complete`` (the
    node has declared everything), the merged configuration as a whole: the travel limits
    with the target when one of them changes, each touched law's full gain set, and, when
    the active law, its gains or the plant change, a trial instance of the active law (see
    :func:`validate_config`). One bad value refuses the whole set, so an atomic set
    applies all or nothing.
    """
    for name, value in proposed.items():
        reason = validate_one(name, value, laws)
        if reason:
            return reason
    if not complete:
        return ""
    merged = {**current, **proposed}
    if proposed.keys() & {"target_position", "travel_min", "travel_max"}:
        reason = check_travel(merged, proposed)
        if reason:
            return reason
    touched = {n.partition(".")[0] for n in proposed} & set(laws)
    for law_name in sorted(touched):
        reason = laws[law_name].validate(gains_from(laws[law_name], merged))
        if reason:
            return _qualify(law_name, "", reason)
    active = str(merged["law"])
    plant_touched = any(n.startswith(PLANT_PREFIX) for n in proposed)
    if "law" in proposed or plant_touched or active in touched:
        return _trial(active, laws, merged, make)
    return ""
