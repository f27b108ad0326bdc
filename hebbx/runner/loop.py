"""The run loop: the pending jobs through one pool, a window of them in flight at once.
Each step is a method: take a job's lock and submit it (`_submit`), wait for some to come
back while forwarding the workers' messages and stopping the jobs past their timeout
(`_await_some`), record what came back (`_collect`), and, when the pool broke, find whose
worker died and start a fresh pool (`_recover`)."""

from __future__ import annotations

import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool

from hebbx.runner.blame import blame, describe_exit
from hebbx.runner.errors import JobTimedOut, PoolUnavailable
from hebbx.runner.heartbeat import Heartbeat, take_lock
from hebbx.runner.options import RunSummary
from hebbx.runner.pool import Pool
from hebbx.runner.processes import MAIN_REIMPORT_HINT, MAIN_REIMPORTED
from hebbx.runner.timeouts import enforce_timeout, job_timeout
from hebbx.runner.worker import JobOutcome
from hebbx.spec import Job, Plan
from hebbx.store import JobLock

MAX_RESTARTS = 10  # pools broken within a minute before the runner gives up


class _Names:
    """job id -> job.describe(), worked out when asked (a no-op run of 100 000 jobs asks
    for none)."""

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        self._jobs: dict[str, Job] | None = None

    def get(self, job_id: str, default: str) -> str:
        if self._jobs is None:
            self._jobs = {j.id: j for j in self.plan.jobs}
        job = self._jobs.get(job_id)
        return default if job is None else job.describe()


class RunLoop:
    """_Run mixin (hebbx.runner.run): the loop. It uses the run's plan, store, exp,
    profile, options, progress, summary, base, since_compact, payload, record, _compact and
    _refresh_index; its own state is set up by `_loop` and lives as long as it runs."""

    def _loop(self, pool: Pool, todo: deque[Job]) -> RunSummary:
        self.pool, self.todo = pool, todo
        self.timeout = job_timeout(self.options.timeout_s, self.plan.spec.timeout_s)
        pool.set_job_timeout(self.timeout)
        self.in_flight: dict[Future, tuple[Job, JobLock]] = {}
        self.waiting: list[Job] = []  # locked by another runner
        self.noted: set[str] = set()
        self.started: dict[str, float] = {}  # job id -> monotonic time it was submitted
        self.timed_out: dict[str, str] = {}  # job id -> why it was stopped
        self.losses: dict[str, int] = {}  # job id -> times its worker died of another's fault
        self.job_pid: dict[str, int] = {}  # job id -> the local worker process running it
        self.job_worker: dict[str, str] = {}  # job id -> the dask worker running it
        self.restarts: list[float] = []  # when the process pool was last rebuilt
        self.names = _Names(self.plan)
        self.heartbeat = Heartbeat()
        self.stopping = self.submit_broken = False
        self.last_retry = 0.0
        opts = self.options
        try:
            while (self.todo or self.in_flight or self.waiting) and not self.stopping:
                self._retry_waiting()
                self._submit()
                if self.submit_broken and not self.in_flight:
                    self.submit_broken = False
                    pool.settle()
                    self._restart()
                    continue
                if not self.in_flight:
                    if self.waiting:
                        time.sleep(opts.poll_s)
                    continue
                broken = self._collect(self._await_some())
                if opts.compact_every and self.since_compact >= opts.compact_every:
                    self._compact()
                if broken or self.submit_broken:
                    self._recover(broken)
        except KeyboardInterrupt:
            self.stopping = True
            self.summary.interrupted = True
            self.progress.note("interrupted: stopping workers; rerun to resume")
        finally:
            self._finish()
        return self.summary

    def _retry_waiting(self) -> None:
        """Jobs held by other runners go back in line, at most every half second."""
        if self.waiting and not self.todo and time.monotonic() - self.last_retry > 0.5:
            self.todo.extend(self.waiting)
            self.waiting.clear()
            self.last_retry = time.monotonic()

    def _submit(self) -> None:
        """Submit jobs until the pool's window is full: each locked first (one held by
        another runner waits, one stored meanwhile by another is skipped). A submit that
        finds the pool broken (a worker died since the last look) sets ``submit_broken``."""
        while self.todo and len(self.in_flight) < self.pool.window:
            job = self.todo.popleft()
            lock = take_lock(
                self.store,
                self.exp,
                self.profile,
                job,
                self.options.lock_stale_s,
                self.noted,
                self.progress.note,
            )
            if lock is None:
                self.waiting.append(job)
                continue
            if self.store.is_completed(self.exp, self.profile, job.id):
                lock.release()  # another runner finished it meanwhile
                self.summary.elsewhere += 1
                self.progress.finished(job.id, job.describe(), "skipped", None)
                continue
            self.progress.submitted(job.id, job.describe())
            self.heartbeat.add(lock)
            try:
                fut = self.pool.submit(self.payload(job, self.pool))
            except BaseException as exc:
                self._release(lock)
                self.todo.appendleft(job)
                if not isinstance(exc, BrokenProcessPool):
                    raise
                self.submit_broken = True  # a worker died since the last look
                return
            self.in_flight[fut] = (job, lock)
            self.started[job.id] = time.monotonic()

    def _await_some(self) -> set[Future]:
        """The jobs that came back within poll_s; meanwhile the workers' messages are
        forwarded and the jobs past their timeout stopped."""
        finished, _ = wait(
            list(self.in_flight), timeout=self.options.poll_s, return_when=FIRST_COMPLETED
        )
        self.forward()
        if self.timeout is not None:
            enforce_timeout(
                self.pool,
                self.in_flight,
                self.started,
                self.timed_out,
                self.timeout,
                self.job_pid,
                self.job_worker,
                self.progress.note,
            )
        return finished

    def _collect(self, finished: set[Future]) -> list[tuple[Job, JobLock]]:
        """Record the outcome of each finished job; returns those lost with a broken pool."""
        broken: list[tuple[Job, JobLock]] = []
        for fut in finished:
            job, lock = self.in_flight.pop(fut)
            try:
                outcome = fut.result()
            except BrokenProcessPool:
                broken.append((job, lock))
                continue
            except BaseException as exc:  # a dask worker died, or the job was cancelled
                if isinstance(exc, KeyboardInterrupt):
                    raise
                cause = (
                    self.timed_out.get(job.id)
                    or (str(exc) if isinstance(exc, JobTimedOut) else None)
                    or (
                        f"worker lost ({type(exc).__name__}: {exc}); killed by a signal "
                        "or out of memory?"
                    )
                )
                now = time.time()
                outcome = JobOutcome(job.id, "failed", {}, cause, now, now, "", -1)
            self._record(job, lock, outcome)
        return broken

    def _record(self, job: Job, lock: JobLock, outcome: JobOutcome) -> None:
        try:
            if not self.record(job, outcome) and self.options.fail_fast:
                self.stopping = True
        finally:
            self._release(lock)

    def _release(self, lock: JobLock) -> None:
        self.heartbeat.remove(lock)
        lock.release()

    def _recover(self, broken: list[tuple[Job, JobLock]]) -> None:
        """The pool broke: every job still in it is lost with it. Find whose worker died
        (that job fails; the others run again), then start a fresh pool."""
        self.submit_broken = False
        broken += self.in_flight.values()
        self.in_flight.clear()
        self.pool.settle()
        self.forward()
        if MAIN_REIMPORTED in self.pool.exit_codes().values():
            for _job, lock in broken:  # nothing ran: no job failed
                self._release(lock)
            raise PoolUnavailable(MAIN_REIMPORT_HINT)
        found = blame(self.pool.exit_codes(), self.job_pid, broken, self.timed_out, self.losses)
        for job, outcome in found:
            lock = next(lk for j, lk in broken if j is job)
            if outcome is None:
                self.todo.appendleft(job)  # innocent: it runs again
                self._release(lock)
            else:
                self._record(job, lock, outcome)
        self.job_pid.clear()
        if not self.stopping and (self.todo or self.waiting):
            self._restart()

    def _restart(self) -> None:
        now = time.monotonic()
        self.restarts = [t for t in self.restarts if now - t < 60] + [now]
        if len(self.restarts) > MAX_RESTARTS:  # e.g. workers that die while starting up
            codes = sorted(
                {describe_exit(c) for c in self.pool.exit_codes().values() if c is not None}
            )
            raise PoolUnavailable(
                f"worker processes: {MAX_RESTARTS} pools broken within a "
                f"minute ({'; '.join(codes) or 'worker lost'})"
            )
        self.pool.restart()

    def _finish(self) -> None:
        """The run's end, however it ends: the pool closed (its workers stopped if jobs are
        still in flight), the locks released, the index refreshed, the store compacted."""
        self.summary.left = len(self.todo) + len(self.in_flight) + len(self.waiting)
        try:
            self.pool.close(stop=bool(self.in_flight) or self.stopping)
        finally:
            self.heartbeat.stop()
            for _job, lock in self.in_flight.values():
                lock.release()
            self._refresh_index()
            if self.options.compact_every and not self.summary.interrupted:
                self._compact()
            self.progress.end()

    def forward(self) -> None:
        """The workers' messages to the progress sink (and where each job runs, noted)."""
        for msg in self.pool.messages():
            job = msg.get("job")
            if msg.get("event") == "start":
                if isinstance(msg.get("worker"), str):
                    self.job_worker[job] = msg["worker"]
                elif msg.get("host") == self.base["host"] and isinstance(msg.get("pid"), int):
                    self.job_pid[job] = msg["pid"]
                self.progress.started(job)
            elif msg.get("event") == "note":
                self.progress.note(f"{self.names.get(job, job)}: {msg.get('text')}")
            elif msg.get("event") == "report":
                self.progress.reported(job, msg.get("data", {}))
