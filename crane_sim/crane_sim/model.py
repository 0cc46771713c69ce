"""The 2D overhead crane of the paper, eqs. (1)-(3), and a fixed-step RK4 integrator.

Pure Python (``math`` only, no numpy on the per-step path: plain floats are ~10x cheaper
for a 4-state system), no rclpy. Time enters as ``dt`` [s]. The dynamics are plain scalar
functions of floats and tuples of floats (:func:`friction_rx`, :func:`crane_accelerations`,
:func:`rk4`): the simulator node calls them as they are, and the offline fast path
(``crane_control.compiled``) compiles these same functions; nothing is written twice.

Equations of motion, with the typo of the paper's eq. (2) fixed (it prints x_dot where
the Lagrangian gives x_ddot)::

    (m_x + m_p) x'' + m_p l cos(th) th'' - m_p l th'^2 sin(th) = F - f_rx + f_d      (1)
    m_p l^2 th'' + m_p l cos(th) x''   + m_p g l sin(th)     = f_d l cos(th)       (2)
    f_rx = f0rx tanh(x'/eps) - k_rx |x'| x'                                         (3)

``f_d`` [N] is an optional horizontal force on the payload (a disturbance input: gust,
push); it enters both equations through the generalised forces of a force applied at
the payload, x_p = x + l sin(th). It is not in the paper; with ``f_d = 0`` the model is
exactly (1)-(3).

References
----------
M. Zhang et al., "Adaptive Proportional-Derivative Sliding Mode Control Law With Improved
Transient Performance for Underactuated Overhead Crane Systems" (``shared/paper``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import NamedTuple

from crane_msgs_py.runtime.schema import Param, check_values

G_STANDARD = 9.81
"""Gravitational acceleration used by the paper [m/s^2]."""


class PlantState(NamedTuple):
    """Crane state vector ``[x, x_dot, theta, theta_dot]`` in SI units."""

    x: float  # [m] trolley position
    x_dot: float  # [m/s] trolley velocity
    theta: float  # [rad] payload swing, 0 = hanging straight down
    theta_dot: float  # [rad/s] swing rate


REST = PlantState(0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class CraneParams:
    """Physical parameters of the crane. Defaults: the paper's testbed (Section IV).

    Attributes
    ----------
    trolley_mass : float
        m_x [kg].
    payload_mass : float
        m_p [kg].
    cable_length : float
        l [m].
    gravity : float
        g [m/s^2].
    friction_coulomb : float
        f0rx [N] (Coulomb level of eq. (3)).
    friction_epsilon : float
        epsilon [m/s] (velocity scale of the tanh in eq. (3)).
    friction_k_rx : float
        k_rx [N s^2/m^2] (quadratic coefficient of eq. (3); the testbed's is -0.5, so
        the friction grows with speed).

    Each must lie in its range of :data:`PARAM_RANGES` (:meth:`validate`).
    """

    trolley_mass: float = 7.0
    payload_mass: float = 1.025
    cable_length: float = 0.75
    gravity: float = G_STANDARD
    friction_coulomb: float = 4.4
    friction_epsilon: float = 0.01
    friction_k_rx: float = -0.5

    def validate(self) -> str:
        """Return the reason these parameters are invalid, or "" when they are valid."""
        return validate_params({f.name: getattr(self, f.name) for f in fields(self)})

    def checked(self) -> CraneParams:
        """Return self, or raise ValueError with the reason if invalid."""
        reason = self.validate()
        if reason:
            raise ValueError(reason)
        return self

    def with_(self, **changes: float) -> CraneParams:
        """A validated copy with some fields changed (ValueError if invalid)."""
        return replace(self, **changes).checked()


PARAM_UNITS = {
    "trolley_mass": "kg",
    "payload_mass": "kg",
    "cable_length": "m",
    "gravity": "m/s^2",
    "friction_coulomb": "N",
    "friction_epsilon": "m/s",
    "friction_k_rx": "N s^2/m^2",
}

PARAM_RANGES = {
    # name: (lo, hi), both inclusive. Wide enough for any laboratory crane, narrow enough
    # that the model and the laws' synthesis stay well conditioned: a mass of 1e-300 kg
    # passes "> 0" but makes 1/m_x overflow and the LQR's Riccati solver fail.
    "trolley_mass": (0.1, 1000.0),
    "payload_mass": (0.01, 1000.0),
    "cable_length": (0.05, 20.0),
    "gravity": (0.1, 30.0),
    "friction_coulomb": (0.0, 1000.0),
    "friction_epsilon": (1e-3, 10.0),
    "friction_k_rx": (-1000.0, 1000.0),
}
"""The accepted range of each physical parameter, in the unit of :data:`PARAM_UNITS`. The
nodes declare the same ranges as their parameters' ``floating_point_range``."""


PARAMS: dict[str, Param] = {
    name: Param(name, float(getattr(CraneParams(), name)), unit, "", *PARAM_RANGES[name])
    for name, unit in PARAM_UNITS.items()
}
"""Each physical parameter as a schema :class:`~crane_msgs_py.runtime.schema.Param`: its
unit, default and range (the nodes declare them with their own descriptions,
``crane_sim.settings``, ``crane_control.controller_params``)."""


def validate_params(values: dict[str, float]) -> str:
    """Check a (possibly partial) set of crane parameters by name.

    Returns a reason a user can act on (``"cable_length must be >= 0.05 and <= 20 m, got
    0.0"``: the schema's wording, :meth:`Param.check`), or "" when every given value is
    acceptable. Unknown names are reported too.
    """
    return check_values(
        PARAMS, values, exact=False, unknown=lambda n: f"unknown crane parameter '{n}'"
    )


def plant_constants(p: CraneParams) -> tuple[float, float, float, float, float, float, float]:
    """The floats the dynamics read, in one tuple: ``(m_x, m_p, l, g, f0rx, eps, k_rx)``.

    The functions below take this tuple rather than a :class:`CraneParams` so that the
    very same functions also compile (``crane_control.compiled``): numba reads tuples of
    floats, not dataclasses.
    """
    return (
        p.trolley_mass,
        p.payload_mass,
        p.cable_length,
        p.gravity,
        p.friction_coulomb,
        p.friction_epsilon,
        p.friction_k_rx,
    )


def friction_rx(x_dot: float, f0rx: float, epsilon: float, k_rx: float) -> float:
    """Trolley friction f_rx [N] of eq. (3) at speed ``x_dot`` [m/s]: the one place it is
    written (the model and the laws that compensate it both call this)."""
    return f0rx * math.tanh(x_dot / epsilon) - k_rx * abs(x_dot) * x_dot  # eq. (3)


def friction(x_dot: float, p: CraneParams) -> float:
    """f_rx [N] of eq. (3) with the friction parameters of ``p``."""
    return friction_rx(x_dot, p.friction_coulomb, p.friction_epsilon, p.friction_k_rx)


def crane_accelerations(
    x_dot: float, theta: float, theta_dot: float, force: float, f_d: float, c: tuple
) -> tuple[float, float]:
    """Solve eqs. (1)-(2) for (x_ddot [m/s^2], theta_ddot [rad/s^2]); ``c`` is
    :func:`plant_constants`.

    The 2x2 mass matrix M(q) of eq. (4) has det = m_p l^2 (m_x + m_p sin^2 th) > 0
    (Property 1), so the solve never divides by zero for valid parameters.
    """
    mx, mp, l, g, f0rx, eps, k_rx = c
    s, co = math.sin(theta), math.cos(theta)
    f_rx = friction_rx(x_dot, f0rx, eps, k_rx)  # eq. (3)
    b1 = force - f_rx + mp * l * theta_dot * theta_dot * s + f_d  # eq. (1) right-hand side
    b2 = -mp * g * l * s + f_d * l * co  # eq. (2), x_ddot form (typo fixed)
    a11, a12, a22 = mx + mp, mp * l * co, mp * l * l
    det = a11 * a22 - a12 * a12
    return (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det


def accelerations(
    x_dot: float, theta: float, theta_dot: float, force: float, p: CraneParams, f_d: float = 0.0
) -> tuple[float, float]:
    """:func:`crane_accelerations` with the parameters of ``p``."""
    return crane_accelerations(x_dot, theta, theta_dot, force, f_d, plant_constants(p))


def rk4(
    state: tuple[float, float, float, float], force: float, f_d: float, dt: float, c: tuple
) -> tuple[float, float, float, float]:
    """Advance ``state`` = (x, x_dot, theta, theta_dot) by ``dt`` [s] with classical RK4,
    ``force`` and ``f_d`` [N] held over the step (zero-order hold, as a digital controller
    applies them); ``c`` is :func:`plant_constants`. The one integrator of the suite."""
    x, v, th, w = state
    a1, al1 = crane_accelerations(v, th, w, force, f_d, c)
    h = 0.5 * dt
    v2, w2 = v + h * a1, w + h * al1
    a2, al2 = crane_accelerations(v2, th + h * w, w2, force, f_d, c)
    v3, w3 = v + h * a2, w + h * al2
    a3, al3 = crane_accelerations(v3, th + h * w2, w3, force, f_d, c)
    v4, w4 = v + dt * a3, w + dt * al3
    a4, al4 = crane_accelerations(v4, th + dt * w3, w4, force, f_d, c)
    k = dt / 6.0
    return (
        x + k * (v + 2.0 * v2 + 2.0 * v3 + v4),
        v + k * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        th + k * (w + 2.0 * w2 + 2.0 * w3 + w4),
        w + k * (al1 + 2.0 * al2 + 2.0 * al3 + al4),
    )


def rk4_step(
    state: PlantState, force: float, dt: float, p: CraneParams, f_d: float = 0.0
) -> PlantState:
    """:func:`rk4` with the parameters of ``p``, as a :class:`PlantState`."""
    return PlantState(*rk4(state, force, f_d, dt, plant_constants(p)))


def energy(state: PlantState, p: CraneParams) -> float:
    """Mechanical energy [J]: 1/2 q_dot^T M(q) q_dot + m_p g l (1 - cos th)."""
    _, v, th, w = state
    mx, mp, l = p.trolley_mass, p.payload_mass, p.cable_length
    kinetic = 0.5 * (mx + mp) * v * v + mp * l * math.cos(th) * v * w + 0.5 * mp * l * l * w * w
    return kinetic + mp * p.gravity * l * (1.0 - math.cos(th))


def small_angle_period(p: CraneParams) -> float:
    """Period [s] of the free swing with a free (frictionless) trolley, small angles.

    Linearising (1)-(2) with F = 0 and no friction gives
    th'' = -g (m_x + m_p) / (l m_x) th: the pendulum 2 pi sqrt(l/g) shortened by the
    trolley recoiling, by the factor sqrt(m_x / (m_x + m_p)).
    """
    return (
        2.0
        * math.pi
        * math.sqrt(p.cable_length / p.gravity)
        * math.sqrt(p.trolley_mass / (p.trolley_mass + p.payload_mass))
    )


# --- disturbances ------------------------------------------------------------------------


PULSE_SHAPES = ("constant", "half_sine")
"""Shapes of :class:`PayloadPulse`: a constant force over the window (a steady push, the
``wind`` case), or one half sine over it (a knock: the ``disturbance`` case, Case 3)."""


@dataclass(frozen=True, slots=True)
class PayloadPulse:
    """A horizontal force on the payload from ``start`` to ``end`` [s]: ``force`` [N]
    throughout (``shape = "constant"``), or ``force * sin(pi (t - start)/(end - start))``
    (``"half_sine"``, a knock).

    The paper's Case 3 ("external disturbances with an amplitude of about 1 degree ...
    between about 8 s and 9 s") is :func:`case3_disturbance`, a knock at 8 s; the steady
    push that holds the payload at 1 degree from 8 s to 9 s is :func:`wind_disturbance`.
    """

    start: float = 8.0  # [s]
    end: float = 9.0  # [s]
    force: float = 0.0  # [N] the constant force, or the peak of the half sine
    shape: str = "constant"  # one of PULSE_SHAPES

    def __call__(self, t: float) -> float:
        """Force [N] at time ``t`` [s] (steps are evaluated at their start time)."""
        if not self.start <= t < self.end:
            return 0.0
        if self.shape == "half_sine":
            return self.force * math.sin(math.pi * (t - self.start) / (self.end - self.start))
        return self.force


KNOCK_DURATION = 0.1
"""Duration of the Case 3 knock [s]: a tap, short against the swing period (1.7 s)."""


def knock_force(p: CraneParams, degrees: float, duration: float = KNOCK_DURATION) -> float:
    """Peak [N] of a half-sine knock of ``duration`` [s] on the payload that sets it
    swinging with an amplitude of ``degrees`` when the trolley is held still.

    The held pendulum, linearised, is l th'' + g th = f_d / m_p. A half sine
    f sin(a t), a = pi/T, over [0, T] leaves the free oscillation of amplitude
    (f / (m_p l w)) |int_0^T sin(a t) e^{-i w t} dt| = (f / (m_p l w)) 2 a cos(w T/2) /
    (a^2 - w^2), w = sqrt(g/l); this solves that for f (T < pi/w).
    """
    w = math.sqrt(p.gravity / p.cable_length)
    a = math.pi / duration
    gain = 2.0 * a * math.cos(0.5 * w * duration) / (a * a - w * w)
    return math.radians(degrees) * p.payload_mass * p.cable_length * w / gain


def case3_disturbance(p: CraneParams | None = None, degrees: float = 1.0) -> PayloadPulse:
    """Case 3: a knock on the payload at 8 s that sets it swinging by about ``degrees``.

    Read as what it is on a testbed (someone taps the payload): a short half-sine force
    (:data:`KNOCK_DURATION`) whose impulse starts a swing of the given amplitude about
    the vertical, zero mean. It does transfer momentum, so laws that integrate theta
    keep a trace of it (docs/decisions.md).
    """
    p = p or CraneParams()
    return PayloadPulse(8.0, 8.0 + KNOCK_DURATION, knock_force(p, degrees), "half_sine")


def wind_disturbance(p: CraneParams | None = None, degrees: float = 1.0) -> PayloadPulse:
    """The ``wind`` case: a steady 1-second push that holds the payload at ``degrees``.

    A steady horizontal force f on the payload holds it at tan(th) = f / (m_p g).
    """
    p = p or CraneParams()
    return PayloadPulse(8.0, 9.0, p.payload_mass * p.gravity * math.tan(math.radians(degrees)))


def kick(state: PlantState, delta_theta_dot: float) -> PlantState:
    """An instantaneous kick of the payload: add ``delta_theta_dot`` [rad/s] to the swing
    rate (an impulse on the payload, e.g. a hand push)."""
    return state._replace(theta_dot=state.theta_dot + delta_theta_dot)


def simulate_open_loop(
    state: PlantState,
    forces: list[float],
    dt: float,
    p: CraneParams,
    f_d: list[float] | None = None,
) -> list[PlantState]:
    """States after each step for a given force sequence: [s0, s1, ..., sN]."""
    out = [state]
    for k, f in enumerate(forces):
        state = rk4_step(state, f, dt, p, 0.0 if f_d is None else f_d[k])
        out.append(state)
    return out
