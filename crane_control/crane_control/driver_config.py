"""The hardware driver's parameter schema and configuration, without ROS.

:data:`SCHEMA` is every parameter the ``crane_driver`` node declares
(:class:`~crane_msgs_py.runtime.schema.Param` each): the read-only link to the board
(:data:`CONNECTION`) and the core's tunables (:data:`DRIVER_PARAMS`, the fields of
:class:`DriverConfig`). The node declares exactly it, ``crane_control.paramfiles`` checks
parameter files against it and the table of ``docs/driver.md`` is printed from it
(``python -m crane_control.paramdoc driver``). Each value is checked on its own by its
Param; :func:`validate_config` and :func:`check_connection` add the rules that tie values
together or that a range cannot say. The calibration parameters
(:data:`CALIBRATION_PARAMS`) change what the measurements mean, so the core takes them
only while disarmed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace

from crane_msgs_py.runtime.realtime import MAX_PRIORITY
from crane_msgs_py.runtime.schema import Param, Schema, by_name

NODE_NAME = "crane_driver"

DEFAULT_COUNTS_PER_RADIAN = 16384.0 / (2.0 * math.pi)
"""A 4096-line quadrature encoder on the swing axis (16384 counts/rev) [counts/rad]."""

DEFAULT_REALTIME_PRIORITY = 50
"""SCHED_FIFO priority of every thread of the driver (``realtime_priority``), as
``chrt -f 50`` would give. Refused without CAP_SYS_NICE: then a warning, and normal
scheduling. Why: on a busy machine normal-priority threads wait for a core, and the
watchdog's clock only starts when a force_command is handed over (docs/driver.md,
Measured)."""

_DISARMED = " (only while disarmed)"
_COUNTS = (-(2**31), 2**31 - 1)
_SIGN = (-1, 1)

CONNECTION: Schema = (
    Param(
        "transport", "serial", "", "link to the board", choices=("serial", "udp"), read_only=True
    ),
    Param(
        "serial_port",
        "/dev/ttyUSB0",
        "",
        "serial device of the board (your user in group dialout)",
        read_only=True,
    ),
    Param(
        "baud_rate",
        921600,
        "baud",
        "serial speed (>= 460800 for 1 kHz frames)",
        1,
        20000000,
        read_only=True,
    ),
    Param(
        "udp_host",
        "127.0.0.1",
        "",
        "board address (a non-loopback one: the driver binds on all interfaces)",
        read_only=True,
    ),
    Param("udp_port", 50500, "port", "board UDP port", 1, 65535, read_only=True),
    Param(
        "udp_local_port", 0, "port", "our UDP port (0: any free port)", 0, 65535, read_only=True
    ),
    Param(
        "realtime_priority",
        DEFAULT_REALTIME_PRIORITY,
        "1",
        "SCHED_FIFO priority of the driver's threads (0: normal scheduling)",
        0,
        MAX_PRIORITY,
        read_only=True,
    ),
    Param(
        "autostart",
        False,
        "",
        "configure at start (open the link, check board and calibration; inactive, 0 N); "
        "never activates",
        read_only=True,
    ),
)
"""The node's parameters for the link to the board (read-only; not the core's)."""

CONNECTION_PARAMS = tuple(p.name for p in CONNECTION)

DRIVER_PARAMS: Schema = (
    Param(
        "counts_per_metre",
        100000.0,
        "counts/m",
        "trolley encoder scale" + _DISARMED,
        0.0,
        1e9,
        strict_lo=True,
    ),
    Param(
        "counts_per_radian",
        DEFAULT_COUNTS_PER_RADIAN,
        "counts/rad",
        "swing encoder scale" + _DISARMED,
        0.0,
        1e9,
        strict_lo=True,
    ),
    Param(
        "trolley_zero_counts",
        0,
        "counts",
        "trolley encoder reading at x = 0" + _DISARMED,
        *_COUNTS,
    ),
    Param(
        "swing_zero_counts",
        0,
        "counts",
        "swing encoder reading with the payload at rest" + _DISARMED,
        *_COUNTS,
    ),
    Param(
        "trolley_sign",
        1,
        "1",
        "+1 if trolley counts grow towards +x, else -1" + _DISARMED,
        choices=_SIGN,
    ),
    Param(
        "swing_sign",
        1,
        "1",
        "+1 if swing counts grow with theta, else -1" + _DISARMED,
        choices=_SIGN,
    ),
    Param(
        "force_sign",
        1,
        "1",
        "+1 if a positive wire force pushes the trolley to +x, else -1" + _DISARMED,
        choices=_SIGN,
    ),
    Param(
        "velocity_cutoff_hz",
        20.0,
        "Hz",
        "cutoff of the velocity low-pass",
        0.0,
        500.0,
        strict_lo=True,
    ),
    Param(
        "command_timeout",
        0.02,
        "s",
        "armed and no force_command for this long: 0 N, still armed (a command gap)",
        0.0,
        10.0,
        strict_lo=True,
    ),
    Param(
        "command_grace",
        0.5,
        "s",
        "after command_timeout, how long a command gap may last (0 N, still armed) before "
        "it latches the command_timeout fault; 0: latch at command_timeout",
        0.0,
        10.0,
    ),
    Param(
        "device_timeout",
        0.05,
        "s",
        "armed and no device frame for this long: the device_timeout fault",
        0.0,
        10.0,
        strict_lo=True,
    ),
    Param("max_force", 50.0, "N", "force saturation", 0.0, 1000.0, strict_lo=True),
    Param(
        "max_slew",
        5000.0,
        "N/s",
        "largest rate of change of the applied force",
        0.0,
        1e7,
        strict_lo=True,
    ),
    Param(
        "travel_min",
        -0.05,
        "m",
        "software travel limit at the x-min end: force pushing further out is blocked",
        -100.0,
        100.0,
    ),
    Param(
        "travel_max",
        1.05,
        "m",
        "software travel limit at the x-max end: force pushing further out is blocked",
        -100.0,
        100.0,
    ),
    Param(
        "max_swing",
        0.35,
        "rad",
        "swing angle beyond which an armed driver faults",
        0.0,
        math.pi / 2,
        strict_lo=True,
    ),
)
"""The core's tunables, in the order of :class:`DriverConfig`'s fields."""

CALIBRATION_PARAMS = frozenset(
    {
        "counts_per_metre",
        "counts_per_radian",
        "trolley_zero_counts",
        "swing_zero_counts",
        "trolley_sign",
        "swing_sign",
        "force_sign",
    }
)
"""Parameters that change the meaning of the measurements: refused while armed."""

SCHEMA: Schema = (*CONNECTION, *DRIVER_PARAMS)
"""Every parameter the node declares, in its order."""

PARAMS_BY_NAME = by_name(DRIVER_PARAMS)
_NOT_EMPTY = ("serial_port", "udp_host")


def parameter_names() -> frozenset[str]:
    """Every parameter the ``crane_driver`` node declares (beside rclpy's own)."""
    return frozenset(p.name for p in SCHEMA)


def check_param(name: str, value: object) -> str:
    """Reason ``value`` is unacceptable for driver core parameter ``name``, or ""."""
    spec = PARAMS_BY_NAME.get(name)
    if spec is None:
        return f"unknown driver parameter '{name}'"
    return spec.check(value)


def check_connection(values: Mapping[str, object]) -> str:
    """What the link's ranges cannot say: a device or host name is not empty."""
    for name in _NOT_EMPTY:
        if name in values and values[name] == "":
            return f"{name} must not be empty"
    return ""


@dataclass(frozen=True, slots=True)
class DriverConfig:
    """Every tunable of the driver core (units and ranges in :data:`DRIVER_PARAMS`)."""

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
