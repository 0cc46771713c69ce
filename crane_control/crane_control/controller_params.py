"""The parameters of the controller node ``crane_controller`` and their validation (pure).

The node's whole schema is :func:`schema` (:class:`~crane_msgs_py.runtime.schema.Param` each): the
node (:mod:`crane_control.controller_node`) declares exactly it, the parameter-file checker
(:mod:`crane_control.paramfiles`) checks files against it, and the table of
``docs/controller.md`` is printed from it (:mod:`crane_control.paramdoc`). Parameters:

- ``law``: the active law, one of :data:`crane_control.laws.LAWS`;
- the settings of :data:`SETTINGS` (target, travel limits, saturation, gaps, stale input,
  records per ``controller_state`` message, real-time scheduling);
- ``reference`` and its settings (:data:`REFERENCE`): the path p_d(t) every law tracks
  (:mod:`crane_control.reference`);
- ``plant.<field>`` (:data:`PLANT`): the nominal plant of the model-based laws, the fields
  of :class:`~crane_sim.model.CraneParams` with the units, defaults and ranges of
  :data:`~crane_sim.model.PARAMS`;
- ``<law>.<gain>``: every gain of every law (its ``GAINS``, :func:`law_params`).

Each value is checked on its own by its Param; the rules here tie values together
(:func:`validate_set`).

The target must lie within the travel limits ``[travel_min, travel_max]``: the rail of
about 1 m that the driver protects with the same limits (their defaults are the
driver's). A limit that would leave the current target outside is refused too; set
both in one request to move the rail and the target together.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from crane_control.driver_config import DriverConfig
from crane_control.laws import LAWS
from crane_control.laws.base import ControlLaw
from crane_control.loop import DEFAULT_MAX_FORCE, DEFAULT_MAX_GAP, LOOP_SETTINGS
from crane_control.record_batch import MAX_BATCH
from crane_control.reference import REFERENCES, ReferenceSpec
from crane_msgs_py.runtime.realtime import priority_param
from crane_msgs_py.runtime.schema import Param, Schema, by_name, check_values
from crane_sim.model import PARAM_UNITS, PARAMS, CraneParams

NODE_NAME = "crane_controller"
DEFAULT_LAW = "apdsmc"
"""The paper's controller; ``main_apdsmc`` pins it independently of this constant."""
DEFAULT_TARGET = 0.6
"""p_d of the paper's experiment [m]."""
DEFAULT_STALE_TIMEOUT = 0.01
"""No sample for this long [s] is reported as stale input (10 periods at 1 kHz)."""
STALE_TIMEOUT_MAX = 10.0
DEFAULT_RECORD_BATCH = 10
"""controller_state records per message by default: a message every 10 ms at 1 kHz (the
A/B in docs/performance.md: under load, one message per step starved the logger)."""
TRAVEL_LIMIT = 100.0
"""|travel_min|, |travel_max|, |target_position| <= this [m] (the driver's own bound)."""
_DRIVER = DriverConfig()


SETTINGS: dict[str, Param] = {
    p.name: p
    for p in (
        Param(
            "target_position",
            DEFAULT_TARGET,
            "m",
            "target trolley position p_d, within [travel_min, travel_max]; a new value starts "
            "a new move",
            -TRAVEL_LIMIT,
            TRAVEL_LIMIT,
        ),
        Param(
            "travel_min",
            _DRIVER.travel_min,
            "m",
            "lowest target_position accepted (the rail's x-min end, as the driver's travel_min)",
            -TRAVEL_LIMIT,
            TRAVEL_LIMIT,
        ),
        Param(
            "travel_max",
            _DRIVER.travel_max,
            "m",
            "highest target_position accepted (the rail's x-max end, as the driver's travel_max)",
            -TRAVEL_LIMIT,
            TRAVEL_LIMIT,
        ),
        Param(
            "max_force",
            DEFAULT_MAX_FORCE,
            "N",
            "force saturation: every command satisfies |F| <= max_force",
            0.0,
            LOOP_SETTINGS["max_force"][1],
            strict_lo=True,
        ),
        Param(
            "max_gap",
            DEFAULT_MAX_GAP,
            "s",
            "longest sample gap still integrated; a longer one is skipped (dt = 0)",
            0.0,
            LOOP_SETTINGS["max_gap"][1],
            strict_lo=True,
        ),
        Param(
            "stale_timeout",
            DEFAULT_STALE_TIMEOUT,
            "s",
            "no joint_states sample for this long is reported as stale input",
            0.0,
            STALE_TIMEOUT_MAX,
            strict_lo=True,
        ),
        Param(
            "record_batch",
            DEFAULT_RECORD_BATCH,
            "steps",
            "controller_state records per message (the logger is not in the loop: a batch "
            "saves a message per step)",
            1,
            MAX_BATCH,
            read_only=True,
        ),
        priority_param("the controller's"),
    )
}
"""The node's settings besides the law, the reference, the plant and the gains."""

_REF = ReferenceSpec()
REFERENCE: tuple[Param, ...] = (
    Param(
        "reference",
        _REF.kind,
        "",
        "path p_d(t) every law tracks to target_position: step (the paper), scurve "
        "(jerk-limited), zv or zvd (input shaping for the nominal swing sqrt(g/l)); a new "
        "value starts a new move from where the trolley is",
        choices=REFERENCES,
    ),
    Param(
        "scurve.max_velocity", _REF.max_velocity, "m/s", "scurve: largest |dp_d/dt|",
        0.0, 100.0, strict_lo=True,
    ),
    Param(
        "scurve.max_acceleration", _REF.max_acceleration, "m/s^2",
        "scurve: largest |d^2 p_d/dt^2|", 0.0, 1e3, strict_lo=True,
    ),
    Param(
        "scurve.max_jerk", _REF.max_jerk, "m/s^3", "scurve: largest |d^3 p_d/dt^3|",
        0.0, 1e5, strict_lo=True,
    ),
    Param(
        "shaper.damping", _REF.damping, "1",
        "zv, zvd: damping ratio of the nominal swing the shaper is designed for (the model "
        "has none)", 0.0, 0.99,
    ),
)  # fmt: skip
"""``reference`` and the settings of the references."""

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
PLANT: tuple[Param, ...] = tuple(
    PARAMS[f].renamed(PLANT_PREFIX + f, f"{desc} (nominal plant of the model-based laws)")
    for f, desc in PLANT_DESCRIPTIONS.items()
)
"""``plant.<field>``: the fields of :class:`~crane_sim.model.CraneParams`, with the units,
defaults and ranges of :data:`crane_sim.model.PARAMS`."""


def law_params(law_name: str, law: type[ControlLaw]) -> tuple[Param, ...]:
    """The gains of ``law`` as the node declares them: ``<law_name>.<gain>``."""
    return tuple(
        g.renamed(f"{law_name}.{g.name}", f"{law_name} law: {g.description}") for g in law.GAINS
    )


def schema(laws: Mapping[str, type[ControlLaw]] = LAWS, default_law: str = DEFAULT_LAW) -> Schema:
    """Every parameter the node declares with the law registry ``laws``, in its order:
    ``law``, :data:`SETTINGS`, :data:`PLANT`, then each law's gains (laws by name)."""
    return (
        Param("law", default_law, "", "control law", choices=tuple(sorted(laws))),
        *SETTINGS.values(),
        *REFERENCE,
        *PLANT,
        *(p for name in sorted(laws) for p in law_params(name, laws[name])),
    )


SCHEMA = schema()
"""The node's schema with the suite's laws (:data:`crane_control.laws.LAWS`)."""


def parameter_names(laws: Mapping[str, type[ControlLaw]] = LAWS) -> frozenset[str]:
    """Every parameter the node declares with the law registry ``laws`` (beside rclpy's
    own ``use_sim_time`` and the like)."""
    return frozenset(p.name for p in schema(laws))


# --- validation: the schema checks each value, the rules below tie them together ------------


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


def reference_from(values: Mapping[str, object]) -> ReferenceSpec:
    """The reference from ``reference``, ``scurve.*``, ``shaper.*`` and the nominal
    ``plant.cable_length`` and ``plant.gravity`` (ValueError with the reason if bad)."""
    return ReferenceSpec(
        str(values["reference"]),
        float(values["scurve.max_velocity"]),
        float(values["scurve.max_acceleration"]),
        float(values["scurve.max_jerk"]),
        float(values[PLANT_PREFIX + "cable_length"]),
        float(values[PLANT_PREFIX + "gravity"]),
        float(values["shaper.damping"]),
    ).checked()


def reference_touched(names) -> bool:
    """Whether setting ``names`` may change the reference."""
    return any(
        n == "reference"
        or n.startswith(("scurve.", "shaper."))
        or n in (PLANT_PREFIX + "cable_length", PLANT_PREFIX + "gravity")
        for n in names
    )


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


def _qualify(law_name: str, reason: str) -> str:
    """Prefix a law's own reason (a cross-gain condition) with the law's name."""
    return f"{law_name}: {reason}"


def _reference_reason(values: Mapping[str, object]) -> str:
    try:
        reference_from(values)
    except ValueError as e:
        return f"reference cannot be planned: {e}"
    return ""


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

    Checks every value on its own (the schema), the travel limits with the target, each
    law's full gain set (the cross-gain conditions of ``Law.validate``), and builds a
    trial instance of the active law with ``make``: a model-based law that cannot be
    synthesised for the nominal plant is refused here.
    """
    reason = check_values(by_name(schema(laws)), values)
    if reason:
        return reason
    reason = check_travel(values, {"target_position": values["target_position"]})
    if reason:
        return reason
    reason = _reference_reason(values)
    if reason:
        return reason
    for law_name in sorted(laws):
        reason = laws[law_name].validate(gains_from(laws[law_name], values))
        if reason:
            return _qualify(law_name, reason)
    return _trial(str(values["law"]), laws, values, make)


def validate_set(
    proposed: Mapping[str, object],
    current: Mapping[str, object],
    laws: Mapping[str, type[ControlLaw]],
    complete: bool = True,
    make: LawBuilder = build_law,
    each_checked: bool = False,
) -> str:
    """Reason a set of parameters, applied together to ``current``, is unacceptable, or "".

    Every proposed value is checked on its own against the schema (skipped when
    ``each_checked``: the node's ``LiveParameters`` has done it),
    then, when ``current`` is ``complete`` (the node has declared everything), the values
    together: the travel limits with the target when one of them changes, each touched
    law's full gain set, and, when the active law, its gains or the plant change, a trial
    instance of the active law (see :func:`validate_config`). One bad value refuses the
    whole set, so an atomic set applies all or nothing.
    """
    if not each_checked:
        reason = check_values(by_name(schema(laws)), proposed)
        if reason:
            return reason
    if not complete:
        return ""
    merged = {**current, **proposed}
    if proposed.keys() & {"target_position", "travel_min", "travel_max"}:
        reason = check_travel(merged, proposed)
        if reason:
            return reason
    if reference_touched(proposed):
        reason = _reference_reason(merged)
        if reason:
            return reason
    touched = {n.partition(".")[0] for n in proposed} & set(laws)
    for law_name in sorted(touched):
        reason = laws[law_name].validate(gains_from(laws[law_name], merged))
        if reason:
            return _qualify(law_name, reason)
    active = str(merged["law"])
    plant_touched = any(n.startswith(PLANT_PREFIX) for n in proposed)
    if "law" in proposed or plant_touched or active in touched:
        return _trial(active, laws, merged, make)
    return ""
