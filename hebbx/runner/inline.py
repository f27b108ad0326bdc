"""The inline backend (``workers=0``): each job runs in the runner's own process, at submit
time, so a debugger stops inside it."""

from __future__ import annotations

import queue
import signal
import threading
from concurrent.futures import Executor, Future

from hebbx.runner.errors import JobTimedOut
from hebbx.runner.pool import Pool, drain
from hebbx.runner.worker import JobPayload, execute_job


class _LocalChannel:
    def __init__(self) -> None:
        self.queue: queue.Queue = queue.Queue()

    def put(self, message: dict) -> None:
        self.queue.put(message)


class InlineExecutor(Executor):
    """Runs each job at submit time in this process (``--workers 0``: pdb works).

    ``timeout_s``: a job still running after it gets JobTimedOut raised inside it, by a
    SIGALRM (ITIMER_REAL) handler; only possible in the main thread, and only between
    Python bytecodes (a long call into compiled code ends first)."""

    def __init__(self) -> None:
        self.timeout_s: float | None = None

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        future.set_running_or_notify_cancel()
        alarm = self.timeout_s is not None and threading.current_thread() is threading.main_thread()
        if alarm:
            timeout = self.timeout_s

            def expire(signum, frame):
                raise JobTimedOut(f"timed out after {timeout:g} s (timeout_s); stopped")

            previous = signal.signal(signal.SIGALRM, expire)
            signal.setitimer(signal.ITIMER_REAL, timeout)
        try:
            try:
                future.set_result(fn(*args, **kwargs))
            finally:
                if alarm:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                    signal.signal(signal.SIGALRM, previous)
        except (Exception, JobTimedOut) as exc:
            future.set_exception(exc)
        return future


class InlinePool(Pool):
    """Jobs run in this process; their messages go through a plain queue."""

    def __init__(self) -> None:
        local = _LocalChannel()
        self._inbox = local.queue
        self.channel, self.threads, self.window = local, 0, 1
        self.executor = InlineExecutor()

    def set_job_timeout(self, timeout: float | None) -> None:
        self.executor.timeout_s = timeout

    def submit(self, payload: JobPayload) -> Future:
        return self.executor.submit(execute_job, payload)

    def messages(self) -> list[dict]:
        return drain(self._inbox)

    def close(self, stop: bool) -> None:
        self.executor.shutdown()
