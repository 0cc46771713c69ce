"""The adaptive PD sliding-mode controller (APD-SMC) of the paper, eqs. (7)-(19)."""

from __future__ import annotations

import math
from typing import NamedTuple

from crane_control.laws.base import GainSpec
from crane_control.laws.common import CachedLaw


class APDSMCRecord(NamedTuple):
    """What an APD-SMC step records (the ``controller_state`` columns after the header)."""

    s_mps: float  # s of eqs. (8), (13) [m/s]
    int_s_m: float  # int(s) = e_xi - alpha theta, decision 2 [m]
    int_theta_rads: float  # int(theta) [rad s]
    e_xi_m: float  # e_xi of eq. (12) [m]
    P_hat_1_kg: float  # estimate of m_x + m_p [kg]
    P_hat_2_n: float  # estimate of f0rx [N]
    P_hat_3_ns2pm2: float  # estimate of k_rx [N s^2/m^2]


def constants(gains, plant) -> tuple:
    """(k_p, k_d, k_s, gamma, alpha, 1/sigma_1..3, p_hat_limit_1..3, epsilon, use_sign,
    l/g, 1/g): the gains and nominal-plant values :func:`step` and :func:`start` read."""
    sig = gains["sigma"]
    lim1, lim2, lim3 = gains["p_hat_limit"]
    return (
        gains["k_p"],
        gains["k_d"],
        gains["k_s"],
        gains["gamma"],
        gains["alpha"],
        1.0 / sig[0],  # sigma^-1 of eq. (18)
        1.0 / sig[1],
        1.0 / sig[2],
        lim1,
        lim2,
        lim3,
        plant.friction_epsilon,  # decision 5
        bool(gains["use_sign"]),  # a bool in the tuple: numba compiles the branch on it
        plant.cable_length / plant.gravity,
        1.0 / plant.gravity,
    )


def _project(p, c):
    """P_hat clipped to the box of decision 7."""
    lim1, lim2, lim3 = c[8], c[9], c[10]
    return (min(max(p[0], -lim1), lim1), min(max(p[1], -lim2), lim2), min(max(p[2], -lim3), lim3))


def estimate_step(p1, p2, p3, om1, om2, om3, s, dt, is1, is2, is3):
    """One Euler step of eq. (18), sign flipped (decision 1): the unprojected estimate."""
    return p1 + dt * is1 * om1 * s, p2 + dt * is2 * om2 * s, p3 + dt * is3 * om3 * s


def clip3(q1, q2, q3, lim1, lim2, lim3):
    """Each q_i clipped to [-lim_i, lim_i]: the box projection of decision 7."""
    return (
        lim1 if q1 > lim1 else (-lim1 if q1 < -lim1 else q1),
        lim2 if q2 > lim2 else (-lim2 if q2 < -lim2 else q2),
        lim3 if q3 > lim3 else (-lim3 if q3 < -lim3 else q3),
    )


def start(state, target, c):
    """z = (int(theta) [rad s], theta of the last sample [rad], P_hat_1..3): P_hat = 0
    (paper), int(theta) anchored per decision 3."""
    _, v, th, w = state
    # Decision 3: int(theta)(0) = -(l theta_dot + x_dot)/g, 0 from rest (eq. 31).
    I0 = -(c[13] * w + c[14] * v)
    # A non-finite start state must not stick in the integrator.
    return (I0 if I0 - I0 == 0.0 else 0.0, th if th - th == 0.0 else 0.0, 0.0, 0.0, 0.0)


def step(state, dt, target, c, z):
    """One APD-SMC step, eqs. (7)-(19): (F [N], next z, record of :class:`APDSMCRecord`)."""
    x, v, th, w = state
    kp, kd, ks, gamma, alpha, is1, is2, is3, lim1, lim2, lim3, eps, use_sign, _, _ = c
    I, th_prev, p1, p2, p3 = z
    s = v - gamma * th - alpha * w  # eqs. (8), (13)
    om1 = -(gamma + alpha) * w  # eq. (15)
    om2 = -math.tanh(v / eps)
    om3 = abs(v) * v
    if dt > 0.0:
        I_new = I + 0.5 * dt * (th + th_prev)  # int(theta), trapezoidal
        # eq. (18), sign flipped (decision 1); then the box projection (decision 7)
        q1, q2, q3 = estimate_step(p1, p2, p3, om1, om2, om3, s, dt, is1, is2, is3)
        # x - x == 0 only for finite x: a bad sample must not poison the integrators
        if (I_new + q1 + q2 + q3) - (I_new + q1 + q2 + q3) == 0.0:
            I = I_new
            p1, p2, p3 = clip3(q1, q2, q3, lim1, lim2, lim3)
    if th - th == 0.0:
        th_prev = th
    e_xi = x - gamma * I - target  # eqs. (7), (12)
    int_s = e_xi - alpha * th  # decision 2: the initial condition of eq. (29)
    if use_sign:
        sw = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)  # eq. (17)
    else:
        sw = math.tanh(s)  # eq. (19)
    f = -kd * s - kp * int_s - ks * sw - (om1 * p1 + om2 * p2 + om3 * p3)  # (19), decision 1
    rec = APDSMCRecord(
        s_mps=s,
        int_s_m=int_s,
        int_theta_rads=I,
        e_xi_m=e_xi,
        P_hat_1_kg=p1,
        P_hat_2_n=p2,
        P_hat_3_ns2pm2=p3,
    )
    return f, (I, th_prev, p1, p2, p3), rec


class APDSMCLaw(CachedLaw):
    r"""APD-SMC, eqs. (7)-(19), with the paper's sign and initial-condition gaps resolved.

    Signals (paper symbols; state x [m], x_dot [m/s], theta [rad], theta_dot [rad/s]):

    .. math::

        \xi_x = x - \gamma \int\theta\,dt                                   \quad (7)

        e_\xi = \xi_x - p_d                                                  \quad (12)

        s = \dot e_\xi - \alpha\dot\theta = \dot x - \gamma\theta - \alpha\dot\theta
                                                                            \quad (8),(13)

        \omega = [-(\gamma+\alpha)\dot\theta,\; -\tanh(\dot x/\varepsilon),\;
                  |\dot x|\dot x]^T                                          \quad (15)

        F = -k_d s - k_p \int s\,dt - k_s \tanh(s) - \omega^T\hat P          \quad (19)

        \dot{\hat P} = +\sigma^{-1}\omega s,\quad \hat P(0) = 0              \quad (18)

    Decisions where the paper is wrong or silent:

    1. **Sign of the estimate.** As printed, (19) adds ``+omega^T P_hat`` and (18) updates
       with ``-sigma^-1 omega s``; then P_hat converges toward ``-P``. Here both signs are
       flipped, which gives the identical closed loop (substitute P_hat -> -P_hat) and
       makes P_hat estimate P = [m_x + m_p, f0rx, k_rx] of (16) itself: with (14),
       ``-omega^T P`` is exactly the term that cancels ``-(gamma + alpha)(m_x + m_p)
       theta_dot - f_rx``, and the Lyapunov derivative (24) keeps its cancellation with
       P_tilde = P - P_hat (22).
    2. **Initial condition of int(s).** The proof's (29) needs ``int(s) = 0  =>
       x - p_d - gamma*int(theta) = 0``, i.e. ``int s dt = e_xi - alpha*theta``. The
       integral of s from zero would lose p_d (s does not contain it) and the trolley would
       never be sent to the target. So int(s) is not integrated separately: it is
       computed each step as ``x - gamma*int(theta) - p_d - alpha*theta`` from the one
       integrator the law keeps, int(theta) (trapezoidal rule over the samples).
    3. **Initial condition of int(theta).** (31) uses ``int theta dt = -(l/g) theta_dot -
       x_dot/g``, which holds from a state at rest with int(theta)(0) = 0 but not from a
       moving start: integrating the linearised swing equation (30) gives
       ``g int(theta) + l theta_dot + x_dot = const``, and the law comes to rest at
       ``x = p_d + gamma * int(theta)``. ``reset`` therefore sets
       ``int(theta) = -(l theta_dot + x_dot)/g`` (nominal l, g; 0 from rest, as in the
       paper), so the trolley goes to p_d from any start, not to p_d plus
       ``gamma (l theta_dot(0) + x_dot(0))/g`` (16 cm for x_dot(0) = 0.2 m/s).
    4. **tanh or sign.** tanh(s) of (19) by default; ``use_sign = true`` (a boolean
       parameter) selects sign(s) of (17) for the chattering comparison (sign(0) = 0).
    5. **epsilon** in omega_2 is the controller's nominal ``plant.friction_epsilon``.
    6. **sigma** is the diagonal of the 3x3 update gain matrix (a 3-vector, each > 0);
       (18) uses its inverse. With sigma = 20 the adaptation is slow (rate 0.05).
    7. **Bound on P_hat** (ours): after each update every element is clipped to
       ``[-p_hat_limit_i, +p_hat_limit_i]``. For a diagonal sigma this box projection
       never increases ``P_tilde^T sigma P_tilde`` while the true P lies inside the box, so
       (24) still holds; it keeps P_hat finite whatever the input. An update that would be
       non-finite (a non-finite sample) is skipped, so one bad sample cannot poison the
       estimate or int(theta); the force for it is then non-finite and the loop sends 0 N.
    8. **The printed gains** of (24): the proof writes ``-k_p s^2``; with (19) it is
       ``-k_d s^2`` (k_d multiplies s). Both must be > 0; validation requires it.
    9. **set_target** keeps P_hat (the plant has not changed) and int(theta) (it is
       already consistent with (31)); only p_d changes, so int(s) shifts by the change of
       target and the force steps by ``k_p * (new - old)`` -- the start of a new move.
    10. **Law switch**: the loop resets the law (P_hat = 0, int(theta) anchored as in 3)
        plus the fading transfer bias of :mod:`crane_control.loop`. An offset of
        int(theta) could make the first force equal the last one too, but would move the
        final position by ``gamma * offset``; see that module.

    Friction: at rest the law is a PD on ``e_xi - alpha*theta``, not an integral on the
    position error; Coulomb friction is overcome only while
    ``|k_p int(s) + omega^T P_hat| > f0rx``, so the trolley comes to rest (creeps, with the
    tanh friction of (3)) within about f0rx/k_p of p_d + gamma*int(theta). Nothing here
    removes that error; it is the paper's law.
    """

    name = "apdsmc"
    GAINS = (
        GainSpec("k_p", 50.0, "N/m", "gain on int(s), eq. (19)", 0.0, 1e4, strict_lo=True),
        GainSpec("k_d", 6.0, "N s/m", "gain on s, eq. (19)", 0.0, 1e4, strict_lo=True),
        GainSpec("k_s", 10.0, "N", "sliding-mode gain on tanh(s), eq. (19)", 0.0, 1e3),
        GainSpec("gamma", 8.0, "m/(rad s)", "coupling gain of xi_x, eq. (7)", 0.0, 1e3),
        GainSpec("alpha", 10.0, "m/rad", "sliding constant, eq. (13)", 0.0, 1e3),
        GainSpec(
            "sigma",
            (20.0, 20.0, 20.0),
            "1",
            "diagonal of the update gain matrix; eq. (18) uses its inverse (its units follow"
            " the paper's dimensionally mixed regressor (14))",
            0.0,
            1e6,
            strict_lo=True,
        ),
        GainSpec(
            "p_hat_limit",
            (50.0, 50.0, 50.0),
            "kg, N, N s^2/m^2",
            "bound |P_hat_i| <= limit_i (box projection, not in the paper)",
            0.0,
            1e6,
            strict_lo=True,
        ),
        GainSpec("use_sign", False, "", "false: tanh(s) of eq. (19); true: sign(s) of eq. (17)"),
    )
    Record = APDSMCRecord

    constants = staticmethod(constants)
    start = staticmethod(start)
    step = staticmethod(step)

    def _refresh(self) -> None:
        if self._z:  # a smaller p_hat_limit applies at once
            self._z = (*self._z[:2], *_project(self._z[2:], self._c))

    @property
    def p_hat(self) -> tuple[float, float, float]:
        """The estimate of P = [m_x + m_p, f0rx, k_rx], eq. (16): [kg, N, N s^2/m^2]."""
        return self._z[2:5]

    def set_p_hat(self, p_hat: tuple[float, float, float]) -> None:
        """Preset the estimate (a warm start from an earlier run, or a test), clipped to
        ``p_hat_limit``; the next ``reset`` returns it to 0 as the paper's P_hat(0) = 0."""
        p = tuple(float(v) for v in p_hat)
        if len(p) != 3 or not all(math.isfinite(v) for v in p):
            raise ValueError(f"P_hat must be 3 finite numbers, got {p_hat!r}")
        self._z = (*self._z[:2], *_project(p, self._c))
