"""PD on trolley position and swing: the simplest baseline (not in the paper)."""

from __future__ import annotations

from crane_control.laws.base import GainSpec
from crane_control.laws.common import TRANSFER_TAU, CachedLaw
from crane_sim.model import PlantState


class PDLaw(CachedLaw):
    r"""PD regulation of x to p_d with swing damping (not in the paper; a baseline).

    .. math::  F = -k_p (x - p_d) - k_d \dot x - k_\theta \theta - k_\omega \dot\theta

    No friction compensation and no model: with Coulomb friction f0rx the trolley is
    driven with less than f0rx once ``|k_p (x - p_d)| < f0rx`` (11 cm for k_p = 40 N/m), and
    with the tanh friction of eq. (3) it then only creeps towards p_d, so its final error
    is the largest of the laws here. Negative swing gains damp the swing (they push the
    trolley towards the side the payload swings to); the defaults are chosen for the
    testbed, not taken from the paper. Stateless: ``set_target`` only changes p_d; a law
    switch is a plain start plus the fading transfer bias of
    :mod:`crane_control.laws.common`.
    """

    name = "pd"
    GAINS = (
        GainSpec("k_p", 40.0, "N/m", "position gain", 0.0, 1e4),
        GainSpec("k_d", 25.0, "N s/m", "trolley velocity gain", 0.0, 1e4),
        GainSpec("k_theta", -10.0, "N/rad", "swing angle gain", -1e4, 1e4),
        GainSpec("k_omega", -5.0, "N s/rad", "swing rate gain", -1e4, 1e4),
        TRANSFER_TAU,
    )
    labels = ("e_x_m", "f_transfer_n")

    def __init__(self, gains=None, plant=None) -> None:
        self._rec = (0.0, 0.0)
        super().__init__(gains, plant)

    def _cache(self) -> None:
        g = self.gains
        self._kp, self._kd, self._kth, self._kw = g["k_p"], g["k_d"], g["k_theta"], g["k_omega"]

    def reset(self, state: PlantState, target: float) -> None:
        self.target = target
        self._bias = 0.0
        self._rec = (state.x - target, 0.0)

    def set_target(self, state: PlantState, target: float) -> None:
        self.target = target

    def update(self, state: PlantState, dt: float) -> float:
        x, v, th, w = state
        e = x - self.target
        b = self._transfer(dt) if self._bias else 0.0
        self._rec = (e, b)
        return -self._kp * e - self._kd * v - self._kth * th - self._kw * w + b

    def record(self) -> tuple[float, ...]:
        return self._rec
