"""The sliding-mode controller the paper compares against, eq. (36), sign-corrected."""

from __future__ import annotations

import math
from typing import NamedTuple

from crane_control.laws.base import GainSpec
from crane_control.laws.common import CachedLaw
from crane_sim.model import friction_rx


class SMCRecord(NamedTuple):
    """What a sliding-mode step records."""

    s11_mps: float  # the surface s11 of eq. (36) [m/s]
    f_rx_n: float  # nominal friction compensation f_rx of eq. (3) [N]


def constants(gains, plant) -> tuple:
    """(lambda_11, lambda_21, alpha_21, k_s, m_x, m_p, l, g, alpha_21 g / l, f0rx,
    epsilon, k_rx), nominal plant (decision 2)."""
    a21 = gains["alpha_21"]
    p = plant
    return (
        gains["lambda_11"],
        gains["lambda_21"],
        a21,
        gains["k_s"],
        p.trolley_mass,
        p.payload_mass,
        p.cable_length,
        p.gravity,
        a21 * p.gravity / p.cable_length,
        p.friction_coulomb,
        p.friction_epsilon,
        p.friction_k_rx,
    )


def start(state, target, c):
    """Stateless (decision 4)."""
    return ()


def step(state, dt, target, c, z):
    """One step of eq. (36), sign-corrected: (F [N], z, record of :class:`SMCRecord`)."""
    x, v, th, w = state
    l11, l21, a21, ks, mx, mp, l, g, a21g_l, f0rx, eps, k_rx = c
    sn, cs = math.sin(th), math.cos(th)
    s11 = v + l11 * (x - target) + a21 * w + l21 * th  # eq. (36)
    den = l - a21 * cs
    f_rx = friction_rx(v, f0rx, eps, k_rx)  # eq. (3), nominal parameters
    if not den > 1e-9 * l:  # decision 3
        return math.nan, z, SMCRecord(s11_mps=s11, f_rx_n=f_rx)
    cc = (mx + mp * sn * sn) * l / den
    f = (
        -cc * ks * math.tanh(s11)  # eq. (36), reaching sign corrected
        - mp * sn * (g * cs + l * w * w)
        - cc * (l11 * v + l21 * w - a21g_l * sn)
        + f_rx  # friction compensation, as in (33)-(34)
    )
    return f, z, SMCRecord(s11_mps=s11, f_rx_n=f_rx)


class SMCLaw(CachedLaw):
    r"""Sliding-mode control on the surface of eq. (36), with its equivalent control
    derived from the model (1)-(2) and friction compensation added.

    Surface (36), state x [m], x_dot [m/s], theta [rad], theta_dot [rad/s]:

    .. math::

        s_{11} = \dot x + \lambda_{11}(x - p_d) + \alpha_{21}\dot\theta + \lambda_{21}\theta

    Law (36) with the reaching term's sign corrected, plus f_rx of eq. (3):

    .. math::

        F = -c\,k_s\tanh(s_{11}) - m_p\sin\theta\,(g\cos\theta + l\dot\theta^2)
            - c\Big(\lambda_{11}\dot x + \lambda_{21}\dot\theta
                    - \frac{\alpha_{21} g}{l}\sin\theta\Big) + f_{rx}(\dot x),
        \qquad c = \frac{(m_x + m_p\sin^2\theta)\,l}{l - \alpha_{21}\cos\theta}

    **Derivation.** With D = m_x + m_p sin^2(th), solving (1)-(2) (the x_ddot form of (2))
    for the accelerations gives

    .. math::

        \ddot x = \frac{F - f_{rx} + m_p\sin\theta\,(l\dot\theta^2 + g\cos\theta)}{D},
        \qquad
        \ddot\theta = -\frac{(m_x + m_p) g\sin\theta
                      + \cos\theta\,(F - f_{rx} + m_p l\dot\theta^2\sin\theta)}{l D}

    so that

    .. math::

        \dot s_{11} = \ddot x + \alpha_{21}\ddot\theta + \lambda_{11}\dot x
                      + \lambda_{21}\dot\theta
        = \frac{F - f_{rx}}{c} + \frac{m_p\sin\theta\,(g\cos\theta + l\dot\theta^2)}{c}
          - \frac{\alpha_{21} g}{l}\sin\theta + \lambda_{11}\dot x + \lambda_{21}\dot\theta

    (using :math:`m_p\cos^2\theta - m_x - m_p = -D`). Setting
    :math:`\dot s_{11} = -k_s\tanh(s_{11})` and solving for F gives the law above: it is
    the printed (36) term by term, except that (36) prints ``+c k_s tanh(s11)``, which
    makes ``ds11/dt = +k_s tanh(s11)`` -- the surface repels and the trolley runs away
    (or, with friction, stalls short of the target). The sign is flipped here, and
    ``+f_rx`` is added as (33) and (34) do, so that ``ds11/dt = -k_s tanh(s11)`` holds
    exactly on the nominal plant, friction included (the tests check both facts).

    Decisions:

    1. **Reaching-term sign** flipped, as derived above.
    2. **Friction compensation** ``+f_rx`` with the *nominal* friction parameters; all of
       m_x, m_p, l, g are the controller's nominal plant (``set_plant``), not the
       simulator's: Cases 1-2 test that mismatch.
    3. **alpha_21 <= 0** (Table I: -0.3): then ``l - alpha_21 cos(th) >= l > 0`` for
       |th| < pi/2 (Assumption (6)); a positive alpha_21 could make it vanish. Should it
       still be <= 1e-9 l (|th| > pi/2 with |alpha_21| >= l), the law returns NaN and the
       loop sends 0 N.
    4. **Stateless**: ``set_target`` only changes p_d; a law switch is a plain start plus
       the fading transfer bias of :mod:`crane_control.loop`.
    """

    name = "smc"
    GAINS = (
        GainSpec(
            "lambda_11",
            1.2,
            "1/s",
            "position weight of the surface, eq. (36)",
            0.0,
            1e3,
            strict_lo=True,
        ),
        GainSpec(
            "lambda_21",
            -2.5,
            "m/(rad s)",
            "swing angle weight of the surface, eq. (36)",
            -1e3,
            1e3,
        ),
        GainSpec(
            "alpha_21", -0.3, "m/rad", "swing rate weight of the surface, eq. (36)", -1e3, 0.0
        ),
        GainSpec("k_s", 1.3, "m/s^2", "reaching gain, ds11/dt = -k_s tanh(s11)", 0.0, 1e3),
    )
    Record = SMCRecord
    constants = staticmethod(constants)
    start = staticmethod(start)
    step = staticmethod(step)
