"""The enhanced coupling controller the paper compares against, eqs. (34)-(35)."""

from __future__ import annotations

from typing import NamedTuple

from crane_control.laws.base import GainSpec
from crane_control.laws.common import CachedLaw
from crane_sim.model import friction_rx


class ECCRecord(NamedTuple):
    """What an enhanced-coupling step records."""

    xi_mps: float  # xi of eq. (35) [m/s]
    int_xi_m: float  # int(xi) = x - lambda_theta int(theta), decision 1 [m]
    int_theta_rads: float  # int(theta) [rad s]
    f_rx_n: float  # nominal friction compensation f_rx of eq. (3) [N]


def constants(gains, plant) -> tuple:
    """(k_p, k_xi, lambda_theta, m_x + m_p, l/g, 1/g, f0rx, epsilon, k_rx), nominal plant
    (decision 3)."""
    return (
        gains["k_p"],
        gains["k_xi"],
        gains["lambda_theta"],
        plant.trolley_mass + plant.payload_mass,
        plant.cable_length / plant.gravity,
        1.0 / plant.gravity,
        plant.friction_coulomb,
        plant.friction_epsilon,
        plant.friction_k_rx,
    )


def start(state, target, c):
    """z = (int(theta) [rad s], theta of the last sample [rad]), int(theta) anchored
    (decision 2)."""
    _, v, th, w = state
    I0 = -(c[4] * w + c[5] * v)
    # A non-finite start state must not stick in the integrator.
    return (I0 if I0 - I0 == 0.0 else 0.0, th if th - th == 0.0 else 0.0)


def step(state, dt, target, c, z):
    """One step of eqs. (34)-(35): (F [N], next z, record of :class:`ECCRecord`)."""
    x, v, th, w = state
    kp, kxi, lam, m, _, _, f0rx, eps, k_rx = c
    I, th_prev = z
    if dt > 0.0:
        I_new = I + 0.5 * dt * (th + th_prev)
        if I_new - I_new == 0.0:  # finite
            I = I_new
    if th - th == 0.0:
        th_prev = th
    xi = v - lam * th  # eq. (35)
    int_xi = x - lam * I  # decision 1
    f_rx = friction_rx(v, f0rx, eps, k_rx)  # eq. (3), nominal parameters
    f = -kp * (int_xi - target) - kxi * xi + lam * m * w + f_rx  # eq. (34)
    return f, (I, th_prev), ECCRecord(xi_mps=xi, int_xi_m=int_xi, int_theta_rads=I, f_rx_n=f_rx)


class ECCLaw(CachedLaw):
    r"""Enhanced coupling control, eqs. (34)-(35) (the paper's ref. [23]).

    .. math::

        \xi = \dot x - \lambda_\theta\theta                                  \quad (35)

        F = -k_p\Big(\int\xi\,dt - p_d\Big) - k_\xi\,\xi
            + \lambda_\theta (m_x + m_p)\dot\theta + f_{rx}(\dot x)          \quad (34)

    with f_rx of eq. (3). The paper writes the signal of (35) as xi_x, the name (7) gives
    to a different signal; here it is ``xi`` [m/s] and the gain ``lambda_theta``
    [m/(rad s)].

    Decisions where the paper is wrong or silent:

    1. **Initial condition of int(xi).** Integrated from zero, ``int xi - p_d`` would start
       at ``-p_d`` whatever the trolley's position, and the trolley would come to rest at
       ``p_d + x(0)``. The integral is therefore ``int xi dt = x - lambda_theta *
       int(theta)``: it is computed each step from the measured x and the one integrator
       the law keeps, int(theta) (trapezoidal rule).
    2. **Initial condition of int(theta)**, as for APD-SMC (decision 3 there): the law comes
       to rest at ``x = p_d + lambda_theta * int(theta)`` and the linearised swing
       equation (30) gives ``g int(theta) + l theta_dot + x_dot = const``, so ``reset``
       sets ``int(theta) = -(l theta_dot + x_dot)/g`` (nominal l, g; 0 from rest).
    3. **Model-based terms** ``m_x + m_p`` and f_rx use the controller's *nominal* plant
       (``set_plant``), not the simulator's: Cases 1-2 test exactly that mismatch.
    4. **set_target** keeps int(theta); the force steps by ``k_p * (new - old)``.
    5. **Law switch**: a reset plus the fading transfer bias of
       :mod:`crane_control.loop` (an offset of int(theta) would move the final
       position by ``lambda_theta * offset``).

    A non-finite sample does not enter int(theta) (the force for it is non-finite and the
    loop sends 0 N).
    """

    name = "ecc"
    GAINS = (
        GainSpec("k_p", 20.0, "N/m", "gain on int(xi) - p_d, eq. (34)", 0.0, 1e4, strict_lo=True),
        GainSpec("k_xi", 6.0, "N s/m", "gain on xi, eq. (34)", 0.0, 1e4, strict_lo=True),
        GainSpec(
            "lambda_theta",
            8.0,
            "m/(rad s)",
            "coupling gain lambda_theta of eqs. (34)-(35)",
            0.0,
            1e3,
        ),
    )
    Record = ECCRecord
    constants = staticmethod(constants)
    start = staticmethod(start)
    step = staticmethod(step)
