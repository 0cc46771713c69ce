"""The offline fast path: the laws' and the model's own functions, compiled with numba.

Nothing here restates an equation. :func:`jit` compiles a plain Python function of this
suite as it is -- a law's ``start`` and ``step``, :func:`crane_sim.model.rk4`,
:func:`crane_control.loop.command_force` -- after compiling, the same way, every function
of the suite it calls (``friction_rx``, ``crane_accelerations``, ...). The closed loop
(:func:`closed_loop`) is the lock-step exchange of :func:`crane_control.simulate.simulate`
reduced to what a run without a ``before_step`` hook needs, one sample at a time, with the
loop's rules applied by the loop's own function: the first sample starts the move with
dt = 0, a non-finite output sends 0 N and restarts the law on the next sample, every force
goes through ``command_force``. Every kernel (the single run, the batch, the design tools'
metrics) runs that one step; a batch is the single-run kernel called per run from a few
Python threads (:func:`in_parallel`), so nothing else is compiled for it.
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
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np
from numba import config, njit

from crane_control.loop import command_force
from crane_sim.model import rk4

_OURS = ("crane_sim", "crane_control")
_JITTED: dict[Callable, Callable] = {}
_KERNELS: dict[tuple, object] = {}
njit_kernel = njit(error_model="numpy", nogil=True)
"""How every function here is compiled: no zero check per division (module docstring),
and the GIL released, so that :func:`in_parallel` runs kernels side by side."""
_inline = njit(error_model="numpy", inline="always")
"""The closed loop's steps: inlined into each kernel (numba IR), so they add no compiled
function of their own per law; it compiles faster than calling them (docs/performance.md)."""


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
    done = _JITTED[fn] = njit_kernel(clone)
    return done


class ClosedLoop(NamedTuple):
    """The lock-step closed loop of one law class, one sample at a time, compiled; every
    kernel of the suite (:func:`tracking_kernels`, the design tools' metrics kernel) runs
    these, so each rule of the loop is written once.

    - ``begin(c, state, target) -> (z, d)``: the law starts at ``state`` (the first sample,
      and every restart) and its next update sees d = 0 s.
    - ``output(c, state, d, target, z, max_force) -> (raw, force, z, record)``: the law's
      update and the force sent for it (``command_force``).
    - ``next_sample(c, state, raw, force, z, target, f_d, dt, dt_law, pc) -> (state, z, d)``:
      the plant over one step of ``dt`` with ``force`` and the payload force ``f_d``, and
      the law for the next sample (``target``): a non-finite ``raw`` restarts it (``begin``),
      else its next update sees ``dt_law``.
    """

    begin: Callable
    output: Callable
    next_sample: Callable
    n_rec: int  # fields of the law's record


def closed_loop(law_type: type) -> ClosedLoop:
    """:class:`ClosedLoop` compiled for a law class (its ``start`` and ``step``)."""
    key = (law_type.start, law_type.step, "loop")
    found = _KERNELS.get(key)
    if found is not None:
        return found
    start, step = jit(law_type.start), jit(law_type.step)
    advance, command = jit(rk4), jit(command_force)

    @_inline
    def begin(c, state, target):
        return start(state, target, c), 0.0

    @_inline
    def output(c, state, d, target, z, max_force):
        raw, z, r = step(state, d, target, c, z)
        return raw, command(raw, max_force), z, r

    @_inline
    def next_sample(c, state, raw, force, z, target, f_d, dt, dt_law, pc):
        state = advance(state, force, f_d, dt, pc)
        if raw - raw != 0.0:  # not finite: the law restarts on the next sample
            z, d = begin(c, state, target)
            return state, z, d
        return state, z, dt_law

    found = _KERNELS[key] = ClosedLoop(begin, output, next_sample, len(law_type.Record._fields))
    return found


def plant_row(pcs: np.ndarray, i: int) -> tuple[float, ...]:
    """Row ``i`` of an array of :func:`~crane_sim.model.plant_constants` as the tuple of
    floats the kernels take."""
    return tuple(pcs[i].tolist())


def in_parallel(count: int, run: Callable[[int], None]) -> None:
    """``run(i)`` for every i in 0..count - 1, spread over numba's threads: the kernels
    release the GIL, so Python threads run them side by side (no ``prange`` kernel to
    compile per law). The first error is raised."""
    rows = iter(range(count))  # shared: a thread takes the next run when it is done

    def work() -> None:
        for i in rows:
            run(i)

    workers = min(count, config.NUMBA_NUM_THREADS)
    if workers <= 1:
        work()
        return
    with ThreadPoolExecutor(workers) as pool:
        for done in [pool.submit(work) for _ in range(workers)]:
            done.result()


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

    Both run with one target throughout (the step reference): they are
    :func:`tracking_kernels`' two with that target at every sample.
    """
    track, batch_track = tracking_kernels(law_type)

    def run(c, target, state, n, dt, dt_law, max_force, pc, f_d, traj, rec):
        targets = np.full(n + 1, float(target))
        return track(c, targets, state, n, dt, dt_law, max_force, pc, f_d, traj, rec)

    def batch(c, target, state, n, dt, dt_law, max_force, pcs, final, rec):
        targets = np.full(n + 1, float(target))
        batch_track(c, targets, state, n, dt, dt_law, max_force, pcs, final, rec)

    return run, batch


def tracking_kernels(law_type: type) -> tuple[Callable, Callable]:
    """``(track, batch_track)``: :func:`kernels`' ``run`` and ``batch`` with ``targets``,
    p_d at samples 0..n (:func:`crane_control.reference.samples`), in place of ``target``.
    """
    key = (law_type.start, law_type.step, "track")
    found = _KERNELS.get(key)
    if found is not None:
        return found
    begin, output, next_sample, n_rec = closed_loop(law_type)

    @njit_kernel
    def run(c, targets, state, n, dt, dt_law, max_force, pc, f_d, traj, rec):
        keep = traj.shape[0] > n
        z, d = begin(c, state, targets[0])
        max_th = max_f = 0.0
        for k in range(n + 1):
            raw, force, z, r = output(c, state, d, targets[k], z, max_force)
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
                state, z, d = next_sample(
                    c, state, raw, force, z, targets[k + 1], f_d[k], dt, dt_law, pc
                )
        return state, z, r, max_th, max_f, raw

    def track(c, targets, state, n, dt, dt_law, max_force, pc, f_d, traj, rec):
        # one argument type per parameter, so numba compiles one signature per law
        state, pc = tuple(float(v) for v in state), tuple(float(v) for v in pc)
        return run(c, targets, state, int(n), float(dt), float(dt_law), float(max_force),
                   pc, f_d, traj, rec)  # fmt: skip

    def batch_track(c, targets, state, n, dt, dt_law, max_force, pcs, final, rec):
        f_d = np.zeros(max(n, 1))
        no_traj, no_rec = np.zeros((0, 6)), np.zeros((0, n_rec))

        def one(i: int) -> None:
            pc = plant_row(pcs, i)
            out = track(c, targets, state, n, dt, dt_law, max_force, pc, f_d, no_traj, no_rec)
            s, _, r, max_th, max_f, _ = out
            final[i, :4] = s
            final[i, 4], final[i, 5] = max_th, max_f
            rec[i] = r

        in_parallel(pcs.shape[0], one)

    track.kernel = run  # the compiled function (its signatures), for inspection
    found = _KERNELS[key] = (track, batch_track)
    return found
