"""The driver's managed life cycle, without ROS: which service works in which state, and the
checks of ``configure``.

``crane_driver`` is a lifecycle node (``rclpy.lifecycle``; docs/driver.md, "Life cycle"):

- **unconfigured** (at start): no link to the board, nothing driven; the parameters can be set;
- ``configure``: open the link, send 0 N + DISARM, wait for the board's first STATE frame
  (:data:`BOARD_WAIT`) and check the calibration against it (:func:`calibration_problem`);
  any failure closes the link again and leaves the node unconfigured with the reason;
- **inactive**: ``joint_states`` is published (reading the sensors is useful before motion),
  the core is disarmed, so the board gets 0 N;
- ``activate``: arms (the core's rules: a fresh state, a fresh force_command ...); refused,
  the node stays inactive and says why;
- **active**: the controller drives; a fault latches as always (0 N, DISARM) and the node
  stays active, so ``~/reset`` and ``~/arm`` bring it back;
- ``deactivate``: disarm and 0 N at once; ``cleanup``: 0 N, DISARM, close the link;
  ``shutdown`` (from any state, and on SIGINT/SIGTERM): 0 N and DISARM, then finalized;
- an exception in a transition goes through error processing: 0 N, DISARM, link closed,
  back to unconfigured.
"""

from __future__ import annotations

import math

from crane_control.driver_calibration import Sample
from crane_control.driver_config import DriverConfig

UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = "unconfigured", "inactive", "active", "finalized"

BOARD_WAIT = 1.0
"""Longest ``configure`` waits for the board's first STATE frame [s]."""

CALIBRATION_MARGIN = 0.10
"""How far outside ``travel_min``..``travel_max`` a measured trolley position may lie at
``configure`` [m]: the end switches sit just beyond the travel limits, so a trolley further
out means a wrong zero, scale or sign, not a trolley standing there."""

SERVICE_STATES: dict[str, tuple[str, ...]] = {
    "arm": (ACTIVE,),
    "disarm": (INACTIVE, ACTIVE),
    "reset": (INACTIVE, ACTIVE),
    "emergency_stop": (INACTIVE, ACTIVE),
}
"""The lifecycle states in which each ``~/<service>`` acts; in the others it is refused."""

_HINTS = {
    UNCONFIGURED: "configure and activate the driver first "
    "(ros2 lifecycle set /crane_driver configure)",
    INACTIVE: "activate the driver to arm (ros2 lifecycle set /crane_driver activate)",
    FINALIZED: "the driver is shut down",
}


def service_refusal(service: str, state: str) -> str:
    """Why ``~/<service>`` is refused in lifecycle state ``state``, or "" if it may act."""
    if state in SERVICE_STATES[service]:
        return ""
    if state == UNCONFIGURED and service != "arm":
        return "unconfigured: no link to the board is open, so nothing is driven"
    return f"~/{service} refused while {state}: {_HINTS.get(state, 'wait for the transition')}"


def calibration_problem(config: DriverConfig, sample: Sample | None) -> str:
    """Why the first sample says the calibration is wrong, or "" (``configure``'s check)."""
    if sample is None:
        return (
            f"no STATE frame from the board within {BOARD_WAIT:g} s: is it powered, "
            "and are the transport parameters right?"
        )
    if not all(math.isfinite(v) for v in (sample.x, sample.theta)):
        return f"calibration gives a non-finite reading (x {sample.x}, theta {sample.theta})"
    lo, hi = config.travel_min - CALIBRATION_MARGIN, config.travel_max + CALIBRATION_MARGIN
    if not lo <= sample.x <= hi:
        return (
            f"calibration puts the trolley at x = {sample.x:+.3f} m, outside the rail "
            f"[{lo:+.3f}, {hi:+.3f}] m: check trolley_zero_counts, counts_per_metre "
            "and trolley_sign"
        )
    return ""
