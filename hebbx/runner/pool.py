"""The one interface a run sees of its backend: a `Pool` takes jobs (``submit``), hands
back the workers' messages, and is closed. Local processes (hebbx.runner.processes), a dask
cluster (hebbx.runner.dask_backend) and the runner's own process (hebbx.runner.inline) each
implement it; hebbx.runner.backends picks one."""

from __future__ import annotations

import os
import queue
from concurrent.futures import Executor, Future
from typing import Any

from hebbx.runner.worker import JobPayload


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def drain(source: Any) -> list[dict]:
    """Every message waiting in a queue, without blocking."""
    out = []
    while source is not None:
        try:
            out.append(source.get_nowait())
        except (queue.Empty, OSError, EOFError, ValueError):
            break
    return out


class Pool:
    """An executor plus its message channel, for one backend. The defaults are those of a
    backend whose workers this process cannot see (no exit codes, nothing to kill)."""

    executor: Executor
    channel: Any = None  # what workers send their messages through (JobPayload.channel)
    threads: int = 0  # numba threads per worker (0: leave thread settings alone)
    window: int = 1  # jobs in flight at once
    local = False  # a process pool: workers can be killed and their exits read

    def submit(self, payload: JobPayload) -> Future:
        raise NotImplementedError

    def messages(self) -> list[dict]:
        raise NotImplementedError

    def close(self, stop: bool) -> None:
        """Shut the pool down; ``stop``: without waiting for the jobs in flight."""
        raise NotImplementedError

    def set_job_timeout(self, timeout: float | None) -> None:
        """A job timeout the backend enforces itself (the inline one); others are enforced
        by the run loop (hebbx.runner.timeouts)."""

    def exit_codes(self) -> dict[int, int | None]:
        """pid -> exit code of every worker of this pool (None: still running)."""
        return {}

    def kill(self, pid: int) -> None:
        """Kill a worker process of this pool (where it has them)."""

    def restart_worker(self, address: str) -> str | None:
        """Restart one worker by its address, ending the task running there; a problem in
        words, or None."""
        return f"restart: {self.__class__.__name__} cannot restart a worker"

    def settle(self) -> None:
        """After the pool broke: wait (bounded) for its workers to end, so exit codes hold."""

    def restart(self) -> None:
        """After a worker died, a pool that broke with it starts afresh."""
