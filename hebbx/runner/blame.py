"""After a process pool broke: which lost job's worker died, and of what. The executor
ends the surviving workers with SIGTERM, so any other end is a death; a job whose worker
died fails with its cause, the others were killed with the pool and run again (a job lost
MAX_LOSSES times fails anyway)."""

from __future__ import annotations

import signal
import time
from collections.abc import Mapping

from hebbx.runner.worker import JobOutcome
from hebbx.spec import Job
from hebbx.store import JobLock

MAX_LOSSES = 3  # a job lost this often with a pool broken by others fails anyway


def describe_exit(code: int | None) -> str:
    """Why a worker process ended, from its exit code (negative: killed by that signal)."""
    if code is None:
        return "worker lost"
    if code >= 0:
        return f"worker exited with code {code}"
    try:
        sig = signal.Signals(-code)
    except ValueError:
        return f"worker killed by signal {-code}"
    hint = {
        signal.SIGKILL: " (out of memory?)",
        signal.SIGSEGV: " (segmentation fault)",
        signal.SIGBUS: " (bus error)",
        signal.SIGABRT: " (aborted)",
    }.get(sig, "")
    return f"worker killed by {sig.name}{hint}"


def blame(
    exit_codes: Mapping[int, int | None],
    job_pid: Mapping[str, int],
    broken: list[tuple[Job, JobLock]],
    timed_out: Mapping[str, str],
    losses: dict[str, int],
) -> list[tuple[Job, JobOutcome | None]]:
    """(job, failed outcome) for each job of ``broken`` whose worker died (``exit_codes``
    of the pool's workers, ``job_pid``: which worker ran which job) or that was stopped for
    its timeout, (job, None) for the innocent ones; ``losses`` counts each job's losses."""
    # The executor stops the surviving workers with SIGTERM; any other end is a death.
    dead = {
        pid: code
        for pid, code in exit_codes.items()
        if code is not None and code != -signal.SIGTERM
    }
    out: list[tuple[Job, JobOutcome | None]] = []
    suspects = []
    now = time.time()

    def failed(job: Job, cause: str, pid: int) -> JobOutcome:
        return JobOutcome(job.id, "failed", {}, cause, now, now, "", pid)

    blamed = set()
    for job, _lock in broken:
        pid = job_pid.get(job.id, -1)
        if job.id in timed_out:
            out.append((job, failed(job, timed_out[job.id], pid)))
            blamed.add(pid)
        elif pid in dead:
            out.append((job, failed(job, describe_exit(dead[pid]), pid)))
            blamed.add(pid)
        else:
            suspects.append(job)
    unexplained = [pid for pid in dead if pid not in blamed]
    unknown = [j for j in suspects if j.id not in job_pid]
    if unexplained and len(unknown) == 1:  # died before its start message got out
        out.append(
            (
                unknown[0],
                failed(unknown[0], describe_exit(dead[unexplained[0]]), unexplained[0]),
            )
        )
        suspects.remove(unknown[0])
    for job in suspects:
        losses[job.id] = losses.get(job.id, 0) + 1
        if losses[job.id] >= MAX_LOSSES:
            out.append(
                (
                    job,
                    failed(
                        job,
                        f"worker lost {losses[job.id]} times (pool broken; killed by a signal?)",
                        -1,
                    ),
                )
            )
        else:
            out.append((job, None))
    return out
