"""Where the evaluations of a design study run: in this process, or on a Dask cluster.

:func:`runner` gives an object with ``map(fn, items)``: an iterator over ``fn(item)`` in
the order of ``items`` (so the same inputs give the same rows, wherever they ran) and
``close()``. ``None`` runs in-process; ``"local"`` starts a
:class:`dask.distributed.LocalCluster` on this machine; anything else is the address of a
running scheduler (``tcp://host:8786``), given to :class:`dask.distributed.Client`. The
functions and items must be picklable (plain data: :class:`~crane_control.design.runs.RunSet`).
Each worker compiles a law's kernel once, at its first task for that law.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator


class InProcess:
    """Evaluate one item after the other, here."""

    description = "in-process"

    def map(self, fn: Callable, items: Iterable) -> Iterator:
        for it in items:
            yield fn(it)

    def close(self) -> None:
        pass


class DaskRunner:
    """Evaluate on a Dask distributed cluster; results come back in the order given."""

    def __init__(self, address: str, workers: int | None = None, timeout_s: float = 30.0):
        from dask.distributed import Client, LocalCluster

        self.cluster = None
        if address == "local":
            n = workers or max(1, min(4, os.cpu_count() or 1))
            self.cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                host="127.0.0.1",
            )
            self.client = Client(self.cluster, timeout=timeout_s)
            self.description = f"Dask LocalCluster ({n} workers)"
        else:
            self.client = Client(address, timeout=timeout_s)
            self.description = f"Dask scheduler {address}"

    def map(self, fn: Callable, items: Iterable) -> Iterator:
        futures = [self.client.submit(fn, it, pure=False) for it in items]
        try:
            for f in futures:
                yield f.result()
        finally:
            for f in futures:
                f.cancel()

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def runner(scheduler: str | None, workers: int | None = None) -> InProcess | DaskRunner:
    """The runner for a ``--scheduler`` value (see the module docstring); ValueError with
    a one-line reason when the cluster cannot be reached."""
    if not scheduler:
        return InProcess()
    try:
        return DaskRunner(scheduler, workers)
    except (OSError, TimeoutError, ValueError) as e:
        raise ValueError(f"--scheduler {scheduler}: cannot connect: {e}") from None
