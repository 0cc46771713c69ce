"""The enhanced coupling controller the paper compares against, eqs. (34)-(35)."""

from __future__ import annotations

import math

from crane_control.laws.base import GainSpec
from crane_control.laws.common import TRANSFER_TAU, CachedLaw
from crane_sim.model import PlantState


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
       :mod:`crane_control.laws.common` (an offset of int(theta) would move the final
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
        TRANSFER_TAU,
    )
    labels = ("xi_mps", "int_xi_m", "int_theta_rads", "f_rx_n", "f_transfer_n")

    def __init__(self, gains=None, plant=None) -> None:
        self._int_theta = 0.0  # [rad s]
        self._th_prev = 0.0  # [rad]
        self._rec = (0.0,) * len(self.labels)
        super().__init__(gains, plant)

    def _cache(self) -> None:
        g = self.gains
        self._kp, self._kxi, self._lam = g["k_p"], g["k_xi"], g["lambda_theta"]
        p = self.plant
        self._m = p.trolley_mass + p.payload_mass
        self._l_over_g = p.cable_length / p.gravity
        self._inv_g = 1.0 / p.gravity

    def reset(self, state: PlantState, target: float) -> None:
        self.target = target
        I0 = -(self._l_over_g * state.theta_dot + self._inv_g * state.x_dot)
        # A non-finite start state must not stick in the integrator.
        self._int_theta = I0 if I0 - I0 == 0.0 else 0.0
        self._th_prev = state.theta if state.theta - state.theta == 0.0 else 0.0
        self._bias = 0.0

    def set_target(self, state: PlantState, target: float) -> None:
        """New p_d while running: keep int(theta) (decision 4)."""
        self.target = target

    def update(self, state: PlantState, dt: float) -> float:
        x, v, th, w = state
        lam = self._lam
        I = self._int_theta
        if dt > 0.0:
            I_new = I + 0.5 * dt * (th + self._th_prev)
            if I_new - I_new == 0.0:  # finite
                I = self._int_theta = I_new
        if th - th == 0.0:
            self._th_prev = th
        xi = v - lam * th  # eq. (35)
        int_xi = x - lam * I  # decision 1
        f_rx = self._f0 * math.tanh(v / self._eps) - self._krx * abs(v) * v  # eq. (3)
        b = self._transfer(dt) if self._bias else 0.0
        f = (
            -self._kp * (int_xi - self.target)  # eq. (34)
            - self._kxi * xi
            + lam * self._m * w
            + f_rx
            + b
        )
        self._rec = (xi, int_xi, I, f_rx, b)
        return f

    def record(self) -> tuple[float, ...]:
        return self._rec
