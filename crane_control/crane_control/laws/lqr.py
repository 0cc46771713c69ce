"""The LQR controller the paper compares against, eq. (33), and LQR gain synthesis."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from crane_control.laws.base import GainSpec
from crane_control.laws.common import CachedLaw
from crane_sim.model import CraneParams, friction_rx


def linearised_model(plant: CraneParams) -> tuple[np.ndarray, np.ndarray]:
    r"""A, B of eqs. (1)-(2) linearised at rest (sin th ~ th, cos th ~ 1, theta_dot^2 ~ 0),
    friction taken as cancelled by the +f_rx of (33).

    State ``z = [x - p_d, x_dot, theta, theta_dot]``, input F [N]:

    .. math::

        \ddot x = \frac{F + m_p g \theta}{m_x}, \qquad
        \ddot\theta = -\frac{F + (m_x + m_p) g \theta}{m_x l}
    """
    mx, mp, l, g = plant.trolley_mass, plant.payload_mass, plant.cable_length, plant.gravity
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, mp * g / mx, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, -(mx + mp) * g / (mx * l), 0.0],
        ]
    )
    B = np.array([[0.0], [1.0 / mx], [0.0], [-1.0 / (mx * l)]])
    return A, B


def care_gains(A, B, Q, R) -> tuple[np.ndarray, np.ndarray]:
    r"""Optimal state feedback ``u = -K z`` for ``dz/dt = A z + B u`` and the cost
    :math:`\int (z^T Q z + u^T R u)\,dt`.

    Solves the continuous algebraic Riccati equation
    :math:`A^T X + X A - X B R^{-1} B^T X + Q = 0` for the stabilising X and returns
    ``(K, X)`` with :math:`K = R^{-1} B^T X`. Needs (A, B) stabilisable, (A, Q^{1/2})
    detectable and R > 0; raises ValueError otherwise (scipy's message included).
    """
    from scipy.linalg import solve_continuous_are  # import only when synthesising

    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    try:
        X = solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ValueError(f"the Riccati equation has no stabilising solution: {e}") from e
    K = np.linalg.solve(R, B.T @ X)
    if not np.all(np.isfinite(K)):
        raise ValueError("the Riccati equation gave non-finite gains")
    # An ill-conditioned problem can come back "solved" with a wrong X: the gains must
    # make the closed loop stable, which is the point of the stabilising solution.
    worst = float(np.max(np.linalg.eigvals(A - B @ K).real))
    if not worst < 0.0:
        raise ValueError(f"the gains do not stabilise the model (eigenvalue real part {worst:g})")
    return K, X


def lqr_gains(plant: CraneParams, Q, R: float) -> tuple[float, float, float, float]:
    """(k1, k2, k3, k4) of eq. (33) minimising the LQR cost on :func:`linearised_model`.

    ``Q`` is the 4x4 state weight (or its diagonal ``[q_x, q_xdot, q_theta,
    q_thetadot]``), ``R`` the scalar force weight [1/N^2].
    """
    A, B = linearised_model(plant)
    Q = np.asarray(Q, dtype=float)
    if Q.ndim == 1:
        Q = np.diag(Q)
    K, _ = care_gains(A, B, Q, [[float(R)]])
    k = K.ravel()
    return (float(k[0]), float(k[1]), float(k[2]), float(k[3]))


class LQRRecord(NamedTuple):
    """What an LQR step records."""

    e_x_m: float  # x - p_d [m]
    f_rx_n: float  # nominal friction compensation f_rx of eq. (3) [N]


def constants(gains, plant) -> tuple:
    """(k1, k2, k3, k4, f0rx, epsilon, k_rx): the gains in use (decision 2) and the
    nominal friction of eq. (3)."""
    if gains["synthesize"]:
        q = [gains["q_x"], gains["q_xdot"], gains["q_theta"], gains["q_thetadot"]]
        try:
            k = lqr_gains(plant, q, gains["r"])
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
            p = plant
            raise ValueError(
                "lqr synthesis failed for these weights/plant "
                f"(q_x {q[0]:g}, q_xdot {q[1]:g}, q_theta {q[2]:g}, q_thetadot {q[3]:g}, "
                f"r {gains['r']:g}; m_x {p.trolley_mass:g} kg, m_p {p.payload_mass:g} kg, "
                f"l {p.cable_length:g} m, g {p.gravity:g} m/s^2): {e}"
            ) from e
    else:
        k = (gains["k1"], gains["k2"], gains["k3"], gains["k4"])
    return (*k, plant.friction_coulomb, plant.friction_epsilon, plant.friction_k_rx)


def start(state, target, c):
    """Stateless (decision 3)."""
    return ()


def step(state, dt, target, c, z):
    """One step of eq. (33): (F [N], z, record of :class:`LQRRecord`)."""
    x, v, th, w = state
    k1, k2, k3, k4, f0rx, eps, k_rx = c
    e = x - target
    f_rx = friction_rx(v, f0rx, eps, k_rx)  # eq. (3), nominal parameters
    f = -k1 * e - k2 * v - k3 * th - k4 * w + f_rx  # eq. (33)
    return f, z, LQRRecord(e_x_m=e, f_rx_n=f_rx)


class LQRLaw(CachedLaw):
    r"""Linear state feedback with friction compensation, eq. (33) (the paper's ref. [20]).

    .. math::

        F = -k_1 (x - p_d) - k_2\dot x - k_3\theta - k_4\dot\theta + f_{rx}(\dot x)
                                                                            \quad (33)

    with f_rx of eq. (3) from the controller's *nominal* friction parameters.

    Decisions where the paper is wrong or silent:

    1. **Signs of k3, k4.** The paper says k1..k4 > 0 but Table I has k3 = -10 N/rad and
       k4 = -5.4 N s/rad; those are the stabilising signs (push the trolley towards the
       side the payload swings to), and the ones an LQR design returns. Table I is kept;
       k3, k4 may take either sign.
    2. **Gain synthesis** (ours): ``synthesize = true`` replaces k1..k4 by the LQR gains of
       the linearised nominal model (:func:`lqr_gains`, the continuous Riccati equation)
       with ``Q = diag(q_x, q_xdot, q_theta, q_thetadot)`` and ``R = r``; recomputed
       whenever a gain or the nominal plant changes (never per step). ``q_x >= 1e-6`` and
       ``r >= 1e-6`` keep the Riccati equation solvable (x observes every mode of the
       linearised crane); weights far apart (``q`` near 1e8 with ``r`` near 1e-6) can still
       defeat the solver, and then the synthesis raises ValueError
       ``lqr synthesis failed for these weights/plant (...): <why>``, which the node
       returns as the refusal of the set, the old gains kept.
       The gains in use are :attr:`effective_gains`. With ``synthesize = false`` the
       q/r gains are ignored.
    3. **Stateless**: ``set_target`` only changes p_d (the force steps by
       ``k1 * (new - old)``); a law switch is a plain start plus the fading transfer bias
       of :mod:`crane_control.loop`.
    """

    name = "lqr"
    GAINS = (
        GainSpec("k1", 35.0, "N/m", "position gain, eq. (33)", 0.0, 1e4, strict_lo=True),
        GainSpec("k2", 20.0, "N s/m", "trolley velocity gain, eq. (33)", 0.0, 1e4),
        GainSpec("k3", -10.0, "N/rad", "swing angle gain, eq. (33)", -1e4, 1e4),
        GainSpec("k4", -5.4, "N s/rad", "swing rate gain, eq. (33)", -1e4, 1e4),
        GainSpec(
            "synthesize",
            False,
            "",
            "false: use k1..k4; true: compute them by LQR from q_* and r (not in the paper)",
        ),
        GainSpec("q_x", 100.0, "1/m^2", "LQR weight on (x - p_d)^2", 1e-6, 1e8),
        GainSpec("q_xdot", 10.0, "s^2/m^2", "LQR weight on x_dot^2", 0.0, 1e8),
        GainSpec("q_theta", 100.0, "1/rad^2", "LQR weight on theta^2", 0.0, 1e8),
        GainSpec("q_thetadot", 1.0, "s^2/rad^2", "LQR weight on theta_dot^2", 0.0, 1e8),
        GainSpec("r", 0.1, "1/N^2", "LQR weight on F^2", 1e-6, 1e8),
    )
    Record = LQRRecord

    constants = staticmethod(constants)
    start = staticmethod(start)
    step = staticmethod(step)

    @property
    def effective_gains(self) -> tuple[float, float, float, float]:
        """(k1, k2, k3, k4) in use: Table I's (or the set ones), or the synthesised ones."""
        return self._c[:4]
