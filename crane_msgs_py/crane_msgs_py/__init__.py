"""Topic contract of the overhead crane suite: names, QoS, conversions, validation.

Importing the package itself is cheap and ROS-free, and so are the controller_state codec
(``crane_msgs_py.controller_state``) and the CDR helpers (``crane_msgs_py.cdr``);
``crane_msgs_py.convert`` needs the message packages and ``crane_msgs_py.qos`` needs rclpy.
"""

from crane_msgs_py.state import CraneState, JointIndex, find_joints, state_from_arrays
from crane_msgs_py.topics import (
    CLOCK,
    CONTROLLER_STATE,
    DIAGNOSTICS,
    FORCE_COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
    JOINT_SWING,
    JOINT_TROLLEY,
    PARAMETER_EVENTS,
)

__all__ = [
    "CLOCK",
    "CONTROLLER_STATE",
    "DIAGNOSTICS",
    "FORCE_COMMAND",
    "JOINT_NAMES",
    "JOINT_STATES",
    "JOINT_SWING",
    "JOINT_TROLLEY",
    "PARAMETER_EVENTS",
    "CraneState",
    "JointIndex",
    "find_joints",
    "state_from_arrays",
]
