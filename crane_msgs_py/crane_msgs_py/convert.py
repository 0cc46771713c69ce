"""Message <-> plain-value conversions for joint_states and stamps.

These functions need the message packages (sensor_msgs, builtin_interfaces) but no
running ROS graph and no ``rclpy.init()``. The controller_state record has its own codec,
without message packages: :mod:`crane_msgs_py.controller_state`.
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from crane_msgs_py.state import CraneState, state_from_arrays
from crane_msgs_py.topics import JOINT_NAMES

# --- time ------------------------------------------------------------------------------


def stamp_to_seconds(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds [s]."""
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_stamp(t: float, out: Time | None = None) -> Time:
    """Seconds [s] -> builtin_interfaces/Time, rounded to the nearest nanosecond.

    Raises ValueError for a negative or non-finite time (Time cannot hold it).
    """
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"a stamp must be a finite time >= 0 s, got {t!r}")
    ns = round(t * 1e9)
    out = out if out is not None else Time()
    out.sec, out.nanosec = divmod(ns, 1_000_000_000)
    return out


def nanoseconds_to_stamp(ns: int, out: Time | None = None) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time (exact)."""
    out = out if out is not None else Time()
    out.sec, out.nanosec = divmod(int(ns), 1_000_000_000)
    return out


# --- joint_states ----------------------------------------------------------------------


def crane_state_from_joint_state(msg: JointState) -> tuple[CraneState | None, str]:
    """Validate a JointState and convert it (see :func:`state_from_arrays`).

    Returns ``(None, reason)`` for a rejected sample.
    """
    return state_from_arrays(
        stamp_to_seconds(msg.header.stamp), msg.name, msg.position, msg.velocity, msg.effort
    )


class JointStateWriter:
    """Builds the plant's JointState cheaply at 1 kHz by reusing one message.

    The returned message is overwritten by the next call: publish it before calling
    again (rclpy serialises on ``publish``, so that is safe).
    """

    def __init__(self, frame_id: str = "") -> None:
        self._msg = JointState()
        self._msg.header.frame_id = frame_id
        self._msg.name = list(JOINT_NAMES)

    def write(
        self, stamp_ns: int, x: float, x_dot: float, theta: float, theta_dot: float, force: float
    ) -> JointState:
        """Fill the message: stamp [ns], x [m], x_dot [m/s], theta [rad], theta_dot [rad/s],
        applied force [N]."""
        m = self._msg
        nanoseconds_to_stamp(stamp_ns, m.header.stamp)
        m.position = [x, theta]
        m.velocity = [x_dot, theta_dot]
        m.effort = [force, 0.0]
        return m


def joint_state_from_crane_state(state: CraneState, frame_id: str = "") -> JointState:
    """CraneState -> a new JointState per the contract (names ``[trolley, payload_swing]``)."""
    msg = JointState()
    msg.header.frame_id = frame_id
    seconds_to_stamp(state.stamp, msg.header.stamp)
    msg.name = list(JOINT_NAMES)
    msg.position = [state.x, state.theta]
    msg.velocity = [state.x_dot, state.theta_dot]
    msg.effort = [state.force, 0.0]
    return msg
