"""PD on trolley position and swing: the simplest baseline (not in the paper)."""

from __future__ import annotations

from crane_control.laws.base import ControlLaw, GainSpec
from crane_sim.model import PlantState


class PDLaw(ControlLaw):
    """PD regulation of x to p_d with swing damping.

    .. math::  F = -k_p (x - p_d) - k_d \\dot x - k_\\theta \\theta - k_\\omega \\dot\\theta

    No friction compensation: with Coulomb friction the trolley stops where
    ``|k_p (x - p_d)| < f0rx``, i.e. within f0rx/k_p of the target. Negative swing gains
    damp the swing (pushing the trolley under the payload); the defaults are chosen for the
    testbed, not taken from the paper. Stateless, so a law switch is bumpless only in the
    sense that there is nothing to wind up.
    """

    name = "pd"
    GAINS = (
        GainSpec("k_p", 40.0, "N/m", "position gain", 0.0, 1e4),
        GainSpec("k_d", 25.0, "N s/m", "trolley velocity gain", 0.0, 1e4),
        GainSpec("k_theta", -10.0, "N/rad", "swing angle gain", -1e4, 1e4),
        GainSpec("k_omega", -5.0, "N s/rad", "swing rate gain", -1e4, 1e4),
    )
    labels = ("e_x_m",)

    def __init__(self, gains=None, plant=None) -> None:
        self._e = 0.0
        super().__init__(gains, plant)

    def reset(self, state: PlantState, target: float) -> None:
        self.target = target
        self._e = state.x - target

    def update(self, state: PlantState, dt: float) -> float:
        g = self.gains
        e = state.x - self.target
        self._e = e
        return (
            -g["k_p"] * e
            - g["k_d"] * state.x_dot
            - g["k_theta"] * state.theta
            - (g["k_omega"] * state.theta_dot)
        )

    def record(self) -> tuple[float, ...]:
        return (self._e,)
