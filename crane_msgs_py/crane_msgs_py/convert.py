"""Message <-> plain-value conversions: the only place that knows the message layouts.

These functions need the message packages (sensor_msgs, std_msgs, builtin_interfaces)
but no running ROS graph and no ``rclpy.init()``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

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


# --- controller_state ------------------------------------------------------------------

CONTROLLER_STATE_HEADER = (
    "stamp_s",
    "seq",
    "law_id",
    "x_m",
    "x_dot_mps",
    "theta_rad",
    "theta_dot_radps",
    "target_m",
    "force_raw_n",
    "force_n",
    "saturated",
)
"""Entries every controller_state record starts with, in this order.

``stamp_s`` is the stamp of the joint_states sample the step answered [s]; ``seq`` counts
the controller's published records (0, 1, 2, ...), so a subscriber detects a lost record
exactly. ``force_raw_n`` is the law's output before saturation, ``force_n`` the published command,
``saturated`` is 1.0 when they differ. The law's own record (its labels carry their units,
e.g. ``s_mps``, ``P_hat_1_kg``) follows.
"""


def check_labels(labels: Sequence[str]) -> str:
    """Return a reason if ``labels`` cannot name a record (empty, duplicate, bad chars)."""
    seen: set[str] = set()
    for lab in labels:
        if not lab or not lab.replace("_", "").isalnum() or lab[0].isdigit():
            return f"label {lab!r} is not a snake_case identifier"
        if lab in seen:
            return f"label {lab!r} appears twice"
        seen.add(lab)
    return ""


class ControllerStateWriter:
    """Builds controller_state messages; the layout is rebuilt only when labels change.

    Each entry is labelled by one ``MultiArrayDimension`` (size 1, stride 1), so any
    subscriber can name every value without knowing the law.
    """

    def __init__(self) -> None:
        self._labels: tuple[str, ...] = ()
        self._msg = Float64MultiArray()

    def write(self, labels: Sequence[str], values: Sequence[float]) -> Float64MultiArray:
        labels = tuple(labels)
        if labels != self._labels:
            reason = check_labels(labels)
            if reason:
                raise ValueError(reason)
            self._msg.layout = MultiArrayLayout(
                dim=[MultiArrayDimension(label=lab, size=1, stride=1) for lab in labels],
                data_offset=0,
            )
            self._labels = labels
        if len(values) != len(labels):
            raise ValueError(f"{len(values)} values for {len(labels)} labels")
        self._msg.data = [float(v) for v in values]
        return self._msg


def controller_state_labels(msg: Float64MultiArray) -> tuple[str, ...]:
    """Labels of a controller_state message, in data order."""
    return tuple(d.label for d in msg.layout.dim)


def controller_state_to_dict(msg: Float64MultiArray) -> dict[str, float]:
    """controller_state -> {label: value}. Raises ValueError when labels and data disagree."""
    labels = controller_state_labels(msg)
    data = msg.data
    if len(labels) != len(data):
        raise ValueError(f"controller_state has {len(labels)} labels but {len(data)} values")
    return dict(zip(labels, data, strict=True))
