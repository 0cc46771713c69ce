"""QoS profiles of the suite.

Reliable everywhere but one reader (the realtime simulator's commands, see
:data:`PLANT_COMMAND_QOS`): at 1 kHz a lost sample or command is a step without an answer. Depth 1
dropped samples; the control loop keeps 100 so a paused controller still answers every
sample, each with its own stamp (measurements: docs/performance.md, "QoS depths").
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

PLANT_COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=CONTROL_QOS.depth,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""The realtime simulator's force_command reader: best effort. The plant takes the newest
command at its next step, so a resent one would come too late to be used, and a reliable
reader makes the controller's writer keep a heartbeat/acknowledgement exchange going, which
wakes the middleware's event thread several times per step. It matches the controller's
reliable writer, as a best-effort reader matches any writer. Lock-step keeps CONTROL_QOS:
there each step waits for its command, so a lost one would stop the run
(docs/performance.md, "Best-effort command reader")."""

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
