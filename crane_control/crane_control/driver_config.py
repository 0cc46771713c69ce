"""The hardware driver's parameter table and configuration, without ROS.

:data:`DRIVER_PARAMS` is the schema of every driver parameter the core uses (unit, range,
whether it changes the calibration); :class:`DriverConfig` holds their values, and
:func:`validate_config` / :func:`check_param` check them with a reason a user can act on.
The ``crane_driver`` node declares its parameters from this table (plus its read-only
:data:`CONNECTION_PARAMS` for the link to the board); ``crane_control.paramfiles`` checks
parameter files against :func:`parameter_names`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

DEFAULT_COUNTS_PER_RADIAN = 16384.0 / (2.0 * math.pi)
"""A 4096-line quadrature encoder on the swing axis (16384 counts/rev) [counts/rad]."""


@dataclass(frozen=True, slots=True)
class DriverParam:
    """Schema of one driver parameter; the node turns it into a ROS parameter."""

    name: str
    default: float | int
    unit: str
    description: str
    lo: float
    hi: float
    kind: str = "float"  # "float", "int" or "sign" (an int that is -1 or +1)
    strict_lo: bool = False
    calibration: bool = False  # changes the meaning of the measurements: only while disarmed


DRIVER_PARAMS: tuple[DriverParam, ...] = (
    DriverParam(
        "counts_per_metre", 100000.0, "counts/m", "trolley encoder scale", 0.0, 1e9,
        strict_lo=True, calibration=True,
    ),
    DriverParam(
        "counts_per_radian", DEFAULT_COUNTS_PER_RADIAN, "counts/rad", "swing encoder scale",
        0.0, 1e9, strict_lo=True, calibration=True,
    ),
    DriverParam(
        "trolley_zero_counts", 0, "counts", "trolley encoder reading at x = 0",
        -(2**31), 2**31 - 1, kind="int", calibration=True,
    ),
    DriverParam(
        "swing_zero_counts", 0, "counts", "swing encoder reading with the payload at rest",
        -(2**31), 2**31 - 1, kind="int", calibration=True,
    ),
    DriverParam(
        "trolley_sign", 1, "1", "+1 if trolley counts grow towards +x, else -1", -1, 1,
        kind="sign", calibration=True,
    ),
    DriverParam(
        "swing_sign", 1, "1", "+1 if swing counts grow with theta, else -1", -1, 1,
        kind="sign", calibration=True,
    ),
    DriverParam(
        "force_sign", 1, "1", "+1 if a positive wire force pushes the trolley to +x, else -1",
        -1, 1, kind="sign", calibration=True,
    ),
    DriverParam(
        "velocity_cutoff_hz", 20.0, "Hz", "cutoff of the velocity low-pass", 0.0, 500.0,
        strict_lo=True,
    ),
    DriverParam(
        "command_timeout", 0.02, "s", "longest gap between force_command messages while armed",
        0.0, 10.0, strict_lo=True,
    ),
    DriverParam(
        "command_grace", 0.5, "s",
        "after command_timeout, how long a command gap may last (0 N, still armed) before "
        "it latches the command_timeout fault; 0: latch at command_timeout", 0.0, 10.0,
    ),
    DriverParam(
        "device_timeout", 0.05, "s", "longest gap between device frames", 0.0, 10.0,
        strict_lo=True,
    ),
    DriverParam("max_force", 50.0, "N", "force saturation", 0.0, 1000.0, strict_lo=True),
    DriverParam(
        "max_slew", 5000.0, "N/s", "largest rate of change of the applied force", 0.0, 1e7,
        strict_lo=True,
    ),
    DriverParam(
        "travel_min", -0.05, "m", "software travel limit at the x-min end", -100.0, 100.0
    ),
    DriverParam(
        "travel_max", 1.05, "m", "software travel limit at the x-max end", -100.0, 100.0
    ),
    DriverParam(
        "max_swing", 0.35, "rad", "swing angle beyond which an armed driver faults", 0.0,
        math.pi / 2, strict_lo=True,
    ),
)  # fmt: skip
PARAMS_BY_NAME = {p.name: p for p in DRIVER_PARAMS}
CALIBRATION_PARAMS = frozenset(p.name for p in DRIVER_PARAMS if p.calibration)

CONNECTION_PARAMS = (
    "transport",
    "serial_port",
    "baud_rate",
    "udp_host",
    "udp_port",
    "udp_local_port",
    "realtime_priority",
)
"""The node's parameters for the link to the board (read-only; not the core's)."""


def parameter_names() -> frozenset[str]:
    """Every parameter the ``crane_driver`` node declares (beside rclpy's own)."""
    return frozenset(PARAMS_BY_NAME) | frozenset(CONNECTION_PARAMS)


def check_param(name: str, value: object) -> str:
    """Reason ``value`` is unacceptable for driver parameter ``name``, or ""."""
    spec = PARAMS_BY_NAME.get(name)
    if spec is None:
        return f"unknown driver parameter '{name}'"
    u = spec.unit
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"{name} must be a number [{u}], got {value!r}"
    if spec.kind in ("int", "sign") and not isinstance(value, int):
        return f"{name} must be an integer [{u}], got {value!r}"
    if not math.isfinite(value):
        return f"{name} must be finite [{u}], got {value!r}"
    if spec.kind == "sign":
        return "" if value in (-1, 1) else f"{name} must be -1 or +1, got {value!r}"
    if value < spec.lo or (spec.strict_lo and value == spec.lo) or value > spec.hi:
        op = ">" if spec.strict_lo else ">="
        return f"{name} must be {op} {spec.lo:g} and <= {spec.hi:g} {u}, got {value!r}"
    return ""


@dataclass(frozen=True, slots=True)
class DriverConfig:
    """Every tunable of the driver core (units in :data:`DRIVER_PARAMS`)."""

    counts_per_metre: float = 100000.0  # [counts/m]
    counts_per_radian: float = DEFAULT_COUNTS_PER_RADIAN  # [counts/rad]
    trolley_zero_counts: int = 0  # [counts]
    swing_zero_counts: int = 0  # [counts]
    trolley_sign: int = 1
    swing_sign: int = 1
    force_sign: int = 1
    velocity_cutoff_hz: float = 20.0  # [Hz]
    command_timeout: float = 0.02  # [s]
    command_grace: float = 0.5  # [s]
    device_timeout: float = 0.05  # [s]
    max_force: float = 50.0  # [N]
    max_slew: float = 5000.0  # [N/s]
    travel_min: float = -0.05  # [m]
    travel_max: float = 1.05  # [m]
    max_swing: float = 0.35  # [rad]

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)

    def validate(self) -> str:
        return validate_config(self.as_dict())

    def with_(self, **changes: float | int) -> DriverConfig:
        """A validated copy (ValueError with the reason if invalid)."""
        cfg = replace(self, **changes)
        reason = cfg.validate()
        if reason:
            raise ValueError(reason)
        return cfg


def validate_config(values: dict[str, object]) -> str:
    """Check a complete or partial set of driver parameters; cross-checks the travel
    limits when both are given. Returns a reason or ""."""
    for name, v in values.items():
        reason = check_param(name, v)
        if reason:
            return reason
    lo, hi = values.get("travel_min"), values.get("travel_max")
    if lo is not None and hi is not None and not lo < hi:  # type: ignore[operator]
        return f"travel_min must be < travel_max, got {lo!r} m and {hi!r} m"
    return ""
