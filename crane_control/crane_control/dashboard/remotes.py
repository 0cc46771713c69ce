"""The crane nodes the dashboard reaches: their parameters (with descriptors) and services.

One :class:`Remote` per crane node found on the graph. Its parameters are fetched through
the node's own parameter services (list, describe, get: ``AsyncParameterClient``), polled
from the dashboard's timer without blocking (a step that has no answer after
:data:`RETRY_S` is sent again). Only names of :data:`~crane_control.dashboard.settings.
CRANE_NODES` become Remotes, and only what they declare is reachable.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from crane_control.dashboard.protocol import param_entry

RETRY_S = 2.0
"""A parameter request without an answer after this long is sent again [s]."""

TRIGGER = "std_srvs/srv/Trigger"


def fqn(namespace: str, name: str) -> str:
    """Fully qualified node name (``/crane_sim``)."""
    return (namespace.rstrip("/") + "/" + name) if namespace not in ("", "/") else "/" + name


@dataclass
class Remote:
    """One crane node: what the page may reach of it."""

    fqn: str
    name: str
    namespace: str
    client: AsyncParameterClient
    online: bool = True
    services: list[str] = field(default_factory=list)
    entries: dict[str, dict] = field(default_factory=dict)
    loaded: bool = False
    state: str = "wait"  # wait -> list -> describe -> get -> done
    future: object = None
    sent: float = 0.0
    names: list[str] = field(default_factory=list)
    descriptors: list = field(default_factory=list)

    def restart(self) -> None:
        """Fetch every parameter again (the node came back, or the page asked)."""
        self.state, self.future = "wait", None

    def step(self, now: float | None = None) -> bool:
        """Advance the fetch by what has arrived; True when the parameter table is new."""
        now = time.monotonic() if now is None else now
        if self.state == "done":
            return False
        if self.state == "wait":
            if self.client.services_are_ready():
                self.state, self.sent = "list", now
                self.future = self.client.list_parameters()
            return False
        fut = self.future
        if fut is None or not fut.done():  # type: ignore[attr-defined]
            if now - self.sent > RETRY_S:
                self.restart()
            return False
        try:
            result = fut.result()  # type: ignore[attr-defined]
        except Exception:
            result = None
        if result is None:
            self.restart()
            return False
        if self.state == "list":
            self.names = sorted(result.result.names)
            self.state, self.sent = "describe", now
            self.future = self.client.describe_parameters(self.names)
        elif self.state == "describe":
            self.descriptors = list(result.descriptors)
            self.state, self.sent = "get", now
            self.future = self.client.get_parameters(self.names)
        else:
            self.entries = {
                n: entry(d, parameter_value_to_python(v))
                for n, d, v in zip(self.names, self.descriptors, result.values, strict=False)
            }
            self.state, self.future, self.loaded = "done", None, True
            return True
        return False

    def table(self) -> dict:
        """The ``parameters`` message of this node."""
        return {
            "type": "parameters",
            "node": self.fqn,
            "params": [self.entries[n] for n in sorted(self.entries)],
        }


def entry(d, value: object) -> dict:
    """A ParameterDescriptor and its value as the wire's parameter entry."""
    lo = hi = step = None
    if d.floating_point_range:
        r = d.floating_point_range[0]
        lo, hi, step = r.from_value, r.to_value, r.step
    elif d.integer_range:
        r = d.integer_range[0]
        lo, hi, step = r.from_value, r.to_value, r.step
    return param_entry(
        d.name,
        int(d.type),
        value,
        d.description,
        d.read_only,
        lo,
        hi,
        step,
        d.additional_constraints,
    )


def trigger_services(node, remote: Remote) -> list[str]:
    """The std_srvs/Trigger services under ``remote``'s private namespace (``reset``,
    ``kick``, ``arm`` ...), as the graph lists them now."""
    try:
        found = node.get_service_names_and_types_by_node(remote.name, remote.namespace)
    except Exception:  # the node left between the two graph queries
        return []
    prefix = remote.fqn + "/"
    return sorted(
        name[len(prefix) :]
        for name, types in found
        if TRIGGER in types and name.startswith(prefix) and "/" not in name[len(prefix) :]
    )
