"""Opt-in composed process: the plant (simulator or hardware driver) and the controller on
ONE executor in one process, for users who want the tightest loop.

Like ros2_control's in-process controllers: the existing node classes, unchanged, created
by :func:`crane_msgs_py.runtime.executor.run_nodes` from a list of node factories and spun
on one events executor and one thread, so a sample and its force never cross a process
boundary or wake a second process's threads. Three processes (``sim`` or ``driver``,
``apdsmc``, ``logger``) stay the default; the logger runs on its own beside this one::

    python -m crane_control.compose sim --ros-args \\
        --params-file params/testbed.yaml --params-file params/table1.yaml
    python -m crane_control.compose driver --ros-args --params-file my_testbed.yaml

Parameters and signals work as for the separate processes (:mod:`crane_control.bringup`
has the rules for a ``-p`` seen by several nodes; ``crane_sim:mode:=lockstep`` works too).
Shutdown runs in reverse start order: the plant stops first (the simulator publishes its
final state, the driver commands 0 N), then the controller sends its last zero force.
Each node's ``realtime_priority`` applies to the whole process: the plant's, set last, wins.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

from rclpy.node import Node

from crane_msgs_py.runtime.executor import run_nodes

NodeFactory = Callable[[], Node]


def _controller(default_law: str) -> NodeFactory:
    def make() -> Node:
        from crane_control.controller_node import ControllerNode

        return ControllerNode(default_law=default_law)

    return make


def _sim() -> Node:
    from crane_sim.sim_node import CraneSimNode

    return CraneSimNode()


def _driver() -> Node:
    from crane_control.driver_node import DriverNode

    return DriverNode()


PLANTS: dict[str, NodeFactory] = {"sim": _sim, "driver": _driver}
"""The plant node of each composition (its factory takes no arguments)."""


def factories(plant: str, default_law: str = "apdsmc") -> list[NodeFactory]:
    """Controller first, the plant last (so the first samples find a controller)."""
    if plant not in PLANTS:
        raise ValueError(f"unknown plant {plant!r}: one of {', '.join(PLANTS)}")
    return [_controller(default_law), PLANTS[plant]]


def compose(node_factories: Sequence[NodeFactory], args: Sequence[str]) -> int:
    """Run the nodes of ``node_factories`` in one process on one executor (exit status of
    :func:`run_nodes`: 0 after a signal, 2 when a node cannot start)."""
    return run_nodes(list(node_factories), args)


USAGE = "usage: python -m crane_control.compose {sim|driver} [--ros-args ...]"


def main(args: Sequence[str] | None = None) -> int:
    """``compose PLANT``: the plant and the APD-SMC controller in one process."""
    argv = list(args if args is not None else sys.argv)
    rest = argv[1:]
    if not rest or rest[0] not in PLANTS:
        got = f"unknown plant {rest[0]!r}; " if rest and not rest[0].startswith("-") else ""
        print(f"error: {got}{USAGE}", file=sys.stderr)
        return 2
    return compose(factories(rest[0]), [argv[0], *rest[1:]])


if __name__ == "__main__":
    sys.exit(main())
