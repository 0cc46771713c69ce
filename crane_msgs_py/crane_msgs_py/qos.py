"""QoS profiles of the suite.

Measured on the 2-core target machines (DESIGN.md, issue 7): reliable delivery with
depth 10 lost no sample at 1 kHz on a quiet machine, while depth 1 (reliable or best
effort) dropped 0.1-0.8 %. The control loop uses reliable/keep-last-100/volatile: with
depth 10 a VM pause of the controller overflowed its joint_states queue (108 of 20 016
samples got no command in a 20 s real-time experiment); with depth 100, 0 of 20 112, and
the round trip was unchanged (430 vs 500 us p50, 1090 vs 1250 us p99; one run each,
scripts/experiment, quiet machine). A deeper queue only ever holds samples during a pause,
and each is still integrated with its own stamp.
"""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""joint_states and force_command: the 1 kHz loop (reliable, keep-last 100)."""

RECORD_DEPTH = 20_000
"""History of what the logger reads (20 s at 1 kHz). In lock-step the loop runs as fast as
the simulator and the controller can, and a logger starved of CPU on a loaded machine fell
more than 1000 records behind and lost them (780 of 10 000 in one 10 s run). Nothing is
allocated up front (RSS with depth 1000, 10 000 and 30 000: the same within 0.3 MB); a
backlog costs about 0.7 kB per record on each side while it lasts."""

LOGGING_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=RECORD_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Subscriptions of the logger: a deep queue rides out a disk stall or a starved logger."""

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
    depth=RECORD_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""controller_state, publisher and logger: a deep writer history so a logger stalled by a
VM pause or starved of CPU is re-sent what it missed. Volatile on purpose: we tried
transient-local (so a late-matching logger would get the first records) and Fast DDS then
re-delivered history to a reader that had stalled, out of order; start-up order is handled
instead by starting the plant only once the logger is on the graph (scripts/experiment)."""
