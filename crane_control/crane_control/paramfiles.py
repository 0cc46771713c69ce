"""Check ROS parameter files before a run: names must exist, values fit the schema (pure).

rcl applies a ``--params-file`` section only to the node it names and rclpy keeps a value
for a name the node does not declare without a word, so a typo (``crane_controler:``,
``payload_mas:``, ``apdsmc.k_pp:``) would run with the defaults. The nodes refuse an
unknown name of their own at start (``LiveParameters.refuse_unknown_overrides`` in
:mod:`crane_msgs_py.runtime.params`); a misspelt node name reaches no node at all, so only a look
at the files before the run finds it. That is :func:`check_files`::

    python -m crane_control.paramfiles params/testbed.yaml my.yaml   # exit 2 + one line each

Each node's names and values come from the schema it declares
(:data:`crane_control.controller_params.SCHEMA`, :data:`crane_sim.settings.SCHEMA`,
:data:`crane_control.csvlog.settings.SCHEMA`), the driver's names from its table
(:func:`crane_control.driver_config.parameter_names`); ``test_params_runtime`` holds every
list equal to what the live node declares.

The values of every node (:func:`node_schemas`: each declares from a schema) are checked
too, each on its own, with the node's own reason (:meth:`Param.check` as a ROS value:
``k_p: 50`` is an integer, refused for a double; ``use_sign: 1.0`` is not a boolean).
Rules that tie several values together (the target within the travel limits, the
disturbance window) are left to the node, which sees every file and ``-p`` merged.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import yaml

from crane_control import controller_params, driver_config
from crane_control.csvlog import settings as logger_settings
from crane_msgs_py.runtime.paramnames import RCLPY_PARAMETERS, suggestion, unknown_parameter
from crane_msgs_py.runtime.schema import Param, by_name
from crane_sim import settings as sim_settings

WILDCARD = "/**"


def node_parameters() -> dict[str, frozenset[str]]:
    """{node name: every parameter name it declares, rclpy's own included}."""
    own = {
        controller_params.NODE_NAME: controller_params.parameter_names(),
        sim_settings.NODE_NAME: sim_settings.parameter_names(),
        logger_settings.NODE_NAME: logger_settings.parameter_names(),
        driver_config.NODE_NAME: driver_config.parameter_names(),
    }
    return {node: names | RCLPY_PARAMETERS for node, names in own.items()}


def node_schemas() -> dict[str, dict[str, Param]]:
    """{node name: {parameter name: Param}} for the nodes that declare from a schema."""
    return {
        controller_params.NODE_NAME: by_name(controller_params.SCHEMA),
        sim_settings.NODE_NAME: by_name(sim_settings.SCHEMA),
        logger_settings.NODE_NAME: by_name(logger_settings.SCHEMA),
        driver_config.NODE_NAME: by_name(driver_config.SCHEMA),
    }


class _RclLoader(yaml.SafeLoader):
    """PyYAML as rcl reads a parameter file: ``1e-6`` (no dot) is a double there, not a
    string as in YAML 1.1."""


_RclLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9]+(?:\.[0-9]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _flatten(d: Mapping, prefix: str = "") -> Iterable[tuple[str, object]]:
    """(name, value) of a ``ros__parameters`` mapping (nested keys joined by '.')."""
    for k, v in d.items():
        if isinstance(v, Mapping):
            yield from _flatten(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _node_of(key: object) -> str:
    """The node a top-level key addresses: ``name``, ``/name``, ``/**/name``; ``/**`` for
    every node; the key itself (unknown) otherwise."""
    k = str(key)
    if k in ("/**", "**"):
        return WILDCARD
    for head in ("/**/", "**/", "/"):
        if k.startswith(head):
            return k[len(head) :]
    return k


def check_document(
    doc: object,
    where: str,
    nodes: Mapping[str, frozenset[str]],
    schemas: Mapping[str, Mapping[str, Param]] | None = None,
) -> list[str]:
    """Errors of one loaded parameter file (``where`` names it in each line): unknown
    nodes and names, and values their node's schema (``schemas``) refuses."""
    schemas = node_schemas() if schemas is None else schemas
    if not isinstance(doc, Mapping) or not doc:
        got = "an empty file" if doc is None else f"a {type(doc).__name__}"
        return [
            f"{where}: not a parameter file: expected a mapping of node names "
            f"(crane_controller: {{ros__parameters: {{...}}}}), got {got}"
        ]
    errors = []
    for key, body in doc.items():
        node = _node_of(key)
        if node != WILDCARD and node not in nodes:
            errors.append(
                f"{where}: unknown node '{key}'{suggestion(node, nodes)}; the suite's nodes: "
                f"{', '.join(nodes)}, or {WILDCARD} for all"
            )
            continue
        if not isinstance(body, Mapping) or list(body) != ["ros__parameters"]:
            got = list(body) if isinstance(body, Mapping) else type(body).__name__
            errors.append(f"{where}: {key}: expected only 'ros__parameters' under it, got {got}")
            continue
        params = body["ros__parameters"]
        if not isinstance(params, Mapping):
            errors.append(f"{where}: {key}: ros__parameters must map names to values")
            continue
        for name, value in _flatten(params):
            found = list(_check_name(name, node, nodes, where))
            errors.extend(found or _check_value(name, value, node, schemas, where))
    return errors


def _check_value(name: str, value: object, node: str, schemas, where: str):
    """The schema's reason for ``value``, for ``node`` (or every node, under ``/**``)."""
    targets = schemas if node == WILDCARD else {node: schemas.get(node, {})}
    for owner, params in targets.items():
        p = params.get(name)
        if p is None:
            continue
        reason = p.check(value, exact=True)
        if reason:
            yield f"{where}: {owner}: {reason}"


def _check_name(name: str, node: str, nodes: Mapping[str, frozenset[str]], where: str):
    if node != WILDCARD:
        if name not in nodes[node]:
            yield f"{where}: {unknown_parameter(name, node, nodes[node])}"
        return
    # /** reaches every node of a run: a name one of them does not declare stops it
    missing = [n for n, names in nodes.items() if name not in names]
    if missing:
        owners = [n for n, names in nodes.items() if name in names]
        hint = (
            f"; put it under {' and '.join(owners)}"
            if owners
            else suggestion(name, set().union(*nodes.values()))
        )
        yield (
            f"{where}: parameter '{name}' under {WILDCARD} is not declared by "
            f"{', '.join(missing)}{hint}"
        )


def check_files(paths: Sequence[str | Path]) -> list[str]:
    """One-line errors for the parameter files ``paths`` (unreadable or malformed files,
    unknown node names, unknown parameter names with the closest valid one); [] if all
    are fine."""
    nodes = node_parameters()
    errors: list[str] = []
    for p in paths:
        try:
            text = Path(p).read_text()
        except (OSError, UnicodeDecodeError) as e:
            errors.append(f"{p}: cannot read: {getattr(e, 'strerror', None) or e}")
            continue
        try:
            doc = yaml.load(text, Loader=_RclLoader)  # a SafeLoader: no objects
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
            at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
            problem = getattr(e, "problem", None) or str(e).splitlines()[0]
            errors.append(f"{p}: not valid YAML{at}: {problem}")
            continue
        errors.extend(check_document(doc, str(p), nodes))
    return errors


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m crane_control.paramfiles FILE...``: 0 when every file is fine, else
    2 with one line per error on stderr."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or any(a in ("-h", "--help") for a in args):
        print("usage: python -m crane_control.paramfiles FILE...", file=sys.stderr)
        return 0 if args else 2
    errors = check_files(args)
    for e in errors:
        print(f"error: {e}", file=sys.stderr)
    if errors:
        return 2
    print(f"ok: {len(args)} parameter file(s): every node and parameter name known, values valid")
    return 0


if __name__ == "__main__":
    sys.exit(main())
