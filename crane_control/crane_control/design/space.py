"""The search space of a gain tuning: the law's own gains and their schema ranges (pure).

Every numeric gain of the law's ``GAINS`` (one dimension per element of a vector gain such
as ``sigma``) that changes what the law computes is searched within its schema range
``[lo, hi]`` (narrowed by the user if asked; ``strict_lo`` gains stay above ``lo``). Options
(booleans), ``transfer_tau`` (only acts at a law switch) and gains the law does not read
with its other settings (LQR's ``q_*`` weights while ``synthesize`` is off) are kept as
they are: a gain is searched when changing it changes the law's constants ``c``.

The optimiser works in ``u = asinh(g / 1 unit)``: close to linear for gains below one unit,
close to logarithmic above, for either sign, so one step size fits a gain of 0.3 and one of
50 and the schema's wide ranges (up to +-1e4) stay in a few units of u.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from crane_control.laws import LAWS
from crane_control.laws.base import TRANSFER_TAU
from crane_sim.model import CraneParams


class SpaceError(ValueError):
    """A gain range that cannot be used; the message is one line."""


@dataclass(frozen=True)
class Dim:
    """One searched number: gain ``gain`` (element ``index`` of a vector gain)."""

    gain: str
    index: int | None
    lo: float
    hi: float

    @property
    def label(self) -> str:
        return self.gain if self.index is None else f"{self.gain}[{self.index}]"


def _strict(lo: float, hi: float) -> float:
    return lo + 1e-6 * max(1.0, abs(lo), 1e-3 * abs(hi - lo))


@dataclass(frozen=True)
class SearchSpace:
    """The searched gains of ``law`` around the full gain set ``base``."""

    law: str
    dims: tuple[Dim, ...]
    base: Mapping[str, object]

    def start(self) -> np.ndarray:
        """u of the base gains (clipped into the bounds)."""
        lo, hi = self.bounds()
        u = np.array([math.asinh(_get(self.base, d)) for d in self.dims])
        return np.clip(u, lo, hi)

    def start_gains(self) -> dict[str, object]:
        """The base gains, each searched value clipped into its range (no round trip
        through u, so Table I stays exactly Table I)."""
        return self._with([_get(self.base, d) for d in self.dims])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (
            np.array([math.asinh(d.lo) for d in self.dims]),
            np.array([math.asinh(d.hi) for d in self.dims]),
        )

    def gains(self, u) -> dict[str, object]:
        """The full gain set for the point ``u`` (each value clipped into its range)."""
        return self._with([math.sinh(float(ui)) for ui in u])

    def _with(self, values) -> dict[str, object]:
        """The base gains with the searched ones set to ``values`` (clipped)."""
        out = dict(self.base)
        vec = {k: list(v) for k, v in out.items() if isinstance(v, tuple)}
        for d, v in zip(self.dims, values, strict=True):
            g = min(max(v, d.lo), d.hi)
            if d.index is None:
                out[d.gain] = g
            else:
                vec[d.gain][d.index] = g
        out.update({k: tuple(v) for k, v in vec.items()})
        return out


def _get(gains: Mapping[str, object], d: Dim) -> float:
    v = gains[d.gain]
    return float(v[d.index]) if d.index is not None else float(v)  # type: ignore[index]


def _changes_constants(law: str, base: Mapping, d: Dim, nominal: CraneParams) -> bool:
    ref = LAWS[law](dict(base), nominal).run_constants
    v = _get(base, d)
    for trial in (v * 1.5 + 1.0, v * 0.5 - 1.0, d.lo, d.hi):
        t = min(max(trial, d.lo), d.hi)
        if t == v:
            continue
        g = dict(base)
        if d.index is None:
            g[d.gain] = t
        else:
            e = list(g[d.gain])  # type: ignore[arg-type]
            e[d.index] = t
            g[d.gain] = tuple(e)
        try:
            if LAWS[law](g, nominal).run_constants != ref:
                return True
        except ValueError:
            continue
    return False


def parse_gain_range(law: str, spec: str) -> tuple[str, float, float]:
    """``NAME=lo:hi`` for a gain of ``law`` (a vector gain's every element), within the
    schema's range."""
    cls = LAWS[law]
    name, eq, rest = spec.partition("=")
    name, parts = name.strip(), rest.split(":")
    if not eq or len(parts) != 2:
        raise SpaceError(f"{spec!r}: a gain range is NAME=lo:hi")
    g = cls.gain_spec(name)
    if g is None or g.type not in ("double", "double_array"):
        names = [s.name for s in cls.GAINS if s.type in ("double", "double_array")]
        close = difflib.get_close_matches(name, names, n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise SpaceError(f"{spec!r}: law {law} has no numeric gain {name!r}{hint}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise SpaceError(f"{spec!r}: lo and hi must be numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise SpaceError(f"{spec!r}: need finite lo <= hi")
    for v in (lo, hi):
        reason = g.check(tuple([v] * g.length) if g.is_array else v)
        if reason:
            raise SpaceError(f"{spec!r}: outside the schema: {reason}")
    return name, lo, hi


def search_space(
    law: str,
    base: Mapping[str, object],
    nominal: CraneParams,
    ranges: Mapping[str, tuple[float, float]] | None = None,
) -> SearchSpace:
    """The space of ``law`` around ``base`` (its full gains); ``ranges`` narrow a gain's
    schema range (checked by :func:`parse_gain_range`)."""
    cls = LAWS[law]
    full = {**cls.default_gains(), **dict(base)}
    dims = []
    for g in cls.GAINS:
        if g.name == TRANSFER_TAU.name or g.type not in ("double", "double_array"):
            continue
        lo, hi = (ranges or {}).get(g.name, (g.lo, g.hi))
        if g.strict_lo and lo <= g.lo:
            lo = _strict(g.lo, hi)
        idx = range(g.length) if g.is_array else [None]
        for i in idx:
            d = Dim(g.name, i, float(lo), float(hi))
            if d.lo < d.hi and _changes_constants(law, full, d, nominal):
                dims.append(d)
    if not dims:
        raise SpaceError(f"law {law}: no gain to search")
    return SearchSpace(law, tuple(dims), full)
