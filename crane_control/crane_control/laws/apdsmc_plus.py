"""APD-SMC+: the paper's law with its swing suppression, without its positioning defects.

Derivation, stability argument and measurements: docs/laws.md ("apdsmc_plus").
"""

from __future__ import annotations

import math
from typing import NamedTuple

from crane_control.laws.apdsmc import APDSMCLaw, _project, clip3, estimate_step
from crane_control.laws.apdsmc import constants as apdsmc_constants
from crane_control.laws.base import GainSpec
from crane_control.laws.common import CachedLaw
from crane_sim.model import friction_rx


class APDSMCPlusRecord(NamedTuple):
    """What an APD-SMC+ step records."""

    s_mps: float  # s of eqs. (8), (13) [m/s]
    int_s_m: float  # int(s) = e_xi - alpha theta, e_xi with the swing-state int(theta) [m]
    int_theta_rads: float  # -(l theta_dot + x_dot)/g: int(theta) of eq. (31) [rad s]
    e_xi_m: float  # e_xi of eq. (12) with that int(theta) [m]
    f_integral_n: float  # -k_i * integral of int(s) [N]
    f_friction_n: float  # nominal friction fed forward [N]
    P_hat_1_kg: float  # estimate of m_x + m_p [kg]
    P_hat_2_n: float  # estimate of the friction the feed-forward leaves [N]
    P_hat_3_ns2pm2: float  # estimate of the k_rx the feed-forward leaves [N s^2/m^2]


def constants(gains, plant) -> tuple:
    """APD-SMC's constants (:func:`crane_control.laws.apdsmc.constants`: k_p, k_d, k_s,
    gamma, alpha, 1/sigma_1..3, limits 1..3, epsilon, use_sign, l/g, 1/g), then k_i, k_v,
    integral_band, lambda_ff and the friction fed forward (f0rx, k_rx)."""
    ff = gains["friction_ff"]
    return (
        *apdsmc_constants(gains, plant),
        gains["k_i"],
        gains["k_v"],
        gains["integral_band"],
        gains["lambda_ff"],
        ff * plant.friction_coulomb,
        ff * plant.friction_k_rx,
    )


def start(state, target, c):
    """z = (integral of int(s) [m s], P_hat_1..3): all 0."""
    return (0.0, 0.0, 0.0, 0.0)


def step(state, dt, target, c, z):
    """One APD-SMC+ step: (F [N], next z, record of :class:`APDSMCPlusRecord`)."""
    x, v, th, w = state
    kp, kd, ks, gamma, alpha, is1, is2, is3, lim1, lim2, lim3, eps, use_sign = c[:13]
    l_g, inv_g, ki, kv, band, lam, f0_ff, krx_ff = c[13:]
    J, p1, p2, p3 = z
    s = v - gamma * th - alpha * w  # eqs. (8), (13), unchanged
    I = -(l_g * w + inv_g * v)  # int(theta) of eq. (31), from the swing state
    e_xi = x - gamma * I - target  # eqs. (7), (12) with it
    int_s = e_xi - alpha * th
    om1 = -(gamma + alpha) * w  # eq. (15)
    om2 = -math.tanh(v / eps)
    om3 = abs(v) * v
    if dt > 0.0:
        # the integral runs only near the target (anti-windup): it removes what the
        # friction leaves at the end of a move, not the move itself
        J_new = J + dt * int_s if abs(int_s) < band else J
        q1, q2, q3 = estimate_step(p1, p2, p3, om1, om2, om3, s, dt, is1, is2, is3)  # (18)
        if (J_new + q1 + q2 + q3) - (J_new + q1 + q2 + q3) == 0.0:  # finite only
            J = J_new
            p1, p2, p3 = clip3(q1, q2, q3, lim1, lim2, lim3)
    if use_sign:
        sw = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    else:
        sw = math.tanh(s)
    # the friction of the velocity the law asks for, x_dot - lambda int(s): at speed the
    # friction of the motion, at rest the breakaway towards the target
    f_ff = friction_rx(v - lam * int_s, f0_ff, eps, krx_ff)
    f = -kd * s - kp * int_s - ki * J - ks * sw - (om1 * p1 + om2 * p2 + om3 * p3) + f_ff - kv * v
    rec = APDSMCPlusRecord(
        s_mps=s,
        int_s_m=int_s,
        int_theta_rads=I,
        e_xi_m=e_xi,
        f_integral_n=-ki * J,
        f_friction_n=f_ff,
        P_hat_1_kg=p1,
        P_hat_2_n=p2,
        P_hat_3_ns2pm2=p3,
    )
    return f, (J, p1, p2, p3), rec


def _shared(name: str) -> GainSpec:
    """APD-SMC's gain ``name``, with its Table I default."""
    return next(g for g in APDSMCLaw.GAINS if g.name == name)


class APDSMCPlusLaw(CachedLaw):
    r"""APD-SMC with int(theta) taken from the swing state, the nominal friction fed
    forward, an integral on int(s) and trolley damping (docs/laws.md, "apdsmc_plus").

    .. math::

        \int\theta\,dt := -(l\dot\theta + \dot x)/g, \quad
        \textstyle\int s = x - \gamma\int\theta - p_d - \alpha\theta

        F = -k_d s - k_p \int s - k_i \iint s - k_s\tanh s - \omega^T\hat P
            + \kappa f_{rx}(\dot x) - k_v \dot x

    ``s``, ``omega`` and the update (18) are APD-SMC's (same gains, same decisions 1, 4-7
    of :class:`~crane_control.laws.apdsmc.APDSMCLaw`); ``f_rx`` is eq. (3) with the nominal
    plant, scaled by ``friction_ff`` = kappa. ``set_target`` keeps the state (P_hat and the
    integral), as APD-SMC's; a law switch starts it afresh plus the loop's transfer bias.
    """

    name = "apdsmc_plus"
    GAINS = (
        *(
            _shared(n)
            for n in ("k_p", "k_d", "k_s", "gamma", "alpha", "sigma", "p_hat_limit", "use_sign")
        ),
        GainSpec("k_i", 38.0, "N/(m s)", "gain on the integral of int(s)", 0.0, 1e4),
        GainSpec("k_v", 23.5, "N s/m", "trolley damping -k_v x_dot", 0.0, 1e4),
        GainSpec(
            "integral_band",
            0.0022,
            "m",
            "the integral of int(s) runs only while |int(s)| < integral_band",
            0.0,
            10.0,
        ),
        GainSpec(
            "friction_ff",
            0.51,
            "1",
            "fraction of the nominal friction f_rx(x_dot) of eq. (3) fed forward",
            0.0,
            1.0,
        ),
    )
    GAINS = (
        *GAINS,
        GainSpec(
            "lambda_ff",
            2.3,
            "1/s",
            "the friction fed forward is that of x_dot - lambda_ff int(s)",
            0.0,
            1e3,
        ),
    )
    Record = APDSMCPlusRecord

    constants = staticmethod(constants)
    start = staticmethod(start)
    step = staticmethod(step)

    def _refresh(self) -> None:
        if self._z:  # a smaller p_hat_limit applies at once (limits at c[8:11], as APD-SMC's)
            self._z = (self._z[0], *_project(self._z[1:4], self._c))
