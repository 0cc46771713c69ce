"""The simulator node's parameter table, without ROS: one row per setting, one validator.

The crane's physical parameters are :class:`crane_sim.model.CraneParams`' (ranges
:data:`crane_sim.model.PARAM_RANGES`, descriptions :data:`CRANE_DESCRIPTIONS`); every other
parameter of the ``crane_sim`` node (initial state, clock mode, timing, disturbance,
lock-step set-up) is a row of :data:`SETTINGS`. The node declares its parameters from
these tables and checks every change with :func:`validate_settings`;
``crane_control.paramfiles`` checks parameter files against :func:`parameter_names`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

from crane_sim.model import (
    PARAM_UNITS,
    CraneParams,
    PayloadPulse,
    PlantState,
    check_range,
    validate_params,
)

MODES = ("realtime", "lockstep")
"""Clock modes of the simulator node (parameter ``mode``)."""

DEFAULT_TICKS_PER_STEP = 2
"""Realtime, spun by another executor than run_nodes' loop: pacing-timer ticks per step."""


@dataclass(frozen=True, slots=True)
class Setting:
    """One simulator parameter beside the crane's physical ones: what the node declares
    (type from ``default``: float, int or str; ``floating_point_range`` / ``integer_range``
    from ``lo``, ``hi``) and what :func:`validate_settings` checks, from one table."""

    name: str
    default: float | int | str
    unit: str
    description: str
    lo: float = 0.0  # inclusive bounds (numbers only)
    hi: float = 0.0
    read_only: bool = False
    choices: tuple[str, ...] = ()  # strings only


SETTINGS: tuple[Setting, ...] = (
    Setting("initial_x", 0.0, "m", "initial trolley position x", -10.0, 10.0),
    Setting("initial_x_dot", 0.0, "m/s", "initial trolley velocity", -10.0, 10.0),
    Setting("initial_theta", 0.0, "rad", "initial swing angle", -math.pi, math.pi),
    Setting("initial_theta_dot", 0.0, "rad/s", "initial swing rate", -20.0, 20.0),
    Setting(
        "rate", 1000.0, "Hz", "plant steps (and joint_states samples) per second", 1.0, 1e4,
        read_only=True,
    ),
    Setting(
        "mode", "realtime", "",
        "clock: realtime steps on the wall clock; lockstep waits for each answer",
        read_only=True, choices=MODES,
    ),
    Setting(
        "command_timeout", 0.05, "s",
        "apply 0 N when no force_command came for this long; 0 = never", 0.0, 10.0,
    ),
    Setting(
        "ticks_per_step", DEFAULT_TICKS_PER_STEP, "ticks",
        "realtime, only when another executor than run_nodes' loop spins the node: "
        "pacing timer ticks per step (more: steps closer to their deadline, more CPU)",
        1, 10, read_only=True,
    ),
    Setting(
        "max_catch_up", 0.25, "s",
        "realtime: longest backlog stepped after a pause, else resync", 0.0, 10.0,
    ),
    Setting(
        "disturbance_force", 0.0, "N", "horizontal force on the payload during the window",
        -100.0, 100.0,
    ),
    Setting(
        "disturbance_start", 8.0, "s", "start of the disturbance, from start/reset", 0.0, 1e4
    ),
    Setting("disturbance_end", 9.0, "s", "end of the disturbance, from start/reset", 0.0, 1e4),
    Setting("kick_theta_dot", 0.1, "rad/s", "swing rate added by ~/kick", -10.0, 10.0),
    Setting(
        "lockstep_steps", 0, "steps", "lockstep: exit after this many steps; 0 = no limit",
        0, 2**31 - 1, read_only=True,
    ),
    Setting(
        "start_min_subscribers", 0, "subscribers",
        "realtime: joint_states subscribers to wait for before the first sample "
        "(0 = start at once)", 0, 100, read_only=True,
    ),
    Setting(
        "lockstep_min_subscribers", 1, "subscribers",
        "lockstep: joint_states subscribers to wait for", 0, 100, read_only=True,
    ),
)  # fmt: skip
"""The simulator's settings; its physical parameters are :class:`CraneParams`' (ranges
:data:`crane_sim.model.PARAM_RANGES`)."""

SETTINGS_BY_NAME = {s.name: s for s in SETTINGS}


CRANE_DESCRIPTIONS = {
    "trolley_mass": "trolley mass m_x",
    "payload_mass": "payload mass m_p (Case 1: 2.05)",
    "cable_length": "cable length l (Case 2: 0.6)",
    "gravity": "gravitational acceleration g",
    "friction_coulomb": "Coulomb friction level f0rx of eq. (3)",
    "friction_epsilon": "velocity scale eps of the tanh in eq. (3)",
    "friction_k_rx": "quadratic friction coefficient k_rx of eq. (3)",
}
"""Descriptions of the physical parameters (units and ranges: :mod:`crane_sim.model`)."""


def parameter_names() -> frozenset[str]:
    """Every parameter the ``crane_sim`` node declares (beside rclpy's own)."""
    return frozenset(PARAM_UNITS) | frozenset(SETTINGS_BY_NAME)


def _check_setting(spec: Setting, v: object) -> str:
    name = spec.name
    if isinstance(spec.default, str):
        if v not in spec.choices:
            return f"{name} must be one of {', '.join(spec.choices)}, got {v!r}"
        return ""
    if isinstance(spec.default, int):
        if isinstance(v, bool) or not isinstance(v, int) or not spec.lo <= v <= spec.hi:
            return f"{name} must be an integer >= {spec.lo:g} and <= {spec.hi:g}, got {v!r}"
        return ""
    return check_range(name, v, spec.unit, spec.lo, spec.hi)


def validate_settings(
    proposed: Mapping[str, object], current: Mapping[str, object] | None = None
) -> str:
    """Check proposed simulator settings by name; ``current`` holds the values in force.

    Returns a reason a user can act on, or "" when the proposal is acceptable. The crane's
    physical parameters go through :func:`crane_sim.model.validate_params`, the others
    through the ranges of :data:`SETTINGS`; names this function does not know (rclpy's
    ``use_sim_time``, say) are accepted.
    """
    reason = validate_params({k: v for k, v in proposed.items() if k in PARAM_UNITS})
    if reason:
        return reason
    for name, v in proposed.items():
        spec = SETTINGS_BY_NAME.get(name)
        if spec is not None:
            reason = _check_setting(spec, v)
            if reason:
                return reason
    merged = {**(current or {}), **proposed}
    if "disturbance_start" in merged and "disturbance_end" in merged:
        start, end = merged["disturbance_start"], merged["disturbance_end"]
        if end < start:
            return (
                f"disturbance_end ({end:g} s) must be >= disturbance_start ({start:g} s); "
                "set both in one request, or move the end first"
            )
    return ""


# --- parameter values -> model objects --------------------------------------------------


def crane_params(values: Mapping[str, object]) -> CraneParams:
    """The physical parameters among the node's parameter values (not validated here)."""
    return CraneParams(**{f.name: float(values[f.name]) for f in fields(CraneParams)})


def initial_state(values: Mapping[str, object]) -> PlantState:
    """The state at start and after each reset, from ``initial_*``."""
    return PlantState(
        float(values["initial_x"]),
        float(values["initial_x_dot"]),
        float(values["initial_theta"]),
        float(values["initial_theta_dot"]),
    )


def disturbance(values: Mapping[str, object]) -> PayloadPulse:
    """The payload force window, from ``disturbance_*``."""
    return PayloadPulse(
        float(values["disturbance_start"]),
        float(values["disturbance_end"]),
        float(values["disturbance_force"]),
    )
