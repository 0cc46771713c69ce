"""The offline fast path: the laws' and the model's own functions, compiled with numba.

Nothing here restates an equation. :func:`jit` compiles a plain Python function of this
suite as it is -- a law's ``start`` and ``step``, :func:`crane_sim.model.rk4`,
:func:`crane_control.loop.command_force` -- after compiling, the same way, every function
of the suite it calls (``friction_rx``, ``crane_accelerations``, ...). The closed loop
below is the lock-step exchange of :func:`crane_control.simulate.simulate` reduced to what
a run without a ``before_step`` hook needs, with the loop's rules applied by the loop's
own function: the first sample starts the move with dt = 0, a non-finite output sends
0 N and restarts the law on the next sample, every force goes through ``command_force``.
``test/test_compiled.py`` holds this path equal to the plain one (1e-12, every law).

numba is imported only here, so the nodes never load it. A law's kernels are compiled
once per process and kept per law class (cost: docs/performance.md). There is no on-disk
cache (docs/decisions.md): numba's cache does not notice a change in a called function of
another file, so a stale kernel could silently differ from the plain path. Divisions use
numba's ``error_model="numpy"`` (no zero check): none can be by zero for validated
parameters.
"""

from __future__ import annotations

import types
from collections.abc import Callable

import numpy as np
from numba import njit, prange

from crane_control.loop import command_force
from crane_sim.model import rk4

_OURS = ("crane_sim", "crane_control")
_JITTED: dict[Callable, Callable] = {}
_KERNELS: dict[tuple[Callable, Callable], tuple[Callable, Callable]] = {}


def jit(fn: Callable) -> Callable:
    """``fn`` compiled by numba (nopython), with every plain function of this suite it
    calls compiled in the same way, so a law may call the model's ``friction_rx``."""
    done = _JITTED.get(fn)
    if done is not None:
        return done
    glob = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        obj = glob.get(name)
        if isinstance(obj, types.FunctionType) and obj.__module__.startswith(_OURS):
            glob[name] = jit(obj)
    clone = types.FunctionType(fn.__code__, glob, fn.__name__, fn.__defaults__, fn.__closure__)
    clone.__module__, clone.__qualname__ = fn.__module__, fn.__qualname__
    done = _JITTED[fn] = njit(error_model="numpy")(clone)
    return done


def kernels(law_type: type) -> tuple[Callable, Callable]:
    """``(run, batch)`` compiled for a law class (its ``start`` and ``step``).

    ``run(c, target, state, n, dt, dt_law, max_force, pc, f_d, traj, rec)`` runs samples
    0..n from ``state`` (x, x_dot, theta, theta_dot) and returns ``(final state, z,
    last record, max |theta|, max |F|, last raw output)``; when ``traj`` has n + 1 rows it
    receives per sample x, x_dot, theta, theta_dot, the raw output and the force sent, and
    ``rec`` the law's record. ``c`` is the law's constants, ``pc`` the simulated plant's
    :func:`~crane_sim.model.plant_constants`, ``dt`` the model's step and ``dt_law`` the
    loop's (from the integer stamps), ``f_d[k]`` the payload force over step k.

    ``batch(c, target, state, n, dt, dt_law, max_force, pcs, final, rec)`` runs one such
    run per row of ``pcs`` (plant constants), in parallel, without a disturbance; row i of
    ``final`` gets x, x_dot, theta, theta_dot, max |theta|, max |F| and row i of ``rec``
    the last record.

    Both run with one target throughout (the step reference); :func:`tracking_kernels`
    gives the same two with p_d per sample.
    """
    key = (law_type.start, law_type.step)
    found = _KERNELS.get(key)
    if found is not None:
        return found
    track, batch_track = tracking_kernels(law_type)

    def run(c, target, state, n, dt, dt_law, max_force, pc, f_d, traj, rec):
        targets = np.full(n + 1, target)
        return track(c, targets, state, n, dt, dt_law, max_force, pc, f_d, traj, rec)

    def batch(c, target, state, n, dt, dt_law, max_force, pcs, final, rec):
        batch_track(c, np.full(n + 1, target), state, n, dt, dt_law, max_force, pcs, final, rec)

    found = _KERNELS[key] = (njit(error_model="numpy")(run), njit(error_model="numpy")(batch))
    return found


def tracking_kernels(law_type: type) -> tuple[Callable, Callable]:
    """``(track, batch_track)``: :func:`kernels`' ``run`` and ``batch`` with ``targets``,
    p_d at samples 0..n (:func:`crane_control.reference.samples`), in place of ``target``.
    """
    key = (law_type.start, law_type.step, "track")
    found = _KERNELS.get(key)
    if found is not None:
        return found
    start, step = jit(law_type.start), jit(law_type.step)
    advance, command = jit(rk4), jit(command_force)
    n_rec = len(law_type.Record._fields)

    def track(c, targets, state, n, dt, dt_law, max_force, pc, f_d, traj, rec):
        keep = traj.shape[0] > n
        z = start(state, targets[0], c)
        d = 0.0  # the first sample starts the move with dt = 0
        max_th = max_f = 0.0
        for k in range(n + 1):
            raw, z, r = step(state, d, targets[k], c, z)
            force = command(raw, max_force)
            if keep:
                for i in range(4):
                    traj[k, i] = state[i]
                traj[k, 4] = raw
                traj[k, 5] = force
                for i in range(n_rec):
                    rec[k, i] = r[i]
            max_th = max(max_th, abs(state[2]))
            max_f = max(max_f, abs(force))
            if k < n:
                state = advance(state, force, f_d[k], dt, pc)
                if raw - raw != 0.0:  # the law restarts on the next sample, with dt = 0
                    z = start(state, targets[k + 1], c)
                    d = 0.0
                else:
                    d = dt_law
        return state, z, r, max_th, max_f, raw

    run_j = njit(error_model="numpy")(track)

    def batch(c, targets, state, n, dt, dt_law, max_force, pcs, final, rec):
        f_d = np.zeros(max(n, 1))
        no_traj = np.zeros((0, 6))
        no_rec = np.zeros((0, n_rec))
        for i in prange(pcs.shape[0]):
            pc = (pcs[i, 0], pcs[i, 1], pcs[i, 2], pcs[i, 3], pcs[i, 4], pcs[i, 5], pcs[i, 6])
            out = run_j(c, targets, state, n, dt, dt_law, max_force, pc, f_d, no_traj, no_rec)
            s, _, r, max_th, max_f, _ = out
            final[i, 0], final[i, 1], final[i, 2], final[i, 3] = s
            final[i, 4], final[i, 5] = max_th, max_f
            for j in range(n_rec):
                rec[i, j] = r[j]

    found = _KERNELS[key] = (run_j, njit(parallel=True, error_model="numpy")(batch))
    return found
