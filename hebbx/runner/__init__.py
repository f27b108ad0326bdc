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

The package, one module per concern:

    run           one plan's run: what is stored, what runs, each job's commit (_Run)
    loop          the run loop in named steps (RunLoop, a mixin of _Run: the steps use the
                  run's store, progress and summary as the one loop method did)
    pool          the one interface a backend implements (Pool), and cores()
    processes     local worker processes (ProcessPool)
    dask_backend  a dask.distributed cluster (DaskPool)
    inline        the runner's own process, workers=0 (InlinePool)
    backends      which of them a run gets (open_pool)
    worker        what a worker does with a job (execute_job, _init_worker)
    locks         taking job locks, and their heartbeat
    timeouts      job timeouts and stopping the jobs past them
    blame         whose worker died when a pool broke
    versions      what every metadata row records of the code and the host
    options       RunOptions and RunSummary
    errors        why a run stops or a job cannot start

Every name below stays importable as ``hebbx.runner.<name>``: worker processes import the
pickled functions and payloads by module path, and older checkouts and callers name them
so.
"""

from hebbx.runner.backends import open_pool
from hebbx.runner.blame import MAX_LOSSES, describe_exit
from hebbx.runner.dask_backend import DASK_MISSING, DaskChannel, DaskPool, dask_installed
from hebbx.runner.errors import (
    JobTimedOut,
    PoolUnavailable,
    PublishRefused,
    StoreUnwritable,
    TaskUnavailable,
)
from hebbx.runner.heartbeat import HEARTBEAT_S
from hebbx.runner.inline import InlineExecutor, InlinePool
from hebbx.runner.loop import MAX_RESTARTS
from hebbx.runner.options import Backend, RunOptions, RunSummary
from hebbx.runner.pool import Pool, cores
from hebbx.runner.processes import (
    MAIN_REIMPORT_HINT,
    MAIN_REIMPORTED,
    ProcessPool,
    _refuse_in_bootstrap,
    _unimportable_main,
)
from hebbx.runner.run import WRITE_ERRNOS, resolve_task_in_parent, run_plan, run_plans
from hebbx.runner.versions import git_commit, provenance
from hebbx.runner.worker import (
    BLAS_VARS,
    JobOutcome,
    JobPayload,
    _init_worker,
    execute_job,
    pin_blas,
    resolve_task,
)

__all__ = [
    "BLAS_VARS",
    "DASK_MISSING",
    "HEARTBEAT_S",
    "MAIN_REIMPORTED",
    "MAIN_REIMPORT_HINT",
    "MAX_LOSSES",
    "MAX_RESTARTS",
    "WRITE_ERRNOS",
    "Backend",
    "DaskChannel",
    "DaskPool",
    "InlineExecutor",
    "InlinePool",
    "JobOutcome",
    "JobPayload",
    "JobTimedOut",
    "Pool",
    "PoolUnavailable",
    "ProcessPool",
    "RunOptions",
    "RunSummary",
    "PublishRefused",
    "StoreUnwritable",
    "TaskUnavailable",
    "_init_worker",
    "_refuse_in_bootstrap",
    "_unimportable_main",
    "cores",
    "dask_installed",
    "describe_exit",
    "execute_job",
    "git_commit",
    "open_pool",
    "pin_blas",
    "provenance",
    "resolve_task",
    "resolve_task_in_parent",
    "run_plan",
    "run_plans",
]
