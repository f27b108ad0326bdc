"""The local backend: worker processes of this machine, started with the "spawn" method
(so numba threads and forked state never leak into them), through a ProcessPoolExecutor.
A worker that dies breaks the whole pool; the run loop then finds whose job killed it
(hebbx.runner.blame) and starts a fresh pool (``restart``)."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
from concurrent.futures import Future
from concurrent.futures.process import ProcessPoolExecutor
from typing import Any

from hebbx.runner.errors import PoolUnavailable
from hebbx.runner.pool import Pool, cores, drain
from hebbx.runner.worker import JobPayload, _init_worker, execute_job

# A worker process that is re-running the caller's main module (the "spawn" start method
# imports it first) and meets a hebbx run there ends with this code, before touching the
# store; the runner then stops with MAIN_REIMPORT_HINT instead of restarting pools.
MAIN_REIMPORTED = 97
MAIN_REIMPORT_HINT = (
    "worker processes: each re-ran the calling script's top level, which starts hebbx.run "
    'again; put the calls under `if __name__ == "__main__":` (README, "Python API")'
)


def _refuse_in_bootstrap() -> None:
    """End a spawned worker that reached a run while importing the parent's main module
    (what multiprocessing's own check tests), quietly: the parent says why."""
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise SystemExit(MAIN_REIMPORTED)


def _unimportable_main() -> str | None:
    """The path of the caller's main module where spawned workers could not import it (a
    program read from standard input has ``__file__ == "<stdin>"``), else None: found as
    multiprocessing finds it (multiprocessing.spawn.get_preparation_data)."""
    main = sys.modules.get("__main__")
    if getattr(getattr(main, "__spec__", None), "name", None) is not None:
        return None
    path = getattr(main, "__file__", None)
    if path is None:
        return None
    where = os.path.join(multiprocessing.process.ORIGINAL_DIR or "", path)
    return None if os.path.isfile(where) else path


class ProcessPool(Pool):
    """``workers`` local processes (at most one per job), each running numba with
    ``threads`` threads (0: the cores shared out among them)."""

    local = True

    def __init__(self, workers: int, threads: int, jobs: int) -> None:
        self._mp_queue: Any = None
        self._procs: dict[int, Any] = {}  # pid -> multiprocessing.Process, every one started
        self.n = max(1, min(workers, jobs))
        self.threads = threads or max(1, cores() // self.n)
        self.window = self.n
        self._start_processes()

    def _start_processes(self) -> None:
        main = _unimportable_main()
        if main is not None:  # each worker would die re-importing it: say so instead
            raise PoolUnavailable(
                f"worker processes: they start by importing the calling program's main "
                f"module, and {main} is not a file (a program read from standard input?): "
                "save it as a script and run that, or run in this process (workers=0)"
            )
        ctx = multiprocessing.get_context("spawn")
        self._mp_queue = ctx.Queue()
        self._procs = {}
        self.executor = ProcessPoolExecutor(
            max_workers=self.n,
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(self._mp_queue, os.getpid(), self.threads),
        )

    def submit(self, payload: JobPayload) -> Future:
        # A process pool may start a worker inside submit(); it inherits this signal mask,
        # so a Ctrl-C during its start-up cannot interrupt it half-imported.
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return self.executor.submit(execute_job, payload)
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
            # ProcessPoolExecutor keeps its workers in a private dict; keep our own view so
            # their exit codes can still be read once the pool has broken.
            self._procs.update(getattr(self.executor, "_processes", None) or {})

    def messages(self) -> list[dict]:
        return drain(self._mp_queue)

    def exit_codes(self) -> dict[int, int | None]:
        """pid -> exit code of every worker of this pool (None: still running)."""
        return {pid: p.exitcode for pid, p in self._procs.items()}

    def kill(self, pid: int) -> None:
        if pid in self._procs:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)

    def _kill_all(self) -> None:
        for pid, proc in self._procs.items():
            if proc.exitcode is None:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)

    def _shutdown(self, timeout: float = 10.0) -> None:
        # shutdown() joins the executor's manager thread; run it aside with a deadline so
        # that no state of a dead worker can keep the runner from exiting.
        done = threading.Event()

        def target() -> None:
            try:
                self.executor.shutdown(wait=True, cancel_futures=True)
            finally:
                done.set()

        threading.Thread(target=target, daemon=True).start()
        if not done.wait(timeout):
            self._kill_all()
            done.wait(timeout)

    def settle(self) -> None:
        self._shutdown()

    def restart(self) -> None:
        """After a worker died, the process pool is broken for good; start a fresh one."""
        self.close(stop=True)
        self._start_processes()

    def close(self, stop: bool) -> None:
        if stop:
            self._kill_all()  # workers exit now; their jobs stay pending
        self._shutdown()
