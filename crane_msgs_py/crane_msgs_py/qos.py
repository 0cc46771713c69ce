"""QoS profiles of the suite.

Measured on the 2-core target machines (DESIGN.md, issue 7): reliable delivery with
depth 10 lost no sample at 1 kHz, while depth 1 (reliable or best effort) dropped
0.1-0.8 %. The control loop therefore uses reliable/keep-last-10/volatile.
"""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""joint_states and force_command: the 1 kHz loop."""

LOGGING_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Subscriptions of the logger: a deep queue (1 s at 1 kHz) rides out a disk stall."""

DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""/diagnostics, about 1 Hz."""

CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""/clock in lock-step mode."""

RECORD_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""controller_state, publisher and logger: a deep writer history (1 s at 1 kHz) so a
logger stalled by a VM pause is re-sent what it missed. Volatile on purpose: we tried
transient-local (so a late-matching logger would get the first records) and Fast DDS then
re-delivered history to a reader that had stalled, out of order; start-up order is handled
instead by starting the plant only once the logger is on the graph (scripts/experiment)."""
