"""A fused kernel for :func:`crane_control.simulate.simulate`: APD-SMC against the RK4 model.

``simulate`` drives :class:`~crane_control.loop.ControlLoop`, the law and
:func:`crane_sim.model.rk4_step` through three method calls, a ``PlantState`` and a
record tuple per step; at 1 kHz those calls and look-ups cost more than the arithmetic.
This module does the same arithmetic, operation for operation and in the same order, in
one Python loop over plain local floats, for the case that dominates offline work: an
:class:`~crane_control.laws.apdsmc.APDSMCLaw` run with lock-step stamps and no
``before_step`` hook. ``simulate`` picks it (see :func:`fast_apdsmc_supported`) and keeps
the general loop for everything else.

It is not a second implementation to trust: the loop, the law and the model stay the
reference, and ``test/test_fastloop.py`` checks that both paths give bit-identical
trajectories (``==`` on every array) over the parameter cases, gains, saturation, the
P_hat projection, sign(s) and disturbances. Whatever the kernel does not model -- a
non-finite force, an estimate update the law would skip -- makes it give up
(:func:`run_apdsmc` returns None) and ``simulate`` runs the general loop from the start.

Kept bit-identical on purpose:

* the law's dt is ``dt_ns * 1e-9`` (from the integer stamps, as the loop computes it), the
  model's is ``dt``; constants are hoisted only where the loop-invariant sub-expression is
  the leftmost product of the original (``dt * is1 * om1 * s`` = ``(dt * is1) * om1 * s``);
* ``f + f_d`` and ``f_d * l * cos(th)`` stay in the model even without a disturbance
  (``f_d = 0.0``): they can change the sign of a zero;
* the saturation counters and the clamped force array are derived from the raw forces
  after the run, with numpy comparisons that give the clamp's values exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from struct import Struct

import numpy as np

from crane_control.laws.apdsmc import APDSMCLaw
from crane_control.loop import ControlLoop
from crane_sim.model import CraneParams, PlantState

N_COLUMNS = 12
"""Values kept per sample: x, x_dot, theta, theta_dot, F_raw, s, int_s, int_theta, e_xi,
P_hat_1..3 (the transfer bias is 0 throughout: no law switch happens)."""

_ROW = Struct(f"{N_COLUMNS}d")  # one sample, packed in place: no tuple, no list, no GC


def fast_apdsmc_supported(law: object, loop: ControlLoop, dt_ns: int, stamp0_ns: int) -> bool:
    """Whether :func:`run_apdsmc` reproduces ``simulate`` for this run: exactly the
    APD-SMC class (a subclass may override ``update``), positive increasing stamps, and a
    sample period the loop integrates (no gap)."""
    return (
        type(law) is APDSMCLaw
        and stamp0_ns > 0
        and dt_ns > 0
        and dt_ns * 1e-9 <= loop.max_gap
        and loop.catch_law_errors is False
    )


def run_apdsmc(
    law: APDSMCLaw,
    loop: ControlLoop,
    plant: CraneParams,
    n: int,
    dt: float,
    dt_ns: int,
    start: PlantState,
    stamp0_ns: int,
    payload_force: Callable[[float], float] | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]] | None:
    """Samples 0..n of the closed loop, or None when the run leaves what this kernel
    models (then the caller runs the general loop).

    Returns ``(columns, force, force_raw, record)``: an ``(n + 1, N_COLUMNS)`` array whose
    first four columns are x, x_dot, theta, theta_dot, the clamped and the raw force [N],
    and the law's record by label, as :class:`~crane_control.simulate.Trajectory` holds them.

    Sample 0 goes through ``loop.step`` itself (it resets the law: int(theta) anchored,
    P_hat = 0, dt = 0). Samples 1..n are the fused steps; afterwards the law's state and
    ``loop.counters`` are what the general loop would have left.
    """
    r = loop.step(start, stamp0_ns)
    if r.nonfinite:
        return None  # the law restarts on sample 1: not a run this kernel models
    x, v, th, w = start
    size = _ROW.size
    buf = bytearray(size * (n + 1))
    put = _ROW.pack_into
    put(buf, 0, x, v, th, w, r.force_raw, *law.record()[:7])
    m = loop.max_force
    f = r.force

    # --- the law's constants (APDSMCLaw._cache) ------------------------------------------
    kp, kd, ks, gamma, alpha, is1, is2, is3, lim1, lim2, lim3, eps, use_sign = law._c
    target = law.target
    dt_law = dt_ns * 1e-9  # the loop's dt: (stamp_k - stamp_{k-1}) * 1e-9
    hdt_law = 0.5 * dt_law
    dtis1, dtis2, dtis3 = dt_law * is1, dt_law * is2, dt_law * is3
    nga, nkd = -(gamma + alpha), -kd
    I, th_prev = law._int_theta, law._th_prev
    p1, p2, p3 = law._p1, law._p2, law._p3

    # --- the model's constants (rk4_step) --------------------------------------------------
    mx, mp, ll, g = plant.trolley_mass, plant.payload_mass, plant.cable_length, plant.gravity
    f0, inv_eps, krx = plant.friction_coulomb, 1.0 / plant.friction_epsilon, plant.friction_k_rx
    a11, mpl, a22 = mx + mp, mp * ll, mp * ll * ll
    a11a22 = a11 * a22
    nmpgl = -(mp * g * ll)
    h = 0.5 * dt
    k6 = dt / 6.0
    sin, cos, tanh = math.sin, math.cos, math.tanh
    f_d = 0.0

    for off in range(size, size * (n + 1), size):  # samples k = 1..n at off = k * size
        # --- plant: RK4 from sample k-1 with F (and f_d) held, eqs. (1)-(3) ----------------
        if payload_force is not None:
            f_d = payload_force((off // size - 1) * dt)
        ext = f + f_d
        fdl = f_d * ll
        # k1
        s_, c_ = sin(th), cos(th)
        b1 = ext - (f0 * tanh(v * inv_eps) - krx * abs(v) * v) + mpl * w * w * s_  # (1), (3)
        b2 = nmpgl * s_ + fdl * c_  # eq. (2), x_ddot form (typo fixed)
        a12 = mpl * c_
        det = a11a22 - a12 * a12
        a1, al1 = (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det
        # k2
        v2, w2, th2 = v + h * a1, w + h * al1, th + h * w
        s_, c_ = sin(th2), cos(th2)
        b1 = ext - (f0 * tanh(v2 * inv_eps) - krx * abs(v2) * v2) + mpl * w2 * w2 * s_
        b2 = nmpgl * s_ + fdl * c_
        a12 = mpl * c_
        det = a11a22 - a12 * a12
        a2, al2 = (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det
        # k3
        v3, w3, th3 = v + h * a2, w + h * al2, th + h * w2
        s_, c_ = sin(th3), cos(th3)
        b1 = ext - (f0 * tanh(v3 * inv_eps) - krx * abs(v3) * v3) + mpl * w3 * w3 * s_
        b2 = nmpgl * s_ + fdl * c_
        a12 = mpl * c_
        det = a11a22 - a12 * a12
        a3, al3 = (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det
        # k4
        v4, w4, th4 = v + dt * a3, w + dt * al3, th + dt * w3
        s_, c_ = sin(th4), cos(th4)
        b1 = ext - (f0 * tanh(v4 * inv_eps) - krx * abs(v4) * v4) + mpl * w4 * w4 * s_
        b2 = nmpgl * s_ + fdl * c_
        a12 = mpl * c_
        det = a11a22 - a12 * a12
        a4, al4 = (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det
        x = x + k6 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + k6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        th = th + k6 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        w = w + k6 * (al1 + 2.0 * al2 + 2.0 * al3 + al4)

        # --- law: APD-SMC update on sample k (APDSMCLaw.update, dt > 0) ---------------------
        s = v - gamma * th - alpha * w  # eqs. (8), (13)
        om1 = nga * w  # eq. (15)
        om2 = -tanh(v / eps)
        om3 = abs(v) * v
        I_new = I + hdt_law * (th + th_prev)  # int(theta), trapezoidal
        q1 = p1 + dtis1 * om1 * s  # eq. (18), sign flipped (decision 1)
        q2 = p2 + dtis2 * om2 * s
        q3 = p3 + dtis3 * om3 * s
        fin = I_new + q1 + q2 + q3
        if fin - fin != 0.0:
            return None  # the law would skip this update: leave it to the general loop
        I = I_new
        p1 = lim1 if q1 > lim1 else (-lim1 if q1 < -lim1 else q1)  # box projection (decision 7)
        p2 = lim2 if q2 > lim2 else (-lim2 if q2 < -lim2 else q2)
        p3 = lim3 if q3 > lim3 else (-lim3 if q3 < -lim3 else q3)
        th_prev = th
        e_xi = x - gamma * I - target  # eqs. (7), (12)
        int_s = e_xi - alpha * th  # decision 2: the initial condition of eq. (29)
        if use_sign:
            sw = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)  # eq. (17)
        else:
            sw = tanh(s)  # eq. (19)
        raw = nkd * s - kp * int_s - ks * sw - (om1 * p1 + om2 * p2 + om3 * p3) + 0.0  # (19)
        if raw - raw != 0.0:
            return None  # non-finite: the loop would send 0 N and restart the law
        # --- loop: saturation (ControlLoop.step) --------------------------------------------
        f = m if raw > m else (-m if raw < -m else raw)
        put(buf, off, x, v, th, w, raw, s, int_s, I, e_xi, p1, p2, p3)

    out = np.frombuffer(buf).reshape(n + 1, N_COLUMNS)
    # What the general loop leaves behind: the law's state and the loop's counters.
    law._int_theta, law._th_prev = I, th_prev
    law._p1, law._p2, law._p3 = p1, p2, p3
    if n:
        law._rec = (s, int_s, I, e_xi, p1, p2, p3, 0.0)
    raw = out[:, 4]
    sat = (raw > m) | (raw < -m)
    c = loop.counters
    c.steps += n
    c.saturated_steps += int(np.count_nonzero(sat[1:]))
    c.saturation_episodes += int(np.count_nonzero(sat[1:] & ~sat[:-1]))
    # the loop's clamp, element for element (a NaN cannot occur: the kernel gave up)
    force = np.where(raw > m, m, np.where(raw < -m, -m, raw))
    labels = law.labels
    record = {lab: out[:, 5 + i] for i, lab in enumerate(labels[:7])}
    record[labels[7]] = np.zeros(n + 1)  # the transfer bias: no law switch, so 0 N
    return out, force, raw, record
