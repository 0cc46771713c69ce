"""The plain crane-state value and the validation of an incoming joint-state sample.

Pure Python: no rclpy, no message types, so the checks are testable without ROS and
usable by every node (simulator, driver, controller, logger).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from crane_msgs_py.topics import JOINT_NAMES, JOINT_SWING, JOINT_TROLLEY


class CraneState(NamedTuple):
    """One sample of the crane, SI units (REP-103).

    Attributes
    ----------
    stamp : float
        Sample time [s] (header.stamp of the JointState).
    x : float
        Trolley position [m].
    x_dot : float
        Trolley velocity [m/s].
    theta : float
        Payload swing angle [rad], 0 when hanging straight down.
    theta_dot : float
        Swing rate [rad/s].
    force : float
        Force applied to the trolley during the step that produced this sample [N]
        (JointState effort of the trolley joint; 0 if the plant does not report it).
    """

    stamp: float
    x: float
    x_dot: float
    theta: float
    theta_dot: float
    force: float = 0.0


class JointIndex(NamedTuple):
    """Where the trolley and swing joints sit in a JointState's arrays."""

    trolley: int
    swing: int


MAX_ABS_POSITION = 1.0e3
"""Largest |x| [m] a sample may report; beyond it the sample is implausible."""
MAX_ABS_SPEED = 1.0e3
"""Largest |x_dot| [m/s] and |theta_dot| [rad/s] a sample may report."""
MAX_ABS_SWING = math.pi
"""Largest |theta| [rad]: a payload on a cable cannot swing past straight up."""

_CANONICAL = list(JOINT_NAMES)
_CANONICAL_INDEX = JointIndex(0, 1)


def _fmt_names(names: Sequence[str]) -> str:
    return "[" + ", ".join(str(n) for n in names) + "]"


def find_joints(names: Sequence[str]) -> tuple[JointIndex | None, str]:
    """Locate the two crane joints by name.

    Reordered names and extra joints are accepted; a missing joint is not.

    Returns
    -------
    (index, reason)
        ``index`` is None when a joint is missing or duplicated, and ``reason`` then says
        which joints were expected and which were received.
    """
    if names == JOINT_NAMES or list(names) == _CANONICAL:
        # the common case (a tuple from JointStateReader, a list from a message), kept cheap
        return _CANONICAL_INDEX, ""
    found: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in JOINT_NAMES:
            if n in found:
                return None, (
                    f"joint '{n}' appears twice: expected joints {_fmt_names(JOINT_NAMES)}, "
                    f"received {_fmt_names(names)}"
                )
            found[n] = i
    missing = [n for n in JOINT_NAMES if n not in found]
    if missing:
        return None, (
            f"missing joint{'s' if len(missing) > 1 else ''} {_fmt_names(missing)}: "
            f"expected joints {_fmt_names(JOINT_NAMES)}, received {_fmt_names(names)}"
        )
    return JointIndex(found[JOINT_TROLLEY], found[JOINT_SWING]), ""


def state_from_arrays(
    stamp: float,
    names: Sequence[str],
    position: Sequence[float],
    velocity: Sequence[float],
    effort: Sequence[float] = (),
) -> tuple[CraneState | None, str]:
    """Validate one joint-state sample and convert it to a :class:`CraneState`.

    Checks, in order: the two joints are present (matched by name), ``position`` and
    ``velocity`` have one entry per name, ``effort`` is empty or has one entry per name,
    every value used (stamp, x, x_dot, theta, theta_dot, force) is finite, and plausible:
    |theta| <= pi, |x| <= 1e3 m, |x_dot|, |theta_dot| <= 1e3.

    Returns
    -------
    (state, reason)
        ``state`` is None when the sample is rejected; ``reason`` is then a sentence a
        user can act on. On success ``reason`` is the empty string.
    """
    idx, reason = find_joints(names)
    if idx is None:
        return None, reason
    n = len(names)
    if len(position) != n or len(velocity) != n:
        return None, (
            f"array lengths do not match the {n} joint names {_fmt_names(names)}: "
            f"position has {len(position)}, velocity has {len(velocity)}"
        )
    ne = len(effort)
    if ne not in (0, n):
        return None, (
            f"effort has {ne} entries; expected 0 or {n} (one per joint {_fmt_names(names)})"
        )
    t, s = idx
    x, x_dot, theta, theta_dot = position[t], velocity[t], position[s], velocity[s]
    force = effort[t] if ne else 0.0
    isf = math.isfinite
    if not (isf(x) and isf(x_dot) and isf(theta) and isf(theta_dot) and isf(force) and isf(stamp)):
        bad = [
            f"{k}={v!r}"
            for k, v in (
                ("stamp", stamp),
                (f"{JOINT_TROLLEY}.position", x),
                (f"{JOINT_TROLLEY}.velocity", x_dot),
                (f"{JOINT_SWING}.position", theta),
                (f"{JOINT_SWING}.velocity", theta_dot),
                (f"{JOINT_TROLLEY}.effort", force),
            )
            if not isf(v)
        ]
        return None, "non-finite value" + ("s " if len(bad) > 1 else " ") + ", ".join(bad)
    # Finite but absurd values (a glitch, a wrong scale) are rejected too: one of them fed
    # to a law with an integrator (APD-SMC's int(theta)) would pin the force for good.
    if abs(theta) > MAX_ABS_SWING:
        return None, f"implausible {JOINT_SWING}.position {theta!r} rad (|theta| <= pi)"
    if abs(x) > MAX_ABS_POSITION:
        return None, f"implausible {JOINT_TROLLEY}.position {x!r} m (|x| <= {MAX_ABS_POSITION:g})"
    if abs(x_dot) > MAX_ABS_SPEED or abs(theta_dot) > MAX_ABS_SPEED:
        return None, (
            f"implausible velocity ({JOINT_TROLLEY} {x_dot!r} m/s, {JOINT_SWING} "
            f"{theta_dot!r} rad/s; each |v| <= {MAX_ABS_SPEED:g})"
        )
    return CraneState(stamp, x, x_dot, theta, theta_dot, force), ""
