"""Topic and joint names of the crane suite (see DESIGN.md, "Interface contract").

Topic names are relative so they can be remapped or pushed into a namespace; the two
ROS-wide topics (``/diagnostics``, ``/clock``) are absolute, as in the ROS conventions.
"""

JOINT_STATES = "joint_states"
"""sensor_msgs/JointState, plant -> controller and logger, one sample per plant step."""

FORCE_COMMAND = "force_command"
"""std_msgs/Float64, controller -> plant, trolley force F [N]."""

CONTROLLER_STATE = "controller_state"
"""std_msgs/Float64MultiArray, controller -> logger, one record per control step."""

DIAGNOSTICS = "/diagnostics"
"""diagnostic_msgs/DiagnosticArray, every node, about 1 Hz."""

CLOCK = "/clock"
"""rosgraph_msgs/Clock, published by the simulator in lock-step mode only."""

PARAMETER_EVENTS = "/parameter_events"
"""rcl_interfaces/ParameterEvent, published by rclpy for every parameter change."""

JOINT_TROLLEY = "trolley"
"""Prismatic joint: position x [m], velocity x_dot [m/s], effort = applied force F [N]."""

JOINT_SWING = "payload_swing"
"""Revolute joint: position theta [rad] (0 = hanging straight down), velocity [rad/s]."""

JOINT_NAMES = (JOINT_TROLLEY, JOINT_SWING)
"""Joint order the plants publish; receivers match by name, not by position."""

LOCKSTEP_T0_NS = 1_000_000_000
"""Stamp of the first lock-step sample [ns] (sim time 1 s, then +dt per step).

Not 0: receivers treat a zero stamp as an unset header and drop the sample, and in
lock-step a dropped sample would never be answered. ``crane_control.simulate`` stamps
its samples the same way, so lock-step ROS runs and offline runs see identical dt.
"""
