"""Reference shaping: the path p_d(t) a law tracks from where the trolley is to the target.

Pure (``math`` only). One source for every path that runs a law: the controller loop
(:class:`crane_control.loop.ControlLoop`, so the node and ``simulate``) evaluates it per
sample, and the compiled and batch paths take the same values from :func:`samples`.

References (the node's parameter ``reference``):

* ``step``: p_d(t) = target from the first sample (the paper's experiment);
* ``scurve``: a jerk-limited point-to-point motion (seven constant-jerk segments) with
  |p_d'| <= ``max_velocity``, |p_d''| <= ``max_acceleration``, |p_d'''| <= ``max_jerk``;
* ``zv`` / ``zvd``: the step convolved with the zero-vibration (two impulses) or
  zero-vibration-derivative (three impulses) shaper designed for the nominal swing,
  w = sqrt(g/l), damping ratio ``damping``: a staircase whose steps cancel the swing a
  step of the trolley would excite at that frequency (Singer and Seering's shapers).

A plan is made once per move (:func:`plan`: from the trolley position at the move's first
sample to the target) and evaluated at the time since that sample (:func:`evaluate`),
giving (p_d, p_d', p_d'') [m, m/s, m/s^2]. The staircase of zv/zvd has p_d' = p_d'' = 0
between its steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

REFERENCES = ("step", "scurve", "zv", "zvd")
"""The reference kinds, in the order tools list them."""


@dataclass(frozen=True, slots=True)
class ReferenceSpec:
    """What a reference is made of: its kind and the limits or the swing it is shaped for."""

    kind: str = "step"
    max_velocity: float = 0.3  # [m/s] scurve
    max_acceleration: float = 0.5  # [m/s^2] scurve
    max_jerk: float = 2.0  # [m/s^3] scurve
    cable_length: float = 0.75  # [m] nominal l, zv/zvd
    gravity: float = 9.81  # [m/s^2] nominal g, zv/zvd
    damping: float = 0.0  # [1] damping ratio of the nominal swing, zv/zvd

    def validate(self) -> str:
        """Reason this reference cannot be planned, or ""."""
        if self.kind not in REFERENCES:
            return f"reference must be one of {', '.join(REFERENCES)}, got {self.kind!r}"
        for name, unit in (
            ("max_velocity", "m/s"),
            ("max_acceleration", "m/s^2"),
            ("max_jerk", "m/s^3"),
            ("cable_length", "m"),
            ("gravity", "m/s^2"),
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                return f"{name} must be a finite number > 0 {unit}, got {v!r}"
        if not (isinstance(self.damping, (int, float)) and 0.0 <= self.damping < 1.0):
            return f"damping must be >= 0 and < 1, got {self.damping!r}"
        return ""

    def checked(self) -> ReferenceSpec:
        """This spec, or ValueError with the reason it cannot be planned."""
        reason = self.validate()
        if reason:
            raise ValueError(reason)
        return self


STEP = ReferenceSpec()
"""The paper's reference: the target itself from the first sample."""


def shaper(spec: ReferenceSpec) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(impulse times [s], amplitudes summing to 1) of the zv or zvd shaper of ``spec``."""
    w = math.sqrt(spec.gravity / spec.cable_length)
    z = spec.damping
    wd = w * math.sqrt(1.0 - z * z)
    half = math.pi / wd  # half the damped period
    k = math.exp(-z * math.pi / math.sqrt(1.0 - z * z))
    if spec.kind == "zv":
        return (0.0, half), (1.0 / (1.0 + k), k / (1.0 + k))
    d = (1.0 + k) ** 2
    return (0.0, half, 2.0 * half), (1.0 / d, 2.0 * k / d, k * k / d)


def scurve_segments(distance: float, v: float, a: float, j: float) -> tuple[tuple, ...]:
    """The seven (duration [s], jerk [m/s^3]) segments of a jerk-limited move over
    ``distance`` >= 0 [m] that starts and ends at rest, within ``v``, ``a``, ``j``."""
    if distance <= 0.0:
        return ()
    tj = a / j
    if v < a * tj:  # the acceleration limit is never reached at full speed
        tj = math.sqrt(v / j)
        ta = 2.0 * tj
    else:
        ta = tj + v / a
    if v * ta > distance:  # too short to reach v: the peak speed the distance allows
        v = 0.5 * (-a * a / j + math.sqrt((a * a / j) ** 2 + 4.0 * a * distance))
        if v >= a * a / j:
            tj, ta = a / j, a / j + v / a
        else:
            v = (0.5 * distance * math.sqrt(j)) ** (2.0 / 3.0)
            tj = math.sqrt(v / j)
            ta = 2.0 * tj
    tv = max(distance / v - ta, 0.0)
    flat = max(ta - 2.0 * tj, 0.0)
    return ((tj, j), (flat, 0.0), (tj, -j), (tv, 0.0), (tj, -j), (flat, 0.0), (tj, j))


def plan(spec: ReferenceSpec, start: float, target: float) -> tuple:
    """The plan of a move from ``start`` to ``target`` [m]: (kind, start, target, data),
    data being the scurve segments or the shaper's impulses."""
    kind = spec.kind
    if kind == "step" or start == target:
        return ("step", start, target, ())
    if kind == "scurve":
        d = abs(target - start)
        return (
            kind,
            start,
            target,
            scurve_segments(d, spec.max_velocity, spec.max_acceleration, spec.max_jerk),
        )
    return (kind, start, target, shaper(spec))


def evaluate(p: tuple, t: float) -> tuple[float, float, float]:
    """(p_d, p_d', p_d'') of plan ``p`` at ``t`` [s] since the move's first sample."""
    kind, start, target, data = p
    if kind == "step":
        return target, 0.0, 0.0
    if kind == "scurve":
        sign = 1.0 if target > start else -1.0
        x = v = acc = 0.0
        for dur, jerk in data:
            if t < dur:
                xs = x + t * (v + t * (0.5 * acc + t * jerk / 6.0))
                return (
                    start + sign * xs,
                    sign * (v + t * (acc + 0.5 * jerk * t)),
                    sign * (acc + jerk * t),
                )
            x += dur * (v + dur * (0.5 * acc + dur * jerk / 6.0))
            v += dur * (acc + 0.5 * jerk * dur)
            acc += jerk * dur
            t -= dur
        return target, 0.0, 0.0
    times, amps = data
    frac = 0.0
    for ti, ai in zip(times, amps, strict=True):
        if t >= ti:
            frac += ai
    if t >= times[-1]:
        return target, 0.0, 0.0
    return start + (target - start) * frac, 0.0, 0.0


def samples(spec: ReferenceSpec, start: float, target: float, n: int, dt_ns: int) -> list[float]:
    """p_d at samples 0..n of a lock-step run whose samples are ``dt_ns`` apart: the
    values the loop computes from the stamps, for the compiled and batch paths."""
    p = plan(spec, start, target)
    return [evaluate(p, (k * dt_ns) * 1e-9)[0] for k in range(n + 1)]
