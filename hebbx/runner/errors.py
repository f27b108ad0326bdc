"""Why a run stops or a job cannot start (re-exported by ``hebbx.runner``)."""


class TaskUnavailable(RuntimeError):
    """The spec's task kind cannot be loaded in this process."""


class PoolUnavailable(RuntimeError):
    """The backend could not be started (e.g. the dask scheduler is unreachable)."""


class StoreUnwritable(RuntimeError):
    """The store cannot be written (read-only, disk full, no permission): the run stops."""


class PublishRefused(RuntimeError):
    """A run would add jobs made from uncommitted code to a published store."""


class JobTimedOut(BaseException):
    """Raised inside an inline job (``--workers 0``) when its timeout passes. A
    BaseException, so that a task's own ``except Exception`` does not swallow it."""
