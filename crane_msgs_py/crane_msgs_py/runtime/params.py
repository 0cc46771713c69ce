"""Declaring validated, live-tunable ROS parameters the same way in every node.

Pattern (STYLE.md): a node's parameters are a schema (:mod:`crane_msgs_py.runtime.schema`, one
pure :class:`~crane_msgs_py.runtime.schema.Param` each); :func:`descriptor` turns a Param into its
ROS descriptor (description with the unit, ``floating_point_range`` / ``integer_range``
for sliders, ``read_only`` where a run-time change makes no sense) and
:meth:`LiveParameters.declare_schema` declares the whole schema. An on-set callback checks
each proposed value with its Param, then calls the node's pure validator over the *whole*
proposed set (so an atomic set with one bad value applies none) and rejects with the
reason, which rclpy then returns to ``ros2 param set``; a post-set callback applies
accepted values.

A name in ``--params-file`` or ``-p`` that the node does not declare is an error too, not
an override rclpy keeps and ignores (:func:`unknown_overrides`): each node calls
:meth:`LiveParameters.refuse_unknown_overrides` once it has declared everything, before it
creates anything outside itself (a run folder, a serial link), and
:func:`crane_msgs_py.runtime.executor.run_nodes` checks every node it started once more.
"""

from __future__ import annotations

import contextlib
import itertools
from collections.abc import Callable, Iterator, Mapping, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from crane_msgs_py.runtime.executor import StartupError
from crane_msgs_py.runtime.paramnames import unknown_parameter
from crane_msgs_py.runtime.schema import Param, by_name, check_values

Validator = Callable[[dict[str, object]], str]
"""Gets {name: proposed value} for the names in one set request; returns a reason or ""."""

Applier = Callable[[dict[str, object]], None]
"""Gets {name: accepted value} after a successful set."""


_ROS_TYPES = {
    "bool": ParameterType.PARAMETER_BOOL,
    "int": ParameterType.PARAMETER_INTEGER,
    "double": ParameterType.PARAMETER_DOUBLE,
    "string": ParameterType.PARAMETER_STRING,
    "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "int_array": ParameterType.PARAMETER_INTEGER_ARRAY,
    "string_array": ParameterType.PARAMETER_STRING_ARRAY,
}


def descriptor(p: Param) -> ParameterDescriptor:
    """The ROS descriptor of a schema parameter: its type, the description with the unit,
    ``read_only``, and the range of a double (``floating_point_range``: rqt_reconfigure
    draws a slider) or an int (``integer_range``). rclpy checks those ranges itself; an
    array's per-element range and a strict bound are checked by :meth:`Param.check`."""
    d = ParameterDescriptor(
        name=p.name,
        type=_ROS_TYPES[p.type],
        description=p.full_description(),
        read_only=p.read_only,
    )
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(str(c) for c in p.choices)
        d.description += f" ({d.additional_constraints})"
    step = _choice_step(p)
    if step:  # evenly spaced integers (a sign: -1 or +1): rqt's slider gives only those
        lo, hi = min(p.choices), max(p.choices)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=step)]
    elif p.lo is not None and p.hi is not None:
        if p.type == "double":
            d.floating_point_range = [
                FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi))
            ]
        elif p.type == "int":
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=1)]
    return d


def _choice_step(p: Param) -> int:
    """The spacing of an int parameter's choices when they are evenly spaced, else 0."""
    if p.type != "int" or len(p.choices) < 2:
        return 0
    values = sorted(p.choices)
    steps = {b - a for a, b in itertools.pairwise(values)}
    return steps.pop() if len(steps) == 1 else 0


def ros_value(p: Param, value: object | None = None) -> object:
    """``value`` (default: the default) as rclpy declares it: typed, arrays as lists."""
    v = p.coerce(p.default if value is None else value)
    return list(v) if isinstance(v, tuple) else v


# The descriptors of the nodes that do not declare from a schema yet: the same rules.


def float_descriptor(
    description: str, unit: str, lo: float, hi: float, read_only: bool = False
) -> ParameterDescriptor:
    """A double parameter with a range (rqt_reconfigure draws a slider)."""
    return descriptor(Param("", 0.0, unit, description, lo, hi, read_only=read_only))


def float_array_descriptor(
    description: str, unit: str, lo: float, hi: float, read_only: bool = False
) -> ParameterDescriptor:
    """A double-array parameter; the range is per element and enforced by our validator
    (rclpy's range check does not apply to arrays)."""
    return descriptor(Param("", (0.0,), unit, description, lo, hi, read_only=read_only))


def int_descriptor(
    description: str, unit: str, lo: int, hi: int, read_only: bool = False
) -> ParameterDescriptor:
    return descriptor(Param("", 0, unit, description, lo, hi, read_only=read_only))


def string_descriptor(
    description: str, choices: tuple[str, ...] = (), read_only: bool = False
) -> ParameterDescriptor:
    return descriptor(Param("", "", "", description, choices=choices, read_only=read_only))


def bool_descriptor(description: str, read_only: bool = False) -> ParameterDescriptor:
    return descriptor(Param("", False, "", description, read_only=read_only))


def value_of(p: Parameter) -> object:
    """Plain Python value of a parameter (arrays as tuples)."""
    v = p.value
    if isinstance(v, (list, tuple)) or type(v).__name__ == "array":
        return tuple(v)
    return v


class LiveParameters:
    """Declares parameters on ``node`` and routes set requests through the schema's checks,
    then ``validate``, then ``apply``.

    Every proposed value of a schema parameter (:meth:`declare_schema`) is checked on its
    own first (:meth:`Param.check`: type, finiteness, range, length, choices); ``validate``
    then gets the whole request for the node's rules that tie several parameters together
    (a target within the travel limits). Names outside the schema (rclpy's own, a node's
    hand-made declarations) go to ``validate`` alone.

    Example::

        self.params = LiveParameters(self, validate=self._validate, apply=self._apply)
        self.params.declare_schema(SCHEMA)
    """

    def __init__(self, node: Node, validate: Validator, apply: Applier) -> None:
        self._node = node
        self._validate = validate
        self._apply = apply
        self._schema: dict[str, Param] = {}
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def declare_schema(self, schema: Sequence[Param]) -> None:
        """Declare every parameter of ``schema`` in its order, each with its
        :func:`descriptor` and its default (a start value overrides it, see
        :meth:`declare`)."""
        self._schema.update(by_name(schema))
        for p in schema:
            self.declare(p.name, ros_value(p), descriptor(p))

    def declare(self, name: str, default: object, descriptor: ParameterDescriptor) -> object:
        """Declare one parameter (a value from ``--params-file`` or ``-p`` overrides the
        default, and is validated like a live set: a bad start value raises
        :class:`~crane_msgs_py.runtime.executor.StartupError` with the reason).

        rclpy runs the on-set and post-set callbacks for a declaration too, so ``validate``
        and ``apply`` see one name at a time while the node is being built.
        """
        try:
            p = self._node.declare_parameter(name, default, descriptor)
        except (InvalidParameterValueException, InvalidParameterTypeException) as e:
            # rclpy's range check comes before our validator; ours says it with the unit
            given = overrides(self._node).get(name)
            ours = self._reason({name: value_of(given)}) if given is not None else ""
            raise StartupError(f"parameter '{name}': {ours or e}") from e
        return value_of(p)

    def declare_many(self, items: Mapping[str, tuple[object, ParameterDescriptor]]) -> None:
        for name, (default, desc) in items.items():
            self.declare(name, default, desc)

    def refuse_unknown_overrides(self) -> None:
        """Raise :class:`~crane_msgs_py.runtime.executor.StartupError` naming every start value
        (``--params-file``, ``-p``) the node has not declared, with the closest declared
        name. Call it after the last declaration. While :func:`shared_start` is active
        (several nodes in one process) the check waits for the caller, who knows the
        other nodes (:func:`unknown_overrides` over all of them)."""
        if _shared_starts:
            return
        errors = unknown_overrides([self._node])
        if errors:
            raise StartupError("; ".join(errors))

    def get(self, name: str) -> object:
        return value_of(self._node.get_parameter(name))

    def _reason(self, proposed: dict[str, object]) -> str:
        try:
            return check_values(self._schema, proposed) or self._validate(proposed)
        except Exception as e:  # a validator bug must not crash the node: reject instead
            return f"internal validation error: {e}"

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        reason = self._reason({p.name: value_of(p) for p in params})
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        self._apply({p.name: value_of(p) for p in params})


def overrides(node: Node) -> dict[str, Parameter]:
    """The start values rclpy holds for ``node`` from ``--params-file`` and ``-p`` (its own
    section or prefix, ``/**`` and unprefixed ``-p``), declared or not. rclpy has no public
    accessor; ``test_params_runtime`` pins this one."""
    return dict(node._parameter_overrides)


def declared(node: Node) -> frozenset[str]:
    """The names ``node`` has declared (rclpy's own included)."""
    return frozenset(node.list_parameters([], 0).names)


_MISSING = object()
_shared_starts: list[bool] = []


@contextlib.contextmanager
def shared_start(active: bool) -> Iterator[None]:
    """While ``active``, nodes being built leave the unknown-override check to the caller
    (:meth:`LiveParameters.refuse_unknown_overrides`): with several nodes in one process a
    ``-p`` without node prefix reaches them all, and only one of them may declare it."""
    if active:
        _shared_starts.append(True)
    try:
        yield
    finally:
        if active:
            _shared_starts.pop()


def unknown_overrides(nodes: Sequence[Node]) -> list[str]:
    """One error line per start value that its node does not declare, naming the closest
    declared name (:func:`crane_msgs_py.runtime.paramnames.unknown_parameter`).

    rclpy keeps such values silently, so a typo (``apdsmc.k_pp``, ``payload_mas``) would
    run with the default. With several nodes in one process (the in-process bringup) a
    value that reached every node alike (a ``/**`` section, a ``-p`` without node prefix)
    is fine when one of them declares it: that is how one ``-p duration:=20.0`` sets the
    logger there.
    """
    names = [declared(n) for n in nodes]
    given = [{k: value_of(p) for k, p in overrides(n).items()} for n in nodes]
    errors = []
    for node, mine, values in zip(nodes, names, given, strict=True):
        for name, value in values.items():
            if name in mine:
                continue
            shared = len(nodes) > 1 and all(g.get(name, _MISSING) == value for g in given)
            if shared and any(name in other for other in names):
                continue
            errors.append(unknown_parameter(name, node.get_name(), mine))
    return errors
