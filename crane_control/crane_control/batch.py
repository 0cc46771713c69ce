"""Many closed-loop APD-SMC runs at once: the plant and the law vectorised over numpy arrays.

For tuning and Monte Carlo work (a sweep over payload mass and cable length, say), one
step of N runs costs about as much as a few scalar steps. It is the same arithmetic as
:class:`crane_control.laws.apdsmc.APDSMCLaw` driven by :func:`crane_control.simulate.simulate`
(from rest, saturation at ``max_force``, dt = 0 on the first sample), which
``test_batch.py`` checks run for run to 1e-9. The law uses the controller's nominal plant
(``nominal``) whatever the simulated one is, as on the real testbed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from crane_control.laws.apdsmc import APDSMCLaw
from crane_sim.model import CraneParams


@dataclass
class BatchResult:
    """Final state and a few per-run figures of a batch, each an array of length N."""

    x: np.ndarray  # [m] final trolley position
    theta: np.ndarray  # [rad] final swing
    max_swing: np.ndarray  # [rad] max |theta| over the run
    peak_force: np.ndarray  # [N] max |F| over the run
    p_hat: np.ndarray  # (N, 3) final estimate [kg, N, N s^2/m^2]


def simulate_apdsmc_batch(
    payload_mass: np.ndarray,
    cable_length: np.ndarray,
    duration: float = 20.0,
    dt: float = 1e-3,
    target: float = 0.6,
    max_force: float = 100.0,
    gains: Mapping[str, object] | None = None,
    nominal: CraneParams | None = None,
    plant: CraneParams | None = None,
) -> BatchResult:
    """Run APD-SMC from rest on N plants that differ in payload mass [kg] and cable
    length [m] (arrays of equal length); the other physical constants come from
    ``plant`` (testbed defaults)."""
    law = APDSMCLaw(gains, nominal)  # validates the gains, gives the cached constants
    kp, kd, ks, gamma, alpha, is1, is2, is3, lim1, lim2, lim3, eps, use_sign = law._c
    if use_sign:
        raise ValueError("the batch runner implements tanh(s) only (use_sign = 0)")
    plant = plant or CraneParams()
    mp = np.asarray(payload_mass, dtype=float)
    ln = np.asarray(cable_length, dtype=float)
    if mp.shape != ln.shape or mp.ndim != 1:
        raise ValueError("payload_mass and cable_length must be 1-D arrays of equal length")
    for name, arr in (("payload_mass", mp), ("cable_length", ln)):
        if not (np.all(np.isfinite(arr)) and np.all(arr > 0)):
            raise ValueError(f"every {name} must be finite and > 0")
    n = mp.size
    mx, g = plant.trolley_mass, plant.gravity
    f0, inv_e, krx = plant.friction_coulomb, 1.0 / plant.friction_epsilon, plant.friction_k_rx
    a11 = mx + mp
    mpl = mp * ln

    x = np.zeros(n)
    v = np.zeros(n)
    th = np.zeros(n)
    w = np.zeros(n)
    I = np.zeros(n)  # int(theta); 0 from rest (APD-SMC decision 3)
    th_prev = np.zeros(n)
    p1 = np.zeros(n)
    p2 = np.zeros(n)
    p3 = np.zeros(n)
    max_swing = np.zeros(n)
    peak = np.zeros(n)
    h = 0.5 * dt
    k6 = dt / 6.0
    sin, cos, tanh, absf, mini, maxi = np.sin, np.cos, np.tanh, np.abs, np.minimum, np.maximum

    inv_l = 1.0 / ln
    mpg = mp * g
    a11g = a11 * g

    def acc(vv, tt, ww, force):
        # eqs. (1)-(2) solved in closed form: with D = m_x + m_p sin^2, b1 = F - f_rx +
        # m_p l w^2 sin: x'' = (b1 + m_p g sin cos)/D, th'' = -((m_x+m_p) g sin + cos b1)/(l D)
        s_, c_ = sin(tt), cos(tt)
        b1 = force - f0 * tanh(vv * inv_e) + krx * absf(vv) * vv + mpl * ww * ww * s_
        inv_d = 1.0 / (mx + mp * s_ * s_)
        return (b1 + mpg * s_ * c_) * inv_d, -(a11g * s_ + c_ * b1) * (inv_d * inv_l)

    steps = round(duration / dt)
    for k in range(steps + 1):
        # --- the law (APDSMCLaw.update), dt = 0 on the first sample ---
        s = v - gamma * th - alpha * w
        om1 = -(gamma + alpha) * w
        om2 = -tanh(v / eps)
        om3 = absf(v) * v
        if k > 0:
            I = I + h * (th + th_prev)
            # np.clip costs several us of call overhead; two ufuncs cost one
            p1 = mini(maxi(p1 + (dt * is1) * om1 * s, -lim1), lim1)
            p2 = mini(maxi(p2 + (dt * is2) * om2 * s, -lim2), lim2)
            p3 = mini(maxi(p3 + (dt * is3) * om3 * s, -lim3), lim3)
        th_prev = th
        int_s = x - gamma * I - target - alpha * th
        f = -kd * s - kp * int_s - ks * tanh(s) - (om1 * p1 + om2 * p2 + om3 * p3)
        f = mini(maxi(f, -max_force), max_force)
        np.maximum(peak, absf(f), out=peak)
        np.maximum(max_swing, absf(th), out=max_swing)
        if k == steps:
            break
        # --- the plant (model.rk4_step) ---
        a1, al1 = acc(v, th, w, f)
        v2, w2 = v + h * a1, w + h * al1
        a2, al2 = acc(v2, th + h * w, w2, f)
        v3, w3 = v + h * a2, w + h * al2
        a3, al3 = acc(v3, th + h * w2, w3, f)
        v4, w4 = v + dt * a3, w + dt * al3
        a4, al4 = acc(v4, th + dt * w3, w4, f)
        x = x + k6 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        th_new = th + k6 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        v = v + k6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        w = w + k6 * (al1 + 2.0 * al2 + 2.0 * al3 + al4)
        th = th_new
    return BatchResult(x, th, max_swing, peak, np.stack([p1, p2, p3], axis=1))
