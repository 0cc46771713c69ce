"""Many closed-loop APD-SMC runs at once: the plant and the law vectorised over numpy arrays.

For tuning and Monte Carlo work (a sweep over payload mass and cable length, say), one
step of N runs costs about as much as a few scalar steps. Each step is ~150 numpy calls on
preallocated arrays (``out=``, views made once, no temporaries); with N = 1000 a third of
the time is the 4 sin and 4 cos calls of RK4 (libm), the rest the calls' fixed cost and
their reads from L2. It is the same arithmetic as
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
    mpg = mp * g
    a11g = a11 * g
    ninv_l = -(1.0 / ln)  # -(X) * (inv_d * inv_l) == X * (inv_d * -inv_l), exactly
    h = 0.5 * dt

    # Every ufunc writes (positional out) into a preallocated array through a view made once,
    # here: a fresh temporary or a fresh view (a[0]) costs ~0.2 us of a ~0.5 us ufunc call on
    # 1000 runs. Scalars go in as 0-d arrays, which a ufunc converts faster than Python floats.
    # The operations and their order are those of the loop this replaced (bit-identical on
    # the bench's grid); only m_p l w^2 sin is grouped as (m_p l (w sin)) w.
    def c0(value: float) -> np.ndarray:
        return np.array(value, dtype=float)

    h_, dt_, k6_, one = c0(h), c0(dt), c0(dt / 6.0), c0(1.0)
    f0_, inv_e_, mx_ = c0(f0), c0(inv_e), c0(mx)
    gamma_, alpha_, eps_, tgt_ = c0(gamma), c0(alpha), c0(eps), c0(target)
    om1_, nkd_, kp_, ks_ = c0(-(gamma + alpha)), c0(-kd), c0(kp), c0(ks)
    fmax_, nfmax_ = c0(max_force), c0(-max_force)
    # the estimates, their adaptation gains and their box, rows in the order of omega below
    p_hat = np.zeros((3, n))  # P_hat_3, P_hat_1, P_hat_2
    gain = np.repeat([[dt * is3], [dt * is1], [-(dt * is2)]], n, axis=1)
    lim = np.repeat([[lim3], [lim1], [lim2]], n, axis=1)
    nlim = -lim

    # Two plant-state buffers, swapped every step: the other one holds the previous sample
    # (theta_prev, int(theta)) and receives the next state. Rows: 0 F, 1 int(theta), 2 x,
    # 3 theta, 4 x', 5 theta', 6 x'', 7 theta'' (RK4 stage 1): rows 2:6 are the state,
    # rows 4:8 its derivative.
    bufs = (np.zeros((8, n)), np.zeros((8, n)))
    # RK4 stages 2-4, rows: theta, x', theta', x'', theta'' (rows 1:5: the derivative)
    stages = [np.zeros((5, n)) for _ in range(3)]
    # omega of eq. (15) as (omega_3, omega_1, tanh(x'/eps) = -omega_2), then tanh(s) and
    # the stage-1 friction tanh(x'/eps_f): rows 2:5 come from one tanh call on `args`
    om = np.empty((5, n))
    om3, om1, _, tanh_s, tanh_f = om
    om_w, tanh_out = om[0:3], om[2:5]
    args = np.empty((3, n))
    v_eps, s, v_epsf = args  # s of eqs. (8), (13)
    omp, gp = np.empty((3, n)), np.empty((3, n))
    omp3, omp1, omp2 = omp
    gp3, gp1, gp2 = gp
    u4, t4 = np.empty((4, n)), np.empty((4, n))
    t3 = t4[:3]
    peaks = np.zeros((2, n))  # max |F|, max |theta|
    t2, qr, dd = np.empty((2, n)), np.empty((2, n)), np.empty((2, n))  # qr: D x'', -l D th''
    q, r = qr
    inv_d, inv_dl = dd
    int_s, t, sin_t, cos_t, b1 = (np.empty(n) for _ in range(5))
    vw_t = np.empty((2, n))
    abs_v, w_sin = vw_t
    krx_mpl = np.stack([np.full(n, krx), mpl])

    sin, cos, tanh, absf = np.sin, np.cos, np.tanh, np.abs
    mul, add, sub, div = np.multiply, np.add, np.subtract, np.divide
    mini, maxi = np.minimum, np.maximum  # out= by keyword: positional is deprecated for these

    def acc(th, v, w, vw, f, fric, out):
        # eqs. (1)-(2) solved in closed form: with D = m_x + m_p sin^2, b1 = F - f_rx +
        # m_p l w^2 sin: x'' = (b1 + m_p g sin cos)/D, th'' = -((m_x+m_p) g sin + cos b1)/(l D)
        # vw: the rows (v, w); fric: tanh(v/eps_f) at stage 1, whose |v| is already in
        # abs_v (the law needs both), else None; out: the rows (x'', theta'')
        sin(th, sin_t)
        cos(th, cos_t)
        if fric is None:
            mul(v, inv_e_, t)
            fric = tanh(t, t)
            absf(v, abs_v)
        mul(fric, f0_, t)
        sub(f, t, b1)
        mul(w, sin_t, w_sin)
        mul(vw_t, krx_mpl, vw_t)
        mul(vw_t, vw, vw_t)  # k_rx |v| v, m_p l (w sin) w
        add(b1, abs_v, b1)
        add(b1, w_sin, b1)
        mul(mp, sin_t, t)
        mul(t, sin_t, t)
        add(t, mx_, t)
        div(one, t, inv_d)
        mul(inv_d, ninv_l, inv_dl)
        mul(mpg, sin_t, q)
        mul(q, cos_t, q)
        add(b1, q, q)
        mul(a11g, sin_t, r)
        mul(cos_t, b1, b1)
        add(r, b1, r)
        mul(qr, dd, out)

    def views(buf):
        # F, int(theta), x, theta, x', theta'; (F, theta) for the peaks; the state, its
        # derivative, (theta, x', theta'), (theta', x'', theta''), stage 1's (x'', theta'')
        return (*buf[:6], buf[0:4:3], buf[2:6], buf[4:8], buf[3:6], buf[5:8], buf[6:8], buf[4:6])

    # per stage: theta, x', theta', (theta, x', theta'), the derivative, (theta', x'', theta''),
    # (x'', theta''), (x', theta')
    stage_views = [(y[0], y[1], y[2], y[0:3], y[1:5], y[2:5], y[3:5], y[1:3]) for y in stages]
    th2, v2, w2, y2, k2, dk2, a2, vw2 = stage_views[0]
    th3, v3, w3, y3, k3, dk3, a3, vw3 = stage_views[1]
    th4, v4, w4, y4, k4, _, a4, vw4 = stage_views[2]
    cur, prev = views(bufs[0]), views(bufs[1])

    steps = round(duration / dt)
    for k in range(steps + 1):
        F, I, x, th, v, w, f_th, st, k1, y1, dk1, a1, vw1 = cur
        # --- the law (APDSMCLaw.update), dt = 0 on the first sample ---
        mul(th, gamma_, t)
        sub(v, t, s)
        mul(w, alpha_, t)
        sub(s, t, s)  # eqs. (8), (13)
        mul(w, om1_, om1)  # eq. (15)
        absf(v, abs_v)
        mul(abs_v, v, om3)
        div(v, eps_, v_eps)
        mul(v, inv_e_, v_epsf)
        tanh(args, tanh_out)  # -omega_2, tanh(s) of eq. (19), the friction
        if k > 0:
            add(th, prev[3], t)
            mul(t, h_, t)
            add(prev[1], t, I)  # int(theta), trapezoidal
            # eq. (18), sign flipped (decision 1); then the box projection (decision 7)
            mul(gain, om_w, gp)
            mul(gp3, s, gp3)
            mul(gp1, s, gp1)
            mul(gp2, s, gp2)
            add(p_hat, gp, p_hat)
            maxi(p_hat, nlim, out=p_hat)
            mini(p_hat, lim, out=p_hat)
        mul(I, gamma_, t)
        sub(x, t, int_s)
        sub(int_s, tgt_, int_s)
        mul(th, alpha_, t)
        sub(int_s, t, int_s)  # eqs. (7), (12), decision 2
        mul(s, nkd_, F)
        mul(int_s, kp_, t)
        sub(F, t, F)
        mul(tanh_s, ks_, t)
        sub(F, t, F)
        mul(om_w, p_hat, omp)
        sub(omp1, omp2, t)
        add(t, omp3, t)
        sub(F, t, F)  # -omega^T P_hat (decision 1)
        maxi(F, nfmax_, out=F)
        mini(F, fmax_, out=F)
        absf(f_th, t2)
        maxi(peaks, t2, out=peaks)
        if k == steps:
            break
        # --- the plant (model.rk4_step) ---
        acc(th, v, w, vw1, F, tanh_f, a1)
        mul(dk1, h_, t3)
        add(y1, t3, y2)
        acc(th2, v2, w2, vw2, F, None, a2)
        mul(dk2, h_, t3)
        add(y1, t3, y3)
        acc(th3, v3, w3, vw3, F, None, a3)
        mul(dk3, dt_, t3)
        add(y1, t3, y4)
        acc(th4, v4, w4, vw4, F, None, a4)
        add(k2, k2, u4)  # x + dt/6 (v + 2 v2 + 2 v3 + v4), and so on
        add(k1, u4, u4)
        add(k3, k3, t4)
        add(u4, t4, u4)
        add(u4, k4, u4)
        mul(u4, k6_, u4)
        add(st, u4, prev[7])
        cur, prev = prev, cur
    x, th = cur[2], cur[3]
    return BatchResult(
        x.copy(), th.copy(), peaks[1].copy(), peaks[0].copy(), p_hat[[1, 2, 0]].T.copy()
    )
