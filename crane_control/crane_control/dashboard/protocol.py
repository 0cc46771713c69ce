"""The JSON of the dashboard's WebSocket ``/ws`` (pure: no rclpy, no websockets).

What the node sends (:func:`state_message`, :func:`param_entry`, ...) and how what a page
sends is checked (:func:`parse_request`, :func:`coerce_value`); the wire is documented in
docs/dashboard.md. Also the Host/Origin rules of the server (:func:`allowed_hosts`,
:func:`origin_allowed`).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence

from crane_msgs_py.controller_state import CONTROLLER_STATE_HEADER

MAX_REQUEST_BYTES = 65536
"""A page's message longer than this is refused (and the connection closed by websockets)."""

REQUEST_TYPES = ("set_parameter", "call_service", "refresh")


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def dumps(msg: Mapping[str, object]) -> str:
    """One message as compact JSON; a non-finite float becomes ``null`` (JSON has no NaN)."""
    return json.dumps(msg, separators=(",", ":"), allow_nan=False, default=str)


def clean(value: object) -> object:
    """``value`` with every non-finite float replaced by None, arrays as lists."""
    if isinstance(value, float):
        return _finite(value)
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return [clean(v) for v in value]  # type: ignore[union-attr]
    if isinstance(value, bytes):
        return list(value)
    return value


def state_message(
    labels: Sequence[str], values: Sequence[float], law_names: Mapping[int, str]
) -> dict[str, object]:
    """The ``state`` message of one controller_state record (``labels`` name ``values``).

    ``p_hat`` holds the record's ``P_hat_*`` entries (the adaptive estimates; empty for a law
    without them), ``p_hat_labels`` their labels; ``record`` every entry of the law's own
    record (after the contract's header) by label."""
    rec = dict(zip(labels, values, strict=False))

    def get(key: str) -> float | None:
        v = rec.get(key)
        return None if v is None else _finite(float(v))

    law_id = rec.get("law_id")
    law = law_names.get(int(law_id), "") if law_id is not None and math.isfinite(law_id) else ""
    hats = [k for k in labels if k.startswith("P_hat_")]
    own = [k for k in labels if k not in CONTROLLER_STATE_HEADER]
    return {
        "type": "state",
        "t": get("stamp_s"),
        "seq": get("seq"),
        "x": get("x_m"),
        "x_dot": get("x_dot_mps"),
        "theta": get("theta_rad"),
        "theta_dot": get("theta_dot_radps"),
        "force": get("force_n"),
        "force_raw": get("force_raw_n"),
        "saturated": bool(rec.get("saturated", 0.0)),
        "target": get("target_m"),
        "law": law,
        "p_hat": [get(k) for k in hats],
        "p_hat_labels": hats,
        "record": {k: get(k) for k in own},
    }


# --- parameters --------------------------------------------------------------------------

TYPE_NAMES = {
    1: "bool",
    2: "int",
    3: "double",
    4: "string",
    5: "byte_array",
    6: "bool_array",
    7: "int_array",
    8: "double_array",
    9: "string_array",
}
"""rcl_interfaces ParameterType numbers -> the names the wire uses."""

_CHOICES_TAIL = re.compile(r" \(one of: [^)]*\)$")
_RANGE_TAIL = re.compile(r", each element in [\[(][^\])]*[\])]$")
_UNIT = re.compile(r"\[([^\[\]]*)\]$")


def unit_of(description: str) -> str:
    """The unit of a schema descriptor's description (``... [N/m]``, before an array's
    ``, each element in [lo, hi]`` and the choices), or ""
    (:meth:`crane_msgs_py.runtime.schema.Param.full_description` writes it so)."""
    text = _RANGE_TAIL.sub("", _CHOICES_TAIL.sub("", description))
    m = _UNIT.search(text)
    return m.group(1) if m else ""


def choices_of(additional_constraints: str) -> list[str]:
    """The choices of ``additional_constraints`` ``one of: a, b`` (our descriptors), or []."""
    if not additional_constraints.startswith("one of: "):
        return []
    return [c.strip() for c in additional_constraints[len("one of: ") :].split(",") if c.strip()]


def param_entry(
    name: str,
    type_id: int,
    value: object,
    description: str = "",
    read_only: bool = False,
    lo: float | None = None,
    hi: float | None = None,
    step: float | None = None,
    additional_constraints: str = "",
) -> dict[str, object]:
    """One parameter as the ``parameters`` message lists it (from its descriptor)."""
    kind = TYPE_NAMES.get(type_id, "unknown")
    choices: list[object] = choices_of(additional_constraints)
    if kind == "int" and choices:
        try:
            choices = [int(c) for c in choices]
        except ValueError:
            choices = []
    return {
        "name": name,
        "type": kind,
        "value": clean(value),
        "description": description,
        "unit": unit_of(description),
        "read_only": bool(read_only),
        "min": lo,
        "max": hi,
        "step": step if step else None,
        "choices": choices,
    }


def coerce_value(kind: str, value: object) -> tuple[object, str]:
    """``(value as the ROS type kind holds it, "")`` or ``(None, reason)``.

    JSON has one number type, so a page's ``40`` for a double is 40.0 and ``3.0`` for an int
    is 3; a bool is never a number. The node's own checks (range, choices) come after, in
    its ``set_parameters``."""
    if kind.endswith("_array"):
        if not isinstance(value, list):
            return None, f"a {kind} takes a list, got {json.dumps(value)}"
        out = []
        for v in value:
            c, reason = coerce_value(kind.removesuffix("_array"), v)
            if reason:
                return None, reason
            out.append(c)
        return out, ""
    if kind == "bool":
        return (value, "") if isinstance(value, bool) else (None, f"not a boolean: {value!r}")
    if kind == "string":
        return (value, "") if isinstance(value, str) else (None, f"not a string: {value!r}")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None, f"not a number: {json.dumps(value)}"
    if kind == "double":
        return float(value), ""
    if kind in ("int", "byte"):
        if isinstance(value, float) and not value.is_integer():
            return None, f"not an integer: {value!r}"
        return int(value), ""
    return None, f"parameters of type {kind} cannot be set from the page"


# --- requests ----------------------------------------------------------------------------


def parse_request(text: str | bytes) -> tuple[dict[str, object] | None, str]:
    """A page's message as ``(request, "")``, or ``(None, reason)`` for anything else.

    Requests: ``set_parameter`` (``node``, ``name`` strings, ``value``), ``call_service``
    (``node``, ``service`` strings), ``refresh`` (the parameters again). Whether the node and
    the name exist is the node's check (only crane nodes' own are reachable)."""
    if isinstance(text, bytes):
        return None, "binary frames are not part of the protocol: send JSON text"
    if len(text) > MAX_REQUEST_BYTES:
        return None, f"message longer than {MAX_REQUEST_BYTES} bytes"
    try:
        msg = json.loads(text)
    except ValueError as e:
        return None, f"malformed JSON: {e}"
    if not isinstance(msg, dict):
        return None, "a message is a JSON object with a 'type'"
    kind = msg.get("type")
    if kind not in REQUEST_TYPES:
        return None, f"unknown type {kind!r}: one of {', '.join(REQUEST_TYPES)}"
    need = {"set_parameter": ("node", "name"), "call_service": ("node", "service")}.get(kind, ())
    for key in need:
        if not isinstance(msg.get(key), str) or not msg[key]:
            return None, f"{kind} needs '{key}' (a string)"
    if kind == "set_parameter" and "value" not in msg:
        return None, "set_parameter needs 'value'"
    return msg, ""


def error_message(reason: str, request: object = None) -> dict[str, object]:
    out: dict[str, object] = {"type": "error", "reason": reason}
    if isinstance(request, dict) and "id" in request:
        out["id"] = request["id"]
    return out


# --- Host and Origin ---------------------------------------------------------------------


def allowed_hosts(host: str, port: int) -> frozenset[str]:
    """The ``Host`` headers the server answers: its own address (and, on the loopback,
    ``localhost`` and ``127.0.0.1``), with the port. Any other Host is a DNS-rebinding page
    and gets 421."""
    names = {host}
    if host in ("127.0.0.1", "localhost", "::1"):
        names |= {"127.0.0.1", "localhost"}
    out = set()
    for n in names:
        n = f"[{n}]" if ":" in n else n
        out.add(f"{n}:{port}")
        if port == 80:
            out.add(n)
    return frozenset(out)


def origin_allowed(origin: str | None, hosts: frozenset[str]) -> bool:
    """Whether a WebSocket handshake's ``Origin`` is the dashboard's own page."""
    if not origin:
        return False
    return origin.startswith("http://") and origin[len("http://") :] in hosts
