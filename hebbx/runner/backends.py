"""Which backend a run gets: local worker processes (the default), a dask cluster
(``backend="dask"``), or the runner's own process (``workers=0``, for debugging)."""

from __future__ import annotations

from hebbx.runner.dask_backend import DaskPool
from hebbx.runner.inline import InlinePool
from hebbx.runner.pool import Pool
from hebbx.runner.processes import ProcessPool


def open_pool(backend: str, workers: int, threads: int, scheduler: str | None, jobs: int) -> Pool:
    """The pool for ``jobs`` pending jobs: ``workers`` of them (dask: 0 is one per core;
    otherwise 0 is this process), each with ``threads`` numba threads (0: shared out)."""
    if backend == "dask":
        return DaskPool(workers, scheduler)
    if workers == 0:
        return InlinePool()
    return ProcessPool(workers, threads, jobs)
