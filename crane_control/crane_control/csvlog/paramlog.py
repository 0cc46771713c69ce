"""Parameters in the run folder: the ``params.yaml`` snapshot and ``events.csv``.

Pure: no rclpy; the node hands over plain values (its ParameterEvent callback converts).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable, Mapping, Sequence

import yaml


def format_value(v: object) -> str:
    """A parameter value as one CSV field: strings as they are, the rest as JSON
    (``true``, ``0.6``, ``[20.0, 20.0, 20.0]``); ``None`` (not set) as ""."""
    if v is None:
        return ""
    if isinstance(v, str):
        return v
    if isinstance(v, tuple):
        v = list(v)
    return json.dumps(v)


class _ParamsDumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):  # type: ignore[misc]
    """SafeDumper with flow-style lists, on libyaml's emitter where PyYAML has it: the
    same text four times faster (the snapshot is written on the executor's thread, in
    the bringup the control loop's)."""


def _flow_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True)


_ParamsDumper.add_representer(list, _flow_list)
_ParamsDumper.add_representer(tuple, _flow_list)


def params_yaml(
    snapshot: Mapping[str, Mapping[str, object]],
    missing: Sequence[str] = (),
    when: str = "",
) -> str:
    """The parameter snapshot in ROS params-file form, ready for ``--params-file``::

        /crane_controller:
          ros__parameters:
            apdsmc.k_p: 50.0

    ``snapshot`` maps a node's fully qualified name to ``{parameter: value}``. Keys stay
    flat (``apdsmc.k_p``), which rcl's parser accepts. Values the parser cannot read back
    (not set, empty arrays: their type is unknown) are left out and named in a comment.
    """
    lines = ["# Parameter snapshot written by crane_logger" + (f" at {when}" if when else "")]
    body: dict[str, dict[str, dict[str, object]]] = {}
    skipped: list[str] = []
    for node in sorted(snapshot):
        params: dict[str, object] = {}
        for name in sorted(snapshot[node]):
            v = snapshot[node][name]
            if v is None or (isinstance(v, (list, tuple)) and len(v) == 0):
                skipped.append(f"{node}:{name}")
                continue
            params[name] = list(v) if isinstance(v, tuple) else v
        body[node] = {"ros__parameters": params}
    for m in missing:
        lines.append(f"# no answer from node '{m}' (not running, or too slow to answer)")
    if skipped:
        lines.append("# left out (not set, or an empty array): " + ", ".join(skipped))
    text = yaml.dump(body, Dumper=_ParamsDumper, default_flow_style=False, sort_keys=False)
    return "\n".join(lines) + "\n" + (text if body else "{}\n")


class ParamHistory:
    """Known parameter values per node, to give every change its old value."""

    def __init__(self) -> None:
        self.known: dict[str, dict[str, object]] = {}

    def seed(self, node: str, values: Mapping[str, object]) -> None:
        """Values from the snapshot; a value already set by a (newer) event wins."""
        k = self.known.setdefault(node, {})
        for name, v in values.items():
            k.setdefault(name, v)

    def changes(
        self,
        node: str,
        new: Mapping[str, object],
        changed: Mapping[str, object],
        deleted: Iterable[str],
    ) -> list[tuple[str, str, object, object]]:
        """``[(name, change, old, new), ...]`` for one ParameterEvent; updates the known
        values. ``change`` is ``new``, ``changed`` or ``deleted``."""
        k = self.known.setdefault(node, {})
        out: list[tuple[str, str, object, object]] = []
        for kind, items in (("new", new), ("changed", changed)):
            for name, v in items.items():
                out.append((name, kind, k.get(name), v))
                k[name] = v
        for name in deleted:
            out.append((name, "deleted", k.pop(name, None), None))
        return out


EVENTS_COLUMNS = ("time_s", "stamp_s", "node", "name", "change", "old", "new")


def events_rows(time_s: float | None, stamp_s: float, node: str, changes: Iterable[tuple]) -> str:
    """CSV lines of ``events.csv`` (quoted where a value holds a comma or quote)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    t = "" if time_s is None else repr(time_s)
    for name, kind, old, new in changes:
        w.writerow([t, repr(stamp_s), node, name, kind, format_value(old), format_value(new)])
    return buf.getvalue()
