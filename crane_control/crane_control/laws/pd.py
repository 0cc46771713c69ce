"""PD on trolley position and swing: the simplest baseline (not in the paper)."""

from __future__ import annotations

from typing import NamedTuple

from crane_control.laws.base import GainSpec
from crane_control.laws.common import CachedLaw


class PDRecord(NamedTuple):
    """What a PD step records."""

    e_x_m: float  # x - p_d [m]


def constants(gains, plant) -> tuple:
    """(k_p, k_d, k_theta, k_omega)."""
    return (gains["k_p"], gains["k_d"], gains["k_theta"], gains["k_omega"])


def start(state, target, c):
    """Stateless."""
    return ()


def step(state, dt, target, c, z):
    """F = -k_p (x - p_d) - k_d x_dot - k_theta theta - k_omega theta_dot."""
    x, v, th, w = state
    kp, kd, kth, kw = c
    e = x - target
    return -kp * e - kd * v - kth * th - kw * w, z, PDRecord(e_x_m=e)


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
    :mod:`crane_control.loop`.
    """

    name = "pd"
    GAINS = (
        GainSpec("k_p", 40.0, "N/m", "position gain", 0.0, 1e4),
        GainSpec("k_d", 25.0, "N s/m", "trolley velocity gain", 0.0, 1e4),
        GainSpec("k_theta", -10.0, "N/rad", "swing angle gain", -1e4, 1e4),
        GainSpec("k_omega", -5.0, "N s/rad", "swing rate gain", -1e4, 1e4),
    )
    Record = PDRecord
    constants = staticmethod(constants)
    start = staticmethod(start)
    step = staticmethod(step)
