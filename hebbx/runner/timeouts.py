"""Job timeouts: how long a job may run (RunOptions.timeout_s, else the spec's
experiment.timeout_s), and stopping the jobs that ran past it. A local worker is killed (its
pool breaks, and hebbx.runner.blame names the timeout as the cause); a dask task cannot be
cancelled once running, so it is dropped and its worker restarted. The inline backend
enforces the timeout itself (hebbx.runner.inline)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from concurrent.futures import Future

from hebbx.runner.pool import Pool
from hebbx.spec import Job
from hebbx.store import JobLock


def job_timeout(timeout_s: float | None, spec_timeout_s: float | None) -> float | None:
    """The run's timeout per job: RunOptions.timeout_s, else the spec's, else none."""
    return timeout_s if timeout_s is not None else spec_timeout_s


def enforce_timeout(
    pool: Pool,
    in_flight: Mapping[Future, tuple[Job, JobLock]],
    started: Mapping[str, float],
    timed_out: dict[str, str],
    timeout: float,
    job_pid: Mapping[str, int],
    job_worker: Mapping[str, str],
    note: Callable[[str], None],
) -> None:
    """Stop each job in flight for longer than ``timeout`` (``started``: when each was
    submitted, monotonic); ``timed_out`` gets why, per job; ``job_pid``/``job_worker``:
    where each runs, from its start message."""
    now = time.monotonic()
    for fut, (job, _lock) in in_flight.items():
        if job.id in timed_out or now - started.get(job.id, now) <= timeout:
            continue
        pid = job_pid.get(job.id)
        if pool.local and pid is None:
            continue  # its start message is on the way; kill it once we know where
        timed_out[job.id] = f"timed out after {timeout:g} s (timeout_s); stopped"
        if pool.local:
            pool.kill(pid)  # the pool breaks; blame then names the timeout as the cause
        else:
            # dask cannot cancel a running task: drop it, then restart its worker (a
            # nanny starts a fresh one), which ends the task
            fut.cancel()
            if not fut.done():
                fut.set_exception(TimeoutError(timed_out[job.id]))  # type: ignore[union-attr]
            address = job_worker.get(job.id)
            problem = None if address is None else pool.restart_worker(address)
            if address is None or problem is not None:
                note(
                    f"{job.describe()}: timed out; its dask worker "
                    f"{address or '(unknown)'} could not be restarted "
                    f"({problem or 'its start message never came'}): it may go on running"
                )
