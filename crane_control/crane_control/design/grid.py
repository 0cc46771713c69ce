"""Plant sets for the design tools: grids ``NAME=start:stop:count`` and Monte Carlo samples
over ranges ``NAME=lo:hi`` of any :class:`~crane_sim.model.CraneParams` field (pure).

Every parser returns a value or raises :class:`SpecError` with a one-line reason that names
the problem (the command lines print it and exit 2 before writing anything).
"""

from __future__ import annotations

import difflib
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from crane_sim.model import PARAM_RANGES, PARAM_UNITS, CraneParams

MAX_COUNT = 10_000
"""Most values of one grid axis (and most plants of a study: a typo guard)."""

DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    "payload_mass": (0.5, 3.0),
    "cable_length": (0.4, 1.2),
    "friction_coulomb": (0.7 * 4.4, 1.3 * 4.4),
    "friction_k_rx": (1.3 * -0.5, 0.7 * -0.5),
}
"""Monte Carlo ranges when none are given: payload 0.5-3 kg, cable 0.4-1.2 m, the testbed's
friction (eq. (3): Coulomb level and quadratic coefficient) +-30 %."""


class SpecError(ValueError):
    """A grid, range or sample spec that cannot be used; the message is one line."""


@dataclass(frozen=True)
class Axis:
    """One varied plant parameter and its values."""

    name: str
    values: tuple[float, ...]


def _field(name: str, spec: str) -> str:
    if name in PARAM_UNITS:
        return name
    close = difflib.get_close_matches(name, list(PARAM_UNITS), n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    raise SpecError(
        f"{spec!r}: unknown plant parameter {name!r}{hint}; one of {', '.join(PARAM_UNITS)}"
    )


def _number(text: str, spec: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise SpecError(f"{spec!r}: {what} {text!r} is not a number") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise SpecError(f"{spec!r}: {what} must be finite, got {text}")
    return v


def _in_range(name: str, lo: float, hi: float, spec: str) -> None:
    rlo, rhi = PARAM_RANGES[name]
    for v in (lo, hi):
        if not (rlo <= v <= rhi):
            raise SpecError(
                f"{spec!r}: {name} {v:g} is outside its range [{rlo:g}, {rhi:g}] "
                f"{PARAM_UNITS[name]}"
            )


def parse_axis(spec: str) -> Axis:
    """``NAME=start:stop:count`` -> the axis (``count`` evenly spaced values, both ends
    included; a count of 1 needs start = stop)."""
    name, eq, rest = spec.partition("=")
    parts = rest.split(":")
    if not eq or len(parts) != 3:
        raise SpecError(f"{spec!r}: a grid axis is NAME=start:stop:count")
    name = _field(name.strip(), spec)
    lo, hi = (_number(p, spec, w) for p, w in zip(parts[:2], ("start", "stop"), strict=True))
    try:
        count = int(parts[2])
    except ValueError:
        raise SpecError(f"{spec!r}: count {parts[2]!r} is not a whole number") from None
    if not 1 <= count <= MAX_COUNT:
        raise SpecError(f"{spec!r}: count must be 1..{MAX_COUNT}, got {count}")
    if count == 1 and lo != hi:
        raise SpecError(f"{spec!r}: a count of 1 needs start = stop")
    _in_range(name, lo, hi, spec)
    return Axis(name, tuple(float(v) for v in np.linspace(lo, hi, count)))


def parse_range(spec: str) -> tuple[str, float, float]:
    """``NAME=lo:hi`` -> (name, lo, hi) with lo <= hi within the parameter's range."""
    name, eq, rest = spec.partition("=")
    parts = rest.split(":")
    if not eq or len(parts) != 2:
        raise SpecError(f"{spec!r}: a range is NAME=lo:hi")
    name = _field(name.strip(), spec)
    lo, hi = (_number(p, spec, w) for p, w in zip(parts, ("lo", "hi"), strict=True))
    if lo > hi:
        raise SpecError(f"{spec!r}: lo {lo:g} is above hi {hi:g}")
    _in_range(name, lo, hi, spec)
    return name, lo, hi


def unique_names(names: Sequence[str], what: str) -> None:
    seen = set()
    for n in names:
        if n in seen:
            raise SpecError(f"{what}: {n} is given twice")
        seen.add(n)


def grid_plants(axes: Sequence[Axis], base: CraneParams) -> list[CraneParams]:
    """Every combination of the axes' values (the first axis slowest), rest from ``base``;
    SpecError when a combination is not a valid crane or there are too many."""
    unique_names([a.name for a in axes], "--grid")
    total = int(np.prod([len(a.values) for a in axes])) if axes else 0
    if not 1 <= total <= MAX_COUNT * 10:
        raise SpecError(f"--grid gives {total} plants; 1..{MAX_COUNT * 10} accepted")
    return [
        _plant(base, dict(zip([a.name for a in axes], combo, strict=True)))
        for combo in itertools.product(*(a.values for a in axes))
    ]


def sample_plants(
    ranges: Mapping[str, tuple[float, float]], n: int, seed: int, base: CraneParams
) -> list[CraneParams]:
    """``n`` plants drawn uniformly and independently within ``ranges`` (numpy's default
    generator seeded with ``seed``: the same seed gives the same plants), rest from
    ``base``."""
    if not 1 <= n <= MAX_COUNT * 10:
        raise SpecError(f"--samples must be 1..{MAX_COUNT * 10}, got {n}")
    rng = np.random.default_rng(seed)
    names = list(ranges)
    draws = rng.uniform(0.0, 1.0, size=(n, len(names)))
    out = []
    for row in draws:
        vals = {
            k: ranges[k][0] + u * (ranges[k][1] - ranges[k][0])
            for k, u in zip(names, row, strict=True)
        }
        out.append(_plant(base, vals))
    return out


def _plant(base: CraneParams, values: Mapping[str, float]) -> CraneParams:
    try:
        return base.with_(**{k: float(v) for k, v in values.items()})
    except ValueError as e:
        raise SpecError(f"plant {dict(values)}: {e}") from None
