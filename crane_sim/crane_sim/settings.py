"""The simulator node's parameters as one schema, without ROS: :data:`SCHEMA`.

A tuple of :class:`~crane_msgs_py.runtime.schema.Param`: the crane's physical parameters
(:data:`PHYSICAL`: the fields of :class:`crane_sim.model.CraneParams` with the units and
ranges of :data:`crane_sim.model.PARAM_RANGES`), then every other parameter of the
``crane_sim`` node (:data:`SETTINGS`: initial state, clock mode, timing, disturbance,
lock-step set-up, scheduling). The node declares exactly it
(:meth:`~crane_msgs_py.runtime.params.LiveParameters.declare_schema`), each value is checked
by its Param and :func:`validate_settings` adds the one rule that ties two values together
(the disturbance window); ``crane_control.paramfiles`` checks parameter files against it
and ``python -m crane_control.paramdoc sim`` prints the table of ``docs/sim.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields

from crane_msgs_py.runtime.realtime import priority_param
from crane_msgs_py.runtime.schema import Param, Schema, by_name, check_values
from crane_sim.model import PARAMS, PULSE_SHAPES, CraneParams, PayloadPulse, PlantState

NODE_NAME = "crane_sim"

MODES = ("realtime", "lockstep")
"""Clock modes of the simulator node (parameter ``mode``)."""

DEFAULT_TICKS_PER_STEP = 2
"""Realtime, spun by another executor than run_nodes' loop: pacing-timer ticks per step."""

CRANE_DESCRIPTIONS = {
    "trolley_mass": "trolley mass m_x",
    "payload_mass": "payload mass m_p (Case 1: 2.05)",
    "cable_length": "cable length l (Case 2: 0.6)",
    "gravity": "gravitational acceleration g",
    "friction_coulomb": "Coulomb friction level f0rx of eq. (3)",
    "friction_epsilon": "velocity scale eps of the tanh in eq. (3)",
    "friction_k_rx": "quadratic friction coefficient k_rx of eq. (3)",
}
"""What each physical parameter is (units and ranges: :mod:`crane_sim.model`)."""

PHYSICAL: Schema = tuple(
    PARAMS[name].renamed(name, f"{text}; live from the next step")
    for name, text in CRANE_DESCRIPTIONS.items()
)
"""The crane's physical parameters, all live."""

_NEXT_RESET = "; used from the next reset"

SETTINGS: Schema = (
    Param("initial_x", 0.0, "m", "initial trolley position x" + _NEXT_RESET, -10.0, 10.0),
    Param("initial_x_dot", 0.0, "m/s", "initial trolley velocity" + _NEXT_RESET, -10.0, 10.0),
    Param("initial_theta", 0.0, "rad", "initial swing angle" + _NEXT_RESET, -math.pi, math.pi),
    Param("initial_theta_dot", 0.0, "rad/s", "initial swing rate" + _NEXT_RESET, -20.0, 20.0),
    Param(
        "rate", 1000.0, "Hz", "plant steps (and joint_states samples) per second; dt = 1/rate",
        1.0, 1e4, read_only=True,
    ),
    Param(
        "mode", "realtime", "",
        "clock: realtime steps on the wall clock; lockstep waits for each answer",
        read_only=True, choices=MODES,
    ),
    Param(
        "command_timeout", 0.05, "s",
        "apply 0 N when no force_command came for this long (plant time); 0 = never",
        0.0, 10.0,
    ),
    Param(
        "ticks_per_step", DEFAULT_TICKS_PER_STEP, "ticks",
        "realtime, only when another executor than run_nodes' loop spins the node: "
        "pacing timer ticks per step (more: steps closer to their deadline, more CPU)",
        1, 10, read_only=True,
    ),
    Param(
        "max_catch_up", 0.25, "s",
        "realtime: longest backlog stepped after a pause, else resync", 0.0, 10.0,
    ),
    Param(
        "disturbance_force", 0.0, "N",
        "horizontal force on the payload during the window, its peak for half_sine (Case 3, "
        "a 1 deg knock: 0.7646 N for 0.1 s; wind, held at 1 deg: m_p g tan 1 deg = 0.1755 N)",
        -100.0, 100.0,
    ),
    Param(
        "disturbance_shape", "constant", "",
        "constant: the force throughout the window (a push); half_sine: one half sine over "
        "it (a knock)",
        choices=PULSE_SHAPES,
    ),
    Param(
        "disturbance_start", 8.0, "s",
        "start of the disturbance window (start <= t < end, plant time since start/reset)",
        0.0, 1e4,
    ),
    Param(
        "disturbance_end", 9.0, "s",
        "end of the disturbance window, >= disturbance_start (move both in one request, "
        "or the end first)",
        0.0, 1e4,
    ),
    Param("kick_theta_dot", 0.1, "rad/s", "swing rate added by ~/kick", -10.0, 10.0),
    Param(
        "lockstep_steps", 0, "steps", "lockstep: exit after this many steps; 0 = no limit",
        0, 2**31 - 1, read_only=True,
    ),
    Param(
        "start_min_subscribers", 0, "subscribers",
        "realtime: joint_states subscribers to wait for (matched for 0.25 s) before the "
        "first sample (0 = start at once)", 0, 100, read_only=True,
    ),
    Param(
        "lockstep_min_subscribers", 1, "subscribers",
        "lockstep: joint_states subscribers to wait for before state 0", 0, 100,
        read_only=True,
    ),
    Param(
        "start_paused", False, "",
        "wait for ~/start (std_srvs/Trigger) before the first sample: a launcher may start "
        "every process at once and the plant when the graph is ready", read_only=True,
    ),
    priority_param("the simulator's"),
)  # fmt: skip
"""The simulator's parameters beside the physical ones."""

SCHEMA: Schema = PHYSICAL + SETTINGS
"""Every parameter of the ``crane_sim`` node, in the order it declares them."""

_BY_NAME = by_name(SCHEMA)


def parameter_names() -> frozenset[str]:
    """Every parameter the ``crane_sim`` node declares (beside rclpy's own)."""
    return frozenset(_BY_NAME)


def validate_settings(
    proposed: Mapping[str, object], current: Mapping[str, object] | None = None
) -> str:
    """Check proposed simulator parameters by name; ``current`` holds the values in force.

    Returns a reason a user can act on, or "" when the proposal is acceptable: each value
    is checked by its Param of :data:`SCHEMA` (Python numbers: an integer passes for a
    double here, rclpy refuses it for a ROS value), then the disturbance window. Names the
    schema does not hold (rclpy's ``use_sim_time``, say) are accepted.
    """
    reason = check_values(_BY_NAME, proposed, exact=False)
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
        str(values.get("disturbance_shape", "constant")),
    )
