"""The job locks a runner holds (the locks themselves: hebbx.store.locks): each taken without
waiting (a job another runner holds waits), a stale one taken over, and all of them touched
by a heartbeat while held (see Store.try_lock: a lock not touched for ``lock_stale_s`` may
be taken over by another runner)."""

from __future__ import annotations

import threading
from collections.abc import Callable

from hebbx.spec import Job
from hebbx.store import JobLock, Store

HEARTBEAT_S = 1.0  # how often a runner touches the locks it holds (see Store.try_lock)


class Heartbeat:
    """Touches every held job lock each HEARTBEAT_S from a thread, so that a runner that is
    stopped (SIGSTOP, a frozen host) stops touching them and another may take them over."""

    def __init__(self) -> None:
        self._locks: dict[int, JobLock] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)
        self._thread.start()

    def add(self, lock: JobLock) -> None:
        self._locks[id(lock)] = lock

    def remove(self, lock: JobLock) -> None:
        self._locks.pop(id(lock), None)

    def _beat(self) -> None:
        while not self._stop.wait(HEARTBEAT_S):
            for lock in list(self._locks.values()):
                lock.touch()

    def stop(self) -> None:
        self._stop.set()


def take_lock(
    store: Store,
    experiment: str,
    profile: str,
    job: Job,
    stale_s: float,
    noted: set[str],
    note: Callable[[str], None],
) -> JobLock | None:
    """The job's lock, or None while another runner holds it (said once per job: ``noted``
    holds the jobs already said); a take-over of a stale lock is said too."""
    lock = store.try_lock(experiment, profile, job.id, stale_s=stale_s)
    if lock is None:
        if job.id not in noted:
            noted.add(job.id)
            note(f"{job.describe()}: held by another runner; waiting for it")
        return None
    if lock.took_over:
        note(f"{job.describe()}: its lock was held by {lock.took_over}; taking it over")
    return lock
