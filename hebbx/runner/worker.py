"""The worker side of a run: what a job's process does with the JobPayload it is sent
(execute_job), and how a local worker process starts (_init_worker). Runs in spawned worker
processes, on dask workers and, with ``workers=0``, in the runner itself; these names are
pickled by reference, so they stay importable as hebbx.runner.<name> too."""

from __future__ import annotations

import copy
import json
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa

from hebbx.core import kernels
from hebbx.core.atomic import atomic_write_text
from hebbx.runner.errors import TaskUnavailable
from hebbx.spec import import_plugins

BLAS_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def resolve_task(kind: str) -> Callable:
    # Registered tasks (plugins, tests) first, so the real task modules are only imported
    # when a spec needs one of them.
    from hebbx.tasks import TASKS, get_task

    if kind in TASKS:
        return TASKS[kind]
    try:
        return get_task(kind)
    except Exception as exc:
        raise TaskUnavailable(f"task kind {kind!r} is not available: {exc}") from None


@dataclass(frozen=True)
class JobPayload:
    job_id: str
    kind: str
    config: dict
    entropy: int
    spawn_key: tuple[int, ...]
    checkpoint_dir: str
    plugins: tuple[str, ...]
    threads: int  # 0: leave thread settings alone
    channel: Any = None  # None: the process worker's queue
    sources: dict = field(default_factory=dict)  # the job's (JobContext.sources)


@dataclass
class JobOutcome:
    job_id: str
    status: Literal["ok", "failed"]
    tables: dict[str, pa.Table]
    error: str | None
    start: float
    end: float
    host: str
    pid: int
    kernels: str | None = None  # JSON: the CPU kernels it ran on (hebbx.core.kernels)


_worker_queue: Any = None  # set once per worker process by _init_worker


def _send(channel: Any, message: dict) -> None:
    target = channel if channel is not None else _worker_queue
    if target is None:
        return
    try:
        target.put(message)
    except Exception:  # progress is best effort: a lost message never fails a job
        pass


def _limit_threads(n: int) -> None:
    if n <= 0:
        return
    os.environ["NUMBA_NUM_THREADS"] = str(n)
    if "numba" in sys.modules:  # already imported: the variable is read too late
        import numba

        numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))


def pin_blas(n: int) -> Callable[[], None]:
    """Run BLAS with ``n`` threads from now on; returns a function restoring the old count.

    pycma's eigendecompositions differ in the last bits with the BLAS thread count, which
    changes an evolution from some generation on; pinning makes numbers independent of the
    worker count. threadpoolctl reaches the libraries already loaded (OpenBLAS, MKL, BLIS);
    the environment variables cover those loaded later."""
    from threadpoolctl import threadpool_limits

    saved_env = {var: os.environ.get(var) for var in BLAS_VARS}
    for var in BLAS_VARS:
        os.environ[var] = str(n)
    limits = threadpool_limits(limits=n, user_api="blas")

    def restore() -> None:
        limits.restore_original_limits()
        for var, value in saved_env.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value

    return restore


def _watch(parent: int) -> None:
    # Exit as soon as the runner dies (SIGKILL leaves no one to ask). Stopping a worker is
    # the parent's job: it kills the process. (A shared Event here once hung the parent for
    # good: a worker killed while its watch thread held the Event's lock never let it go.)
    while True:
        time.sleep(0.2)
        if os.getppid() != parent:
            os._exit(1)


def _init_worker(message_queue: Any, parent: int, threads: int) -> None:
    global _worker_queue
    # Ctrl-C is the parent's to handle. The worker was started with SIGINT blocked (see
    # ProcessPool.submit), so a Ctrl-C during its start-up is still pending: ignore, then unblock.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    _worker_queue = message_queue
    _limit_threads(threads)
    threading.Thread(target=_watch, args=(parent,), daemon=True).start()


def _check_tables(result: Any) -> dict[str, pa.Table]:
    if not isinstance(result, dict) or not all(
        isinstance(k, str) and isinstance(v, pa.Table) for k, v in result.items()
    ):
        raise TypeError(f"a task must return dict[str, pyarrow.Table], got {type(result)}")
    return result


class KernelMismatch(RuntimeError):
    """The job cannot run on this process's CPU kernels (hebbx.core.kernels)."""


KERNELS_FILE = "kernels.json"  # in a job's checkpoint folder: what its checkpoints ran on


def _check_kernels(checkpoints: Path) -> None:
    """Refuse a process off the pin, and a resume on other kernels than the checkpoint's
    (its numbers would change from the resumed generation on); record them for a new job."""
    problem = kernels.pin_problem()
    if problem:
        raise KernelMismatch(problem)
    path = checkpoints / KERNELS_FILE
    now = kernels.record()
    if path.is_file():
        made = json.loads(path.read_text())
        changed = kernels.same_kernels(made, now)
        if changed:
            wanted = " ".join(
                f"{var}={value!r}" if value is not None else f"-u {var}"
                for var, value in kernels.env_for(made).items()
            )
            raise KernelMismatch(
                f"its checkpoint was made on other CPU kernels ({'; '.join(changed)}): resume "
                f"it where those hold, in a process started with: env {wanted}; or remove "
                f"{checkpoints} to start the job over"
            )
    else:
        atomic_write_text(path, json.dumps(now, sort_keys=True))


def execute_job(payload: JobPayload) -> JobOutcome:
    """Run one job in whatever process the executor chose. Never raises for task errors."""
    from hebbx.tasks import JobContext

    start = time.time()
    host, pid = socket.gethostname(), os.getpid()
    job = payload.job_id
    _send(payload.channel, {"job": job, "event": "start", "host": host, "pid": pid})
    restore_blas = pin_blas(1)
    try:
        _limit_threads(payload.threads)
        import_plugins(payload.plugins)
        task = resolve_task(payload.kind)
        checkpoints = Path(payload.checkpoint_dir)
        checkpoints.mkdir(parents=True, exist_ok=True)
        _check_kernels(checkpoints)
        ctx = JobContext(
            checkpoint_dir=checkpoints,
            report=lambda data: _send(
                payload.channel, {"job": job, "event": "report", "data": dict(data)}
            ),
            note=lambda text: _send(
                payload.channel, {"job": job, "event": "note", "text": str(text)}
            ),
            sources=payload.sources,
        )
        seed = np.random.SeedSequence(payload.entropy, spawn_key=payload.spawn_key)
        tables = _check_tables(task(copy.deepcopy(payload.config), seed, ctx))
        ran_on = kernels.record_json()  # after the task: the libraries it loaded included
        return JobOutcome(job, "ok", tables, None, start, time.time(), host, pid, ran_on)
    except Exception:
        error = traceback.format_exc()
        return JobOutcome(job, "failed", {}, error, start, time.time(), host, pid)
    finally:
        restore_blas()
