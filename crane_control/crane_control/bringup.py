"""In-process bringup: simulator, controller and logger on ONE executor in one process.

The same three node classes the separate executables run (the logger
:class:`crane_control.logger_node.CraneLogger`, the controller
:class:`crane_control.controller_node.ControllerNode` with ``law`` defaulting to
``apdsmc``, the simulator :class:`crane_sim.sim_node.CraneSimNode`), created in that order
by :func:`crane_msgs_py.runtime.executor.run_nodes` on one events executor, with the same signal
handling: SIGINT/SIGTERM stops all three within about 50 ms, each node's ``on_shutdown``
runs while publishing still works, in reverse order (the simulator publishes its final
0 N state, the controller its zero force, then the logger closes its run folder; in this
one thread the logger does not see those two last messages), and the process exits 0.
The logger's ``duration`` ends the run as it does for ``scripts/experiment``
(``scripts/experiment --in-process`` runs this module); its ``flush_period`` defaults to
:data:`FLUSH_PERIOD_S` here, since its flushes run on the loop's thread.
The plant starts once the logger has written ``params.yaml`` (:func:`factories`).

Why: the nodes then exchange every message inside one Fast DDS participant on one thread,
so a control step costs about a tenth of the thread wake-ups of three processes (which is
what CPU goes into on these VMs), and the round trip halves; see docs/performance.md.

Parameters come from the command line as for the separate processes. All three nodes
read the same ``--ros-args``: a params file's ``crane_sim:``, ``crane_controller:`` and
``crane_logger:`` sections apply to their node only, and a ``-p`` override applies to every
node that declares that parameter unless it names its node::

    python -m crane_control.bringup --ros-args \\
        --params-file params/testbed.yaml --params-file params/table1.yaml \\
        -p crane_logger:output_dir:=runs/x -p crane_logger:duration:=20.0 \\
        -p crane_sim:mode:=realtime

Topics still go through the middleware (rclpy has no intra-process shortcut), so the
nodes, their parameters, services and topics look exactly as with three processes.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Sequence

from crane_control.controller_node import ControllerNode
from crane_control.logger_node import CraneLogger
from crane_msgs_py.runtime.executor import run_nodes
from crane_sim.sim_node import CraneSimNode

FLUSH_PERIOD_S = 0.01
"""The logger's default ``flush_period`` here [s] (its own: 0.1 s). On the loop's one thread
a flush of 100 ms of rows delays the next step by milliseconds (timer lateness p99 3.6 ms,
1.06 % missed updates); ten times smaller flushes keep it at 110 µs and 0.19 % for 5 points
more CPU (A/B in docs/performance.md)."""


def factories(default_law: str = "apdsmc") -> list:
    """The node factories in start order: logger and controller first, the plant last (so
    the first samples find a controller, as ``scripts/experiment`` starts them).

    The plant starts once the logger has written its parameter snapshot (within the
    logger's ``snapshot_timeout``), besides its own start rules: the snapshot's service
    calls and its write ran between the first steps otherwise, on this one thread, and
    delayed some of them past their period (docs/performance.md)."""
    made: list[CraneLogger] = []

    def logger() -> CraneLogger:
        made.append(CraneLogger(flush_period=FLUSH_PERIOD_S))
        return made[0]

    def plant() -> CraneSimNode:
        node = CraneSimNode()
        node.start_gate = lambda: made[0].snapshot_written
        return node

    return [logger, lambda: ControllerNode(default_law=default_law), plant]


def main(args: Sequence[str] | None = None) -> int:
    """``bringup``: sim + apdsmc controller + logger in one process; 0 after a signal or
    the logger's ``duration``, 2 when a node cannot start."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # as the logger's own main does
    return run_nodes(factories(), args if args is not None else sys.argv)


if __name__ == "__main__":
    sys.exit(main())
