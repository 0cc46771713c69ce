"""The logger node's parameters as one schema, without ROS: :data:`SCHEMA`.

All read-only: they shape the run folder, so they are set at start (``-p``,
``--params-file``). The node (:mod:`crane_control.logger_node`) declares exactly this
tuple of :class:`~crane_msgs_py.runtime.schema.Param`, each start value is checked by its
Param (a bad one stops the start with the reason), ``crane_control.paramfiles`` checks
parameter files against it and ``python -m crane_control.paramdoc logger`` prints the table
of ``docs/logger.md``.
"""

from __future__ import annotations

from dataclasses import replace

from crane_msgs_py.runtime.schema import Param, Schema

NODE_NAME = "crane_logger"

DIAGNOSTIC_NAME = f"{NODE_NAME}: csv log"
"""Name of the logger's status on /diagnostics (a renamed node uses its own name)."""

RECORD_PUBLISHERS_KEY = "record_publishers"
"""Key of that status: the controller_state publishers matched to the logger's reader, as
the reader itself counts them (not the graph: a record sent before the match is never
delivered to it), so a script starts the plant once it is at least 1."""

DEFAULT_SNAPSHOT_NODES = ("crane_sim", "crane_controller")
"""Whose parameters go into ``params.yaml`` by default: the simulated loop's nodes."""

SCHEMA: Schema = (
    Param(
        "output_dir",
        "",
        "",
        "run folder to create; it must not exist (a run is never reused or overwritten), "
        "missing parents are created; empty: runs/<YYYYmmdd-HHMMSS> in the current directory",
        read_only=True,
    ),
    Param(
        "flush_period",
        0.1,
        "s",
        "rows are written to disk at least this often",
        0.001,
        10.0,
        read_only=True,
    ),
    Param(
        "fsync_period",
        1.0,
        "s",
        "log.csv is fsynced this often (0: only at close)",
        0.0,
        3600.0,
        read_only=True,
    ),
    Param(
        "duration",
        0.0,
        "s",
        "finish by itself after this much record time, not interrupted (0: until stopped)",
        0.0,
        1.0e6,
        read_only=True,
    ),
    Param(
        "snapshot_nodes",
        DEFAULT_SNAPSHOT_NODES,
        "",
        "nodes whose parameters are written to params.yaml at start (the logger's own always are)",
        read_only=True,
        length=0,  # any number of nodes
    ),
    Param(
        "snapshot_timeout",
        10.0,
        "s",
        "longest wait for the snapshot nodes to appear and answer",
        0.0,
        600.0,
        read_only=True,
    ),
    Param(
        "plant_samples",
        False,
        "",
        "also subscribe to joint_states and pair every plant sample with its record (an "
        "end-to-end check of the plant's stream; costs a second 1 kHz subscription); off: "
        "samples without a record are counted from the records' samples entry",
        read_only=True,
    ),
    Param(
        "diagnostics_period",
        1.0,
        "s",
        "period of the /diagnostics status",
        0.1,
        60.0,
        read_only=True,
    ),
)
"""Every parameter of the ``crane_logger`` node, in the order it declares them."""


def schema(flush_period: float | None = None) -> Schema:
    """:data:`SCHEMA`, with ``flush_period`` as that parameter's default when given (the
    in-process bringup's; a params file or ``-p`` still sets it)."""
    if flush_period is None:
        return SCHEMA
    return tuple(
        replace(p, default=flush_period) if p.name == "flush_period" else p for p in SCHEMA
    )


def parameter_names() -> frozenset[str]:
    """Every parameter the ``crane_logger`` node declares (beside rclpy's own)."""
    return frozenset(p.name for p in SCHEMA)
