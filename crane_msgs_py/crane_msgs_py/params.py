"""Declaring validated, live-tunable ROS parameters the same way in every node.

Pattern (STYLE.md): each parameter is declared with a descriptor (description with the
unit, ``floating_point_range`` for sliders, ``read_only`` where a run-time change makes no
sense); an on-set callback calls a pure validator over the *whole* proposed set (so an
atomic set with one bad value applies none) and rejects with its reason, which rclpy then
returns to ``ros2 param set``; a post-set callback applies accepted values.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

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

from crane_msgs_py.runtime import StartupError

Validator = Callable[[dict[str, object]], str]
"""Gets {name: proposed value} for the names in one set request; returns a reason or ""."""

Applier = Callable[[dict[str, object]], None]
"""Gets {name: accepted value} after a successful set."""


def float_descriptor(
    description: str, unit: str, lo: float, hi: float, read_only: bool = False
) -> ParameterDescriptor:
    """A double parameter with a range (rqt_reconfigure draws a slider)."""
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE,
        description=f"{description} [{unit}]",
        floating_point_range=[FloatingPointRange(from_value=float(lo), to_value=float(hi))],
        read_only=read_only,
    )


def float_array_descriptor(
    description: str, unit: str, lo: float, hi: float, read_only: bool = False
) -> ParameterDescriptor:
    """A double-array parameter; the range is per element and enforced by our validator
    (rclpy's range check does not apply to arrays)."""
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY,
        description=f"{description} [{unit}], each element in [{lo:g}, {hi:g}]",
        read_only=read_only,
    )


def int_descriptor(
    description: str, unit: str, lo: int, hi: int, read_only: bool = False
) -> ParameterDescriptor:
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER,
        description=f"{description} [{unit}]",
        integer_range=[IntegerRange(from_value=int(lo), to_value=int(hi), step=1)],
        read_only=read_only,
    )


def string_descriptor(
    description: str, choices: tuple[str, ...] = (), read_only: bool = False
) -> ParameterDescriptor:
    extra = f" (one of: {', '.join(choices)})" if choices else ""
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING,
        description=description + extra,
        additional_constraints=extra.strip(" ()"),
        read_only=read_only,
    )


def bool_descriptor(description: str, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_BOOL, description=description, read_only=read_only
    )


def value_of(p: Parameter) -> object:
    """Plain Python value of a parameter (arrays as tuples)."""
    v = p.value
    if isinstance(v, (list, tuple)) or type(v).__name__ == "array":
        return tuple(v)
    return v


class LiveParameters:
    """Declares parameters on ``node`` and routes set requests through ``validate`` and
    ``apply``. Names that a node declares but the validator does not know are accepted
    unchanged (the validator decides).

    Example::

        self.params = LiveParameters(self, validate=self._validate, apply=self._apply)
        self.params.declare("max_force", 50.0, float_descriptor("force limit", "N", 0, 500))
    """

    def __init__(self, node: Node, validate: Validator, apply: Applier) -> None:
        self._node = node
        self._validate = validate
        self._apply = apply
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def declare(self, name: str, default: object, descriptor: ParameterDescriptor) -> object:
        """Declare one parameter (a value from ``--params-file`` or ``-p`` overrides the
        default, and is validated like a live set: a bad start value raises
        :class:`~crane_msgs_py.runtime.StartupError` with the reason).

        rclpy runs the on-set and post-set callbacks for a declaration too, so ``validate``
        and ``apply`` see one name at a time while the node is being built.
        """
        try:
            p = self._node.declare_parameter(name, default, descriptor)
        except (InvalidParameterValueException, InvalidParameterTypeException) as e:
            raise StartupError(f"parameter '{name}': {e}") from e
        return value_of(p)

    def declare_many(self, items: Mapping[str, tuple[object, ParameterDescriptor]]) -> None:
        for name, (default, desc) in items.items():
            self.declare(name, default, desc)

    def get(self, name: str) -> object:
        return value_of(self._node.get_parameter(name))

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        proposed = {p.name: value_of(p) for p in params}
        try:
            reason = self._validate(proposed)
        except Exception as e:  # a validator bug must not crash the node: reject instead
            reason = f"internal validation error: {e}"
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        self._apply({p.name: value_of(p) for p in params})
