"""A node's parameters as one schema: a tuple of :class:`Param` (pure, no rclpy).

Each :class:`Param` says everything the suite needs about one ROS parameter: its name, ROS
type (:data:`TYPES`), default, unit, range, choices, whether it may change at run time, and
what it means. From the schema come

- the ROS declarations with their descriptors (:func:`crane_msgs_py.runtime.params.descriptor`,
  :meth:`crane_msgs_py.runtime.params.LiveParameters.declare_schema`: ranges for rqt's sliders,
  ``read_only``, the description with the unit);
- the validation of every value on its own (:meth:`Param.check`), before a node's rules
  that tie several parameters together;
- the check of the ``params/`` files before a run (:mod:`crane_control.paramfiles`);
- the parameter tables of the docs (:func:`markdown_table`).

A law's gains are Params too (``crane_control.laws.base.GainSpec`` is this class), declared
next to the law's math.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace

TYPES = ("bool", "int", "double", "string", "double_array", "int_array", "string_array")
"""The ROS parameter types a :class:`Param` can have."""

_SCALAR = {bool: "bool", int: "int", float: "double", str: "string"}


def _infer_type(default: object) -> str:
    """The ROS type a default's Python type stands for (``50.0`` double, ``50`` int)."""
    if isinstance(default, (list, tuple)):
        kinds = {_SCALAR.get(type(e)) for e in default}
        if len(kinds) == 1 and kinds <= {"int", "double", "string"}:
            return f"{kinds.pop()}_array"
        raise ValueError(f"cannot infer a ROS array type from {default!r}: give type=")
    kind = _SCALAR.get(type(default))
    if kind is None:
        raise ValueError(f"cannot infer a ROS type from {default!r}: give type=")
    return kind


@dataclass(frozen=True, slots=True)
class Param:
    """One parameter of a node.

    Parameters
    ----------
    name : str
        The ROS parameter name (``target_position``, ``apdsmc.k_p``).
    default : bool, int, float, str or a tuple of them
        The default value; a list is stored as a tuple.
    unit : str
        Unit of the value (``"N/m"``; ``""`` for none), shown in the description.
    description : str
        What the parameter means, one line.
    lo, hi : float, optional
        The range of a number or of every element of a numeric array, inclusive; ``None``
        for no bound on that side. A double with both becomes the descriptor's
        ``floating_point_range`` (rqt_reconfigure draws a slider), an int the
        ``integer_range``.
    strict_lo : bool
        Excludes ``lo`` itself (a gain that must be > 0 rather than >= 0).
    read_only : bool
        Set at start only (``--params-file``, ``-p``), refused at run time.
    type : str
        One of :data:`TYPES`; by default the type of ``default`` (``50.0`` double, ``50``
        int, ``True`` bool, ``(20.0, 20.0)`` double_array).
    choices : tuple
        The values a string (or int) may take; empty for any.
    length : int, optional
        The number of elements an array must have: by default the default's, ``0`` for
        any. 0 for a scalar.
    """

    name: str
    default: object
    unit: str = ""
    description: str = ""
    lo: float | None = None
    hi: float | None = None
    strict_lo: bool = False
    read_only: bool = False
    type: str = ""
    choices: tuple = ()
    length: int | None = field(default=None)

    def __post_init__(self) -> None:
        default = self.default
        if isinstance(default, list):
            default = tuple(default)
            object.__setattr__(self, "default", default)
        kind = self.type or _infer_type(default)
        if kind not in TYPES:
            raise ValueError(f"parameter {self.name}: unknown type {kind!r}, one of {TYPES}")
        object.__setattr__(self, "type", kind)
        object.__setattr__(self, "choices", tuple(self.choices))
        if self.length is None:
            n = len(default) if self.is_array and isinstance(default, tuple) else 0
            object.__setattr__(self, "length", n)

    @property
    def is_array(self) -> bool:
        return self.type.endswith("_array")

    @property
    def element_type(self) -> str:
        """The type of the value, or of each element of an array."""
        return self.type.removesuffix("_array")

    def renamed(self, name: str, description: str | None = None) -> Param:
        """The same parameter under another name (``k_p`` of a law as ``apdsmc.k_p``)."""
        return replace(
            self, name=name, description=self.description if description is None else description
        )

    # --- the text --------------------------------------------------------------------

    def _num(self, bound: float) -> str:
        """A bound as the docs and reasons write it: an int's exactly (``2147483647``),
        a double's short (``1e+04``)."""
        return str(int(bound)) if self.element_type == "int" else f"{bound:g}"

    def range_text(self) -> str:
        """The accepted values in words: ``(0, 1e+04]``, ``one of a, b``, ``true or false``."""
        if self.type == "bool":
            return "true or false"
        if self.choices:
            return "one of " + ", ".join(str(c) for c in self.choices)
        if self.lo is None and self.hi is None:
            return ""
        lo = "-inf" if self.lo is None else self._num(self.lo)
        hi = "inf" if self.hi is None else self._num(self.hi)
        opening = "(" if self.strict_lo or self.lo is None else "["
        closing = ")" if self.hi is None else "]"
        return f"{opening}{lo}, {hi}{closing}" + (" each" if self.is_array else "")

    def full_description(self) -> str:
        """The descriptor's description: the meaning, the strict bound, the unit."""
        text = self.description
        if self.strict_lo and self.lo is not None:
            text += f" (> {self._num(self.lo)})"
        if self.unit:
            text += f" [{self.unit}]"
        if self.is_array and (self.lo is not None or self.hi is not None):
            text += f", each element in {self.range_text().removesuffix(' each')}"
        return text

    # --- the check -------------------------------------------------------------------

    def check(self, value: object, exact: bool = False) -> str:
        """Reason ``value`` is unacceptable for this parameter, or "".

        Covers the type, finiteness, the range, an array's length and the choices. With
        ``exact`` the value must have the ROS type itself, as a parameter file or a set
        request carries it: an integer ``50`` for a double is refused (rclpy would refuse
        it), while plain Python callers (a law's ``set_gains``) may pass it.
        """
        if not self.is_array:
            return self._check_one(self.name, value, exact)
        if not isinstance(value, (list, tuple)):
            what = f"{self.length} " if self.length else ""
            return (
                f"{self.name} must be a list of {what}{self._noun()}s{self._unit()}, got {value!r}"
            )
        if self.length and len(value) != self.length:
            return f"{self.name} must have {self.length} elements{self._unit()}, got {len(value)}"
        for v in value:
            reason = self._check_one(self.name, v, exact)
            if reason:
                return reason
        return ""

    def _unit(self) -> str:
        return f" [{self.unit}]" if self.unit else ""

    def _noun(self, article: bool = False) -> str:
        noun = {"double": "number", "int": "integer", "string": "string"}[self.element_type]
        return f"{'an' if noun == 'integer' else 'a'} {noun}" if article else noun

    def _check_one(self, name: str, v: object, exact: bool) -> str:
        kind = self.element_type
        if kind == "bool":
            if not isinstance(v, bool):
                return f"{name} is a boolean: true or false, got {v!r}"
            return ""
        if kind == "string":
            if not isinstance(v, str):
                return f"{name} must be a string, got {v!r}"
            return self._check_choice(name, v)
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or (kind == "int" and not isinstance(v, int))
        ):
            return f"{name} must be {self._noun(article=True)}{self._unit()}, got {v!r}"
        if kind == "double" and exact and not isinstance(v, float):
            return (
                f"{name} must be a floating-point number{self._unit()} "
                f"(write {float(v)!r}), got {v!r}"
            )
        if not math.isfinite(v):
            return f"{name} must be finite{self._unit()}, got {v!r}"
        lo, hi = self.lo, self.hi
        if (lo is not None and (v < lo or (self.strict_lo and v == lo))) or (
            hi is not None and v > hi
        ):
            return f"{name} must be {self._bounds()}, got {v!r}"
        return self._check_choice(name, v)

    def _bounds(self) -> str:
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.strict_lo else '>='} {self._num(self.lo)}")
        if self.hi is not None:
            parts.append(f"<= {self._num(self.hi)}")
        # a bare dimensionless "1" after a bound would read as a number: left out
        unit = f" {self.unit}" if self.unit not in ("", "1") else ""
        return " and ".join(parts) + unit

    def _check_choice(self, name: str, v: object) -> str:
        if not self.choices or v in self.choices:
            return ""
        if isinstance(v, str):  # a name: say which names exist
            return f"unknown {name} {v!r}: choose one of {', '.join(str(c) for c in self.choices)}"
        *head, last = (str(c) for c in self.choices)  # a number: say which numbers are
        either = f"{', '.join(head)} or {last}" if head else last
        return f"{name} must be {either}, got {v!r}"

    # --- values ----------------------------------------------------------------------

    def coerce(self, value: object) -> object:
        """A checked value as the schema holds it: a double as ``float`` (``50`` ->
        ``50.0``), an array as a tuple of its element type."""
        convert = {"double": float, "int": int, "bool": bool, "string": str}[self.element_type]
        if self.is_array:
            return tuple(convert(e) for e in value)  # type: ignore[union-attr]
        return convert(value)


Schema = tuple[Param, ...]
"""A node's parameters, in the order it declares them."""


def by_name(schema: Iterable[Param]) -> dict[str, Param]:
    """{name: Param} of a schema (ValueError if a name repeats)."""
    out: dict[str, Param] = {}
    for p in schema:
        if p.name in out:
            raise ValueError(f"parameter {p.name} is declared twice in the schema")
        out[p.name] = p
    return out


def check_values(
    params: Mapping[str, Param],
    values: Mapping[str, object],
    exact: bool = True,
    unknown: Callable[[str], str] | None = None,
) -> str:
    """The first reason one of ``values`` is unacceptable on its own, or "". A name the
    schema does not hold is ``unknown(name)``'s reason, or left to the caller (rclpy's own
    names, an unknown-name check elsewhere) when ``unknown`` is None."""
    for name, value in values.items():
        p = params.get(name)
        if p is None:
            if unknown is not None:
                return unknown(name)
            continue
        reason = p.check(value, exact)
        if reason:
            return reason
    return ""


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple):
        return "[" + ", ".join(_cell(v) for v in value) + "]"
    if isinstance(value, str):
        return f"`{value}`" if value else '`""`'  # an empty string, visibly
    return str(value)


def markdown_table(schema: Iterable[Param]) -> str:
    """The schema as the Markdown table of the docs: parameter, type, default, unit,
    range, meaning (a read-only parameter says so)."""
    rows = [
        "| parameter | type | default | unit | range | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for p in schema:
        meaning = p.description.replace("|", "\\|")
        if p.read_only:
            meaning += " (read-only)"
        rows.append(
            f"| `{p.name}` | {p.type} | {_cell(p.default)} | {p.unit} | "
            f"{p.range_text().replace('|', chr(92) + '|')} | {meaning} |"
        )
    return "\n".join(rows) + "\n"
