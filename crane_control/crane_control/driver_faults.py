"""The hardware driver's modes, latched faults and counters, and what the board's status
bits mean for them. Pure data: :class:`crane_control.driver_core.DriverCore` acts on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from crane_sim.testbed_protocol import Status


class Mode(Enum):
    DISARMED = "disarmed"
    ARMING = "arming"
    ARMED = "armed"
    FAULT = "fault"


class Fault(Enum):
    """Latched faults; the value is the name reported on /diagnostics."""

    COMMAND_TIMEOUT = "command_timeout"
    NON_FINITE_COMMAND = "non_finite_command"
    DEVICE_TIMEOUT = "device_timeout"
    EMERGENCY_STOP = "emergency_stop"  # the board's button
    EMERGENCY_STOP_SERVICE = "emergency_stop_service"  # the ~/emergency_stop service
    AMPLIFIER_FAULT = "amplifier_fault"
    LIMIT_SWITCH_LEFT = "limit_switch_left"
    LIMIT_SWITCH_RIGHT = "limit_switch_right"
    MAX_SWING = "max_swing"
    DEVICE_DISARMED = "device_disarmed"
    ARM_NOT_CONFIRMED = "arm_not_confirmed"
    INTERNAL_ERROR = "internal_error"  # the driver itself failed (a bug): stop safely


WATCHDOG_FAULTS = frozenset(
    {Fault.COMMAND_TIMEOUT, Fault.NON_FINITE_COMMAND, Fault.DEVICE_TIMEOUT}
)

STATUS_FAULTS = (
    (Status.ESTOP, Fault.EMERGENCY_STOP, "the board reports its emergency stop pressed"),
    (Status.AMP_FAULT, Fault.AMPLIFIER_FAULT, "the board reports an amplifier fault"),
    (Status.LIMIT_LEFT, Fault.LIMIT_SWITCH_LEFT, "the x-min end switch is pressed"),
    (Status.LIMIT_RIGHT, Fault.LIMIT_SWITCH_RIGHT, "the x-max end switch is pressed"),
)
STATUS_HINTS = {
    Status.ESTOP: "emergency stop still pressed: release it first",
    Status.AMP_FAULT: "amplifier fault still reported: check the amplifier",
    Status.LIMIT_LEFT: "x-min end switch still pressed: move the trolley off it by hand",
    Status.LIMIT_RIGHT: "x-max end switch still pressed: move the trolley off it by hand",
}


@dataclass(frozen=True, slots=True)
class FaultRecord:
    fault: Fault
    time: float  # [s] host monotonic time it latched
    reason: str


@dataclass(slots=True)
class DriverCounters:
    frames: int = 0  # device states used
    commands: int = 0  # finite force_command messages
    nonfinite_commands: int = 0
    command_gaps: int = 0  # no command for command_timeout while armed or arming: 0 N
    watchdog_trips: int = 0  # latches of a WATCHDOG_FAULTS fault
    fault_trips: int = 0  # latches of any fault
    saturated_outputs: int = 0
    travel_blocked_outputs: int = 0
    slew_limited_outputs: int = 0
    device_restarts: int = 0
    arms: int = 0  # transitions to ARMED
