"""Run a Plan's jobs through a `concurrent.futures.Executor` and store what they return.

Backends: local worker processes (the default; "spawn" start method, so numba threads and
forked state never leak into workers), a dask.distributed cluster (``client.get_executor``),
or the calling process (``workers=0``, for debugging). The parent alone holds the store: it
takes each job's lock, submits the job, and commits its tables and metadata when it comes
back; workers only compute. So the store needs no shared filesystem on a cluster, a SIGKILL
of the runner loses only the jobs in flight (their locks die with it, their checkpoints stay),
and two runners on one store never run the same job.

Threads: each worker runs numba with ``cores // workers`` threads (``threads_per_worker``
overrides), set before the task imports numba (NUMBA_NUM_THREADS) or with
``numba.set_num_threads``; the simulator's results do not depend on it. BLAS (OpenBLAS under
numpy and scipy) runs single-threaded inside every job, on every backend: a multi-threaded
BLAS sums in another order, which changes CMA-ES eigendecompositions in the last bits, and a
run's numbers would then depend on how many workers shared the machine.
"""

from __future__ import annotations

import contextlib
import copy
import errno
import functools
import importlib.metadata
import json
import multiprocessing
import os
import platform
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
import uuid
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from concurrent.futures.process import BrokenProcessPool, ProcessPoolExecutor
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa

import hebbx
from hebbx.progress import ProgressSink
from hebbx.spec import Job, Plan, import_plugins
from hebbx.store import SCHEMA_VERSION, JobLock, Store

BLAS_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
Backend = Literal["process", "dask"]


class TaskUnavailable(RuntimeError):
    """The spec's task kind cannot be loaded in this process."""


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


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


# ----------------------------------------------------------------------------- worker side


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


@dataclass(frozen=True)
class DaskChannel:
    """Worker -> client messages on a dask cluster, as worker events on one topic."""

    topic: str

    def put(self, message: dict) -> None:
        from distributed import get_worker

        worker = get_worker()
        # the worker's address: a timed-out job's worker is restarted by it
        worker.log_event(self.topic, dict(message, worker=worker.address))


class _LocalChannel:
    def __init__(self) -> None:
        self.queue: queue.Queue = queue.Queue()

    def put(self, message: dict) -> None:
        self.queue.put(message)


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
    # _Pool.submit), so a Ctrl-C during its start-up is still pending: ignore, then unblock.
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
        return JobOutcome(job, "ok", tables, None, start, time.time(), host, pid)
    except Exception:
        return JobOutcome(job, "failed", {}, traceback.format_exc(), start, time.time(), host, pid)
    finally:
        restore_blas()


# ----------------------------------------------------------------------------- executors


class JobTimedOut(BaseException):
    """Raised inside an inline job (``--workers 0``) when its timeout passes. A
    BaseException, so that a task's own ``except Exception`` does not swallow it."""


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


class PoolUnavailable(RuntimeError):
    """The backend could not be started (e.g. the dask scheduler is unreachable)."""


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


DASK_MISSING = "--backend dask: dask.distributed is not installed (pip install 'hebbx[dist]')"


def dask_installed() -> bool:
    """Whether the dask backend can start here (its extra is installed)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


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


class _Pool:
    """An executor plus its message channel, for one backend."""

    def __init__(
        self, backend: str, workers: int, threads: int, scheduler: str | None, jobs: int
    ) -> None:
        self.backend, self.scheduler = backend, scheduler
        self.client: Any = None
        self.cluster: Any = None
        self.channel: Any = None
        self._inbox: queue.Queue = queue.Queue()
        self._mp_queue: Any = None
        self._procs: dict[int, Any] = {}  # pid -> multiprocessing.Process, every one started
        self.local = False  # a process pool: workers can be killed and their exits read
        if backend == "dask":
            self._start_dask(workers)
        elif workers == 0:
            local = _LocalChannel()
            self._inbox = local.queue
            self.channel, self.threads, self.window = local, 0, 1
            self.executor: Executor = InlineExecutor()
        else:
            self.local = True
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

    def _start_dask(self, workers: int) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise PoolUnavailable(DASK_MISSING) from None

        try:
            if self.scheduler:
                # the connect timeout is dask's (distributed.comm.timeouts.connect)
                self.client = Client(self.scheduler)
            else:
                self.cluster = LocalCluster(
                    n_workers=workers or cores(),
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                )
                self.client = Client(self.cluster)
        except (OSError, TimeoutError, ValueError) as exc:
            where = self.scheduler or "a local dask cluster"
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise PoolUnavailable(f"--scheduler: cannot reach {where} ({first})") from None
        topic = f"hebbx-progress-{uuid.uuid4().hex}"
        self.client.subscribe_topic(topic, lambda event: self._inbox.put(event[1]))
        self.channel = DaskChannel(topic)
        self.threads = 1
        self.window = max(1, sum(self.client.nthreads().values()))
        self.executor = self.client.get_executor(pure=False)

    def submit(self, payload: JobPayload) -> Future:
        if not self.local:
            return self.executor.submit(execute_job, payload)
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
        out = []
        for source in (self._mp_queue, self._inbox):
            while source is not None:
                try:
                    out.append(source.get_nowait())
                except (queue.Empty, OSError, EOFError, ValueError):
                    break
        return out

    def exit_codes(self) -> dict[int, int | None]:
        """pid -> exit code of every worker of this pool (None: still running)."""
        return {pid: p.exitcode for pid, p in self._procs.items()}

    def restart_worker(self, address: str) -> str | None:
        """Restart one dask worker (through its nanny), ending the task running there; a
        problem in words, or None."""
        try:
            status = self.client.restart_workers([address], timeout=60, raise_for_error=False)
        except Exception as exc:  # noqa: BLE001 (any dask failure is only reported)
            return f"{type(exc).__name__}: {exc}"
        result = status.get(address) if isinstance(status, dict) else None
        return None if result == "OK" else f"restart: {result}"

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
        """After the pool broke: wait (bounded) for its workers to end, so exit codes hold."""
        if self.local:
            self._shutdown()

    def restart(self) -> None:
        """After a worker died, the process pool is broken for good; start a fresh one."""
        if self.local:
            self.close(stop=True)
            self._start_processes()

    def close(self, stop: bool) -> None:
        if self.local:
            if stop:
                self._kill_all()  # workers exit now; their jobs stay pending
            self._shutdown()
        elif self.client is not None:
            self.executor.shutdown(wait=not stop)
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        else:
            self.executor.shutdown()


# ----------------------------------------------------------------------------- parent side


@dataclass
class RunOptions:
    workers: int | None = None  # None: one per core; 0: run in this process
    backend: Backend = "process"
    scheduler: str | None = None  # dask scheduler address; None: a LocalCluster
    fail_fast: bool = False
    restart: bool = False  # discard the checkpoints of the jobs that run
    threads_per_worker: int | None = None
    poll_s: float = 0.1
    timeout_s: float | None = None  # per job; None: the spec's experiment.timeout_s, if any
    lock_stale_s: float = 120.0  # take over a job lock whose holder gave no sign this long
    verify: bool = False  # read every page of every stored table before deciding what runs
    # Compact the stored jobs' per-job files into parts (Store.compact) whenever this many
    # are loose, during the run and at its end; 0: never (`hebbx compact` then does it).
    compact_every: int = 1000
    # Run only the jobs with these labels: ((axis, (label, ...)), ...); every job of the plan
    # is still planned (plan.json, tables' partial notes), the others just wait.
    only: tuple[tuple[str, tuple[str, ...]], ...] = ()


class StoreUnwritable(RuntimeError):
    """The store cannot be written (read-only, disk full, no permission): the run stops."""


WRITE_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EFBIG}
)
MAX_LOSSES = 3  # a job lost this often with a pool broken by others fails anyway
MAX_RESTARTS = 10  # pools broken within a minute before the runner gives up
HEARTBEAT_S = 1.0  # how often a runner touches the locks it holds (see Store.try_lock)


class _Heartbeat:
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


@dataclass
class RunSummary:
    experiment: str
    profile: str
    total: int
    already: int = 0  # stored before this run
    completed: int = 0  # run and stored now
    failed: int = 0
    elsewhere: int = 0  # finished meanwhile by another runner on the same store
    left: int = 0  # still pending (interrupted, fail-fast)
    interrupted: bool = False
    failures: list[tuple[str, str]] = field(default_factory=list)  # (job, last error line)

    @property
    def ok(self) -> bool:
        return self.failed == 0 and self.left == 0 and not self.interrupted


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


@functools.cache
def git_commit() -> str | None:
    """The commit of the hebbx code this process runs: HEAD when first asked, so a `hebbx
    run` of several specs records one commit even when commits land while it runs (its code
    was loaded at the start); "+dirty" when the package's own files differ from it (a
    changed store under results/ or README does not count)."""
    where = Path(hebbx.__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10
        )
        if head.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
            cwd=where,
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def provenance() -> dict[str, Any]:
    """What made the records: versions, commit, host. Computed once per run."""
    return {
        "hebbx_version": hebbx.__version__,
        "git_commit": git_commit(),
        "python_version": platform.python_version(),
        "numpy_version": np.__version__,
        "cma_version": _version("cma"),
        "pettingzoo_version": _version("pettingzoo"),
        "torch_version": _version("torch"),
        "pyarrow_version": pa.__version__,
        "host": socket.gethostname(),
        "runner_pid": os.getpid(),
        "schema_version": SCHEMA_VERSION,
    }


def _stamp(t: float) -> datetime:
    return datetime.fromtimestamp(t, tz=UTC)


def _where(exc: OSError, default: Path) -> Path:
    """The file an OSError names, or its folder when it is an atomic write's temp file."""
    if not exc.filename:
        return default
    path = Path(exc.filename)
    return path.parent if path.name.startswith(".") else path


def _last_line(text: str | None) -> str:
    lines = [ln for ln in (text or "").strip().splitlines() if ln.strip()]
    return lines[-1].strip() if lines else "unknown error"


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


class _Run:
    def __init__(
        self, plan: Plan, store: Store, options: RunOptions, progress: ProgressSink
    ) -> None:
        self.plan, self.store, self.options, self.progress = plan, store, options, progress
        self.exp, self.profile = plan.spec.name, plan.profile
        self.summary = RunSummary(self.exp, self.profile, len(plan.jobs))
        self.base = provenance()
        self.base["backend"] = options.backend if options.workers != 0 else "inline"
        self.attempts: dict[str, int] = {}
        self.job_pid: dict[str, int] = {}  # job id -> the local worker process running it
        self.job_worker: dict[str, str] = {}  # job id -> the dask worker running it
        self.restarts: list[float] = []  # when the process pool was last rebuilt
        self.names = _Names(plan)
        self.since_compact = 0  # jobs stored since the last compaction

    def meta(self, job: Job, outcome: JobOutcome) -> dict[str, Any]:
        spec = self.plan.spec
        return dict(
            self.base,
            experiment=self.exp,
            profile=self.profile,
            kind=job.kind,
            attempt=self.attempts.get(job.id, 0) + 1,
            index=job.index,
            position=list(job.position),
            point=json.dumps(job.labels),
            config=json.dumps(job.config, sort_keys=True),
            sources=json.dumps(job.sources),
            seed_entropy=str(job.entropy),
            spawn_key=list(job.spawn_key),
            spec_name=spec.path.name,
            spec_path=str(spec.path),
            spec_hash=spec.spec_hash,
            worker_host=outcome.host,
            worker_pid=outcome.pid,
            start=_stamp(outcome.start),
            end=_stamp(outcome.end),
            wall_s=outcome.end - outcome.start,
            error=outcome.error,
        )

    def payload(self, job: Job, pool: _Pool) -> JobPayload:
        ckpt = self.store.checkpoint_dir(self.exp, self.profile, job.id)
        if self.options.restart:
            self.store.clear_checkpoint(self.exp, self.profile, job.id)
        return JobPayload(
            job.id,
            job.kind,
            job.config,
            job.entropy,
            job.spawn_key,
            str(ckpt.resolve()),
            self.plan.spec.plugins,
            pool.threads,
            pool.channel,
            job.sources,
        )

    def record(self, job: Job, outcome: JobOutcome) -> bool:
        meta = self.meta(job, outcome)
        if outcome.status == "ok":
            try:
                self.store.commit(self.exp, self.profile, job.id, outcome.tables, meta, job.labels)
            except OSError as exc:
                if exc.errno in WRITE_ERRNOS:  # the store's fault, not the job's: stop
                    raise StoreUnwritable(
                        f"{_where(exc, self.store.root)}: cannot write ({exc.strerror})"
                    ) from None
                outcome.status, outcome.error = "failed", traceback.format_exc()
                meta = self.meta(job, outcome)
            except Exception:
                outcome.status, outcome.error = "failed", traceback.format_exc()
                meta = self.meta(job, outcome)
            else:
                self.store.clear_checkpoint(self.exp, self.profile, job.id)
                self.summary.completed += 1
                self.since_compact += 1
                self.progress.finished(job.id, job.describe(), "ok", meta["wall_s"])
                return True
        self._writing(
            lambda: self.store.record_failure(self.exp, self.profile, job.id, meta), self.store.root
        )
        self.summary.failed += 1
        self.summary.failures.append((job.describe(), _last_line(outcome.error)))
        self.progress.finished(
            job.id, job.describe(), "failed", meta["wall_s"], _last_line(outcome.error)
        )
        return False

    def run(self) -> RunSummary:
        resolve_task_in_parent(self.plan)
        exp, prof = self.exp, self.profile
        # Read before writing anything: a complete store (even a read-only one) needs no
        # write, and a backend that cannot start must leave the store as it was. Damaged
        # jobs count as not done: the runner is the repair (below, they are set aside).
        done = self.store.completed(
            exp, prof, deep=self.options.verify, columns=(), skip_damaged=True
        )
        jobs, ids = self.plan.jobs, self.plan.ids
        chosen = self._chosen()
        pending = [jobs[i] for i in chosen if ids[i] not in done]
        if not pending:
            self.summary.already = len(chosen)
            self.progress.begin(f"{exp}[{prof}]", len(chosen), self.summary.already, 0)
            self._write_plan_if_changed()
            for problem in dict.fromkeys(self.store.problems):
                self.progress.note(f"warning: {problem}")
            self.progress.end()
            return self.summary
        opts = self.options
        workers = cores() if opts.workers is None else opts.workers
        pool = _Pool(
            opts.backend, workers, opts.threads_per_worker or 0, opts.scheduler, len(pending)
        )
        try:
            self._writing(
                lambda: self.store.write_plan(exp, prof, self.plan.manifest(), self.plan.digest()),
                self.store.exp_dir(exp, prof),
            )
            self._refresh_index()  # first: the checks below then read one cache
            done = self.store.completed(
                exp, prof, quarantine=True, deep=self.options.verify, columns=()
            )
        except BaseException:
            pool.close(stop=True)
            raise
        attempts = self.store.records(exp, prof, ["attempt"], skip_damaged=True).column("attempt")
        self.attempts = {j: a or 0 for j, a in attempts.items()}
        todo = deque(jobs[i] for i in chosen if ids[i] not in done)
        self.summary.already = len(chosen) - len(todo)
        self.progress.begin(f"{exp}[{prof}]", len(chosen), self.summary.already, len(todo))
        for problem in dict.fromkeys(self.store.problems):
            self.progress.note(f"warning: {problem}")
        if not todo:
            pool.close(stop=False)
            self.progress.end()
            return self.summary
        return self._loop(pool, todo)

    def _chosen(self) -> list[int]:
        """Indices of the plan's jobs this run may run: all, or those with the labels of
        RunOptions.only (checked against the axes by hebbx.experiments.check_only)."""
        n = len(self.plan.ids)
        if not self.options.only:
            return list(range(n))
        names = [a.name for a in self.plan.axes]
        allowed = []
        for name, labels in self.options.only:
            k = names.index(name)
            allowed.append((k, {self.plan.axes[k].labels.index(label) for label in labels}))
        jobs = self.plan.jobs
        return [i for i in range(n) if all(jobs[i].position[k] in ok for k, ok in allowed)]

    def _loop(self, pool: _Pool, todo: deque[Job]) -> RunSummary:
        opts = self.options
        timeout = opts.timeout_s if opts.timeout_s is not None else self.plan.spec.timeout_s
        if isinstance(pool.executor, InlineExecutor):
            pool.executor.timeout_s = timeout
        in_flight: dict[Future, tuple[Job, JobLock]] = {}
        waiting: list[Job] = []  # locked by another runner
        noted: set[str] = set()
        started: dict[str, float] = {}  # job id -> monotonic time it was submitted
        timed_out: dict[str, str] = {}  # job id -> why it was stopped
        losses: dict[str, int] = {}  # job id -> times its worker died of another's fault
        heartbeat = _Heartbeat()
        stopping = submit_broken = False
        try:
            last_retry = 0.0
            while (todo or in_flight or waiting) and not stopping:
                if waiting and not todo and time.monotonic() - last_retry > 0.5:
                    todo.extend(waiting)
                    waiting.clear()
                    last_retry = time.monotonic()
                while todo and len(in_flight) < pool.window:
                    job = todo.popleft()
                    lock = self.store.try_lock(
                        self.exp, self.profile, job.id, stale_s=opts.lock_stale_s
                    )
                    if lock is None:
                        if job.id not in noted:
                            noted.add(job.id)
                            self.progress.note(
                                f"{job.describe()}: held by another runner; waiting for it"
                            )
                        waiting.append(job)
                        continue
                    if lock.took_over:
                        self.progress.note(
                            f"{job.describe()}: its lock was held by "
                            f"{lock.took_over}; taking it over"
                        )
                    if self.store.is_completed(self.exp, self.profile, job.id):
                        lock.release()  # another runner finished it meanwhile
                        self.summary.elsewhere += 1
                        self.progress.finished(job.id, job.describe(), "skipped", None)
                        continue
                    self.progress.submitted(job.id, job.describe())
                    heartbeat.add(lock)
                    try:
                        fut = pool.submit(self.payload(job, pool))
                    except BaseException as exc:
                        heartbeat.remove(lock)
                        lock.release()
                        todo.appendleft(job)
                        if not isinstance(exc, BrokenProcessPool):
                            raise
                        submit_broken = True  # a worker died since the last look
                        break
                    in_flight[fut] = (job, lock)
                    started[job.id] = time.monotonic()
                if submit_broken and not in_flight:
                    submit_broken = False
                    pool.settle()
                    self._restart(pool)
                    continue
                if not in_flight:
                    if waiting:
                        time.sleep(opts.poll_s)
                    continue
                finished, _ = wait(
                    list(in_flight), timeout=opts.poll_s, return_when=FIRST_COMPLETED
                )
                self.forward(pool)
                if timeout is not None:
                    self._enforce_timeout(pool, in_flight, started, timed_out, timeout)
                broken: list[tuple[Job, JobLock]] = []
                for fut in finished:
                    job, lock = in_flight.pop(fut)
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool:
                        broken.append((job, lock))
                        continue
                    except BaseException as exc:  # a dask worker died, or the job was cancelled
                        if isinstance(exc, KeyboardInterrupt):
                            raise
                        cause = (
                            timed_out.get(job.id)
                            or (str(exc) if isinstance(exc, JobTimedOut) else None)
                            or (
                                f"worker lost ({type(exc).__name__}: {exc}); killed by a signal "
                                "or out of memory?"
                            )
                        )
                        now = time.time()
                        outcome = JobOutcome(job.id, "failed", {}, cause, now, now, "", -1)
                    try:
                        if not self.record(job, outcome) and opts.fail_fast:
                            stopping = True
                    finally:
                        heartbeat.remove(lock)
                        lock.release()
                if opts.compact_every and self.since_compact >= opts.compact_every:
                    self._compact()
                if broken or submit_broken:
                    # Every job still in this pool is lost with it: find whose worker died.
                    submit_broken = False
                    broken += in_flight.values()
                    in_flight.clear()
                    pool.settle()
                    self.forward(pool)
                    if MAIN_REIMPORTED in pool.exit_codes().values():
                        for _job, lock in broken:  # nothing ran: no job failed
                            heartbeat.remove(lock)
                            lock.release()
                        raise PoolUnavailable(MAIN_REIMPORT_HINT)
                    for job, outcome in self._blame(pool, broken, timed_out, losses):
                        lock = next(lk for j, lk in broken if j is job)
                        try:
                            if outcome is None:
                                todo.appendleft(job)  # innocent: it runs again
                            elif not self.record(job, outcome) and opts.fail_fast:
                                stopping = True
                        finally:
                            heartbeat.remove(lock)
                            lock.release()
                    self.job_pid.clear()
                    if not stopping and (todo or waiting):
                        self._restart(pool)
        except KeyboardInterrupt:
            stopping = True
            self.summary.interrupted = True
            self.progress.note("interrupted: stopping workers; rerun to resume")
        finally:
            left = len(todo) + len(in_flight) + len(waiting)
            self.summary.left = left
            try:
                pool.close(stop=bool(in_flight) or stopping)
            finally:
                heartbeat.stop()
                for _job, lock in in_flight.values():
                    lock.release()
                self._refresh_index()
                if opts.compact_every and not self.summary.interrupted:
                    self._compact()
                self.progress.end()
        return self.summary

    def _restart(self, pool: _Pool) -> None:
        now = time.monotonic()
        self.restarts = [t for t in self.restarts if now - t < 60] + [now]
        if len(self.restarts) > MAX_RESTARTS:  # e.g. workers that die while starting up
            codes = sorted({describe_exit(c) for c in pool.exit_codes().values() if c is not None})
            raise PoolUnavailable(
                f"worker processes: {MAX_RESTARTS} pools broken within a "
                f"minute ({'; '.join(codes) or 'worker lost'})"
            )
        pool.restart()

    def _enforce_timeout(
        self,
        pool: _Pool,
        in_flight: dict[Future, tuple[Job, JobLock]],
        started: dict[str, float],
        timed_out: dict[str, str],
        timeout: float,
    ) -> None:
        now = time.monotonic()
        for fut, (job, _lock) in in_flight.items():
            if job.id in timed_out or now - started.get(job.id, now) <= timeout:
                continue
            pid = self.job_pid.get(job.id)
            if pool.local and pid is None:
                continue  # its start message is on the way; kill it once we know where
            timed_out[job.id] = f"timed out after {timeout:g} s (timeout_s); stopped"
            if pool.local:
                pool.kill(pid)  # the pool breaks; _blame then names the timeout as the cause
            else:
                # dask cannot cancel a running task: drop it, then restart its worker (a
                # nanny starts a fresh one), which ends the task
                fut.cancel()
                if not fut.done():
                    fut.set_exception(TimeoutError(timed_out[job.id]))  # type: ignore[union-attr]
                address = self.job_worker.get(job.id)
                problem = None if address is None else pool.restart_worker(address)
                if address is None or problem is not None:
                    self.progress.note(
                        f"{job.describe()}: timed out; its dask worker "
                        f"{address or '(unknown)'} could not be restarted "
                        f"({problem or 'its start message never came'}): it may go on running"
                    )

    def _blame(
        self,
        pool: _Pool,
        broken: list[tuple[Job, JobLock]],
        timed_out: dict[str, str],
        losses: dict[str, int],
    ) -> list[tuple[Job, JobOutcome | None]]:
        """Which lost job's worker died, and of what: (job, failed outcome) for it, (job,
        None) for the innocent ones, which the executor killed with the pool."""
        # The executor stops the surviving workers with SIGTERM; any other end is a death.
        dead = {
            pid: code
            for pid, code in pool.exit_codes().items()
            if code is not None and code != -signal.SIGTERM
        }
        out: list[tuple[Job, JobOutcome | None]] = []
        suspects = []
        now = time.time()

        def failed(job: Job, cause: str, pid: int) -> JobOutcome:
            return JobOutcome(job.id, "failed", {}, cause, now, now, "", pid)

        blamed = set()
        for job, _lock in broken:
            pid = self.job_pid.get(job.id, -1)
            if job.id in timed_out:
                out.append((job, failed(job, timed_out[job.id], pid)))
                blamed.add(pid)
            elif pid in dead:
                out.append((job, failed(job, describe_exit(dead[pid]), pid)))
                blamed.add(pid)
            else:
                suspects.append(job)
        unexplained = [pid for pid in dead if pid not in blamed]
        unknown = [j for j in suspects if j.id not in self.job_pid]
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
                            f"worker lost {losses[job.id]} times (pool "
                            "broken; killed by a signal?)",
                            -1,
                        ),
                    )
                )
            else:
                out.append((job, None))
        return out

    def _writing(self, write: Callable[[], object], where: Path) -> None:
        try:
            write()
        except OSError as exc:
            if exc.errno in WRITE_ERRNOS:
                raise StoreUnwritable(
                    f"{_where(exc, where)}: cannot write ({exc.strerror})"
                ) from None
            raise

    def _write_plan_if_changed(self) -> None:
        digest = self.plan.digest()  # the manifest is built only when it must be written
        if self.store.plan_unchanged(self.exp, self.profile, self.plan.manifest, digest):
            return
        try:
            self.store.write_plan(self.exp, self.profile, self.plan.manifest(), digest)
        except OSError as exc:  # e.g. a read-only store: every job is stored, nothing to do
            self.progress.note(f"warning: could not update plan.json: {exc.strerror}")

    def _compact(self) -> None:
        """Move the stored jobs' per-job files into parts once ``compact_every`` of them
        are loose (a failure only leaves them loose: the store stays as it was)."""
        self.since_compact = 0
        try:
            result = self.store.compact(self.exp, self.profile, min_jobs=self.options.compact_every)
        except (OSError, pa.ArrowException) as exc:
            self.progress.note(
                f"warning: compaction of {self.exp}[{self.profile}] stopped "
                f"({exc}); the jobs stay in per-job files"
            )
            return
        if result is not None and result.jobs:
            self._refresh_index()

    def _refresh_index(self) -> None:
        try:
            self.store.refresh_index(self.exp, self.profile)
        except OSError as exc:  # a cache: readers fall back to the per-job files
            self.progress.note(f"warning: could not write the metadata index: {exc}")

    def forward(self, pool: _Pool) -> None:
        for msg in pool.messages():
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


def resolve_task_in_parent(plan: Plan) -> None:
    import_plugins(plan.spec.plugins)
    resolve_task(plan.spec.kind)


def run_plan(
    plan: Plan,
    store: Store,
    options: RunOptions | None = None,
    progress: ProgressSink | None = None,
) -> RunSummary:
    """Run every job of ``plan`` not yet stored; returns counts (see RunSummary)."""
    _refuse_in_bootstrap()
    return _Run(plan, store, options or RunOptions(), progress or ProgressSink()).run()


def run_plans(
    plans: Sequence[Plan],
    store: Store,
    options: RunOptions | None = None,
    progress: ProgressSink | None = None,
) -> list[RunSummary]:
    return [run_plan(p, store, options, progress) for p in plans]
