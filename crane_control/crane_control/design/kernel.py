"""The metrics of many closed-loop runs at once, compiled from the law's own functions.

:func:`crane_control.batch.simulate_batch` gives the final state of each run; the design
tools need every metric of :mod:`crane_control.metrics` per run, and runs with a payload
force (the disturbed cases). :func:`metrics_kernel` is that loop: the same closed loop as
:func:`crane_control.compiled.kernels`, run by the same compiled steps
(:func:`crane_control.compiled.closed_loop`: the law's ``start``/``step``, the loop's
``command_force`` and restart rule, the model's ``rk4``), with the metrics accumulated
sample by sample by the definitions of :mod:`crane_control.metrics` instead of a stored
trajectory. ``test/test_design_kernel.py`` holds every column equal to
:func:`~crane_control.metrics.metrics_of_trajectory` of the plain ``simulate`` (1e-9).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from crane_control.compiled import closed_loop, in_parallel, njit_kernel, plant_row
from crane_control.metrics import METRIC_KEYS

COLUMNS: tuple[str, ...] = (*METRIC_KEYS, "peak_raw_force_n", "diverged")
"""The columns of a metrics row: the metrics (NaN where undefined), the largest finite law
output |F_raw| before saturation [N], and 1.0 when the state left the finite numbers."""

_KERNELS: dict[tuple[Callable, Callable], Callable] = {}


def metrics_kernel(law_type: type) -> Callable:
    """``batch(c, target, state, n, dt, dt_law, max_force, pcs, f_d, fd_idx, band, v_stop,
    out)`` compiled for a law class: run i simulates the plant constants ``pcs[i]`` with
    the payload force row ``f_d[fd_idx[i]]`` (one value per step) for samples 0..n from
    ``state`` and writes its :data:`COLUMNS` into ``out[i]``; runs are spread over the
    cores. ``band`` is the settling band [m] and ``v_stop`` the stop speed [m/s]
    (:mod:`crane_control.metrics`)."""
    key = (law_type.start, law_type.step)
    found = _KERNELS.get(key)
    if found is not None:
        return found
    begin, output, next_sample, _ = closed_loop(law_type)
    nan = np.nan

    @njit_kernel
    def one(c, target, state, n, dt, dt_law, max_force, pc, f_d, band, v_stop, out):
        x0 = state[0]
        direction = 0.0 if target == x0 else (1.0 if target > x0 else -1.0)
        z, d = begin(c, state, target)
        last_out = -1  # last sample outside the settling band
        last_moving = -1  # last sample with |x_dot| > v_stop
        over = 0.0 if direction != 0.0 else -1.0
        max_th = max_f = max_raw = effort = res = 0.0
        finite = True
        for k in range(n + 1):
            raw, force, z, _ = output(c, state, d, target, z, max_force)
            e = state[0] - target
            if not (abs(e) <= band):
                last_out = k
            over = max(over, e * direction) if direction != 0.0 else max(over, abs(e))
            a_th = abs(state[2])
            max_th = max(max_th, a_th)
            if not (abs(state[1]) <= v_stop):
                last_moving = k
                res = 0.0
            else:
                res = max(res, a_th)
            max_f = max(max_f, abs(force))
            if raw - raw == 0.0:
                max_raw = max(max_raw, abs(raw))
            for i in range(4):
                if state[i] - state[i] != 0.0:
                    finite = False
            if not finite:
                break
            if k < n:
                effort += force * force * dt
                state, z, d = next_sample(c, state, raw, force, z, target, f_d[k], dt, dt_law, pc)
        if not finite:
            for i in range(out.shape[0]):
                out[i] = nan
            out[7] = max_raw
            out[8] = 1.0
            return
        out[0] = nan if last_out == n else (last_out + 1) * dt
        out[1] = over
        out[2] = state[0] - target
        out[3] = max_th * (180.0 / np.pi)
        out[4] = nan if last_moving == n else res * (180.0 / np.pi)
        out[5] = max_f
        out[6] = effort
        out[7] = max_raw
        out[8] = 0.0

    def batch(c, target, state, n, dt, dt_law, max_force, pcs, f_d, fd_idx, band, v_stop, out):
        state = tuple(float(v) for v in state)
        args = (float(target), state, int(n), float(dt), float(dt_law), float(max_force))
        band, v_stop = float(band), float(v_stop)

        def run(i: int) -> None:
            one(c, *args, plant_row(pcs, i), f_d[fd_idx[i]], band, v_stop, out[i])

        in_parallel(pcs.shape[0], run)

    found = _KERNELS[key] = batch
    return found
