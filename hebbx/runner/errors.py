"""Why a run stops or a job cannot start. Each keeps ``hebbx.runner`` as its module: that
is the name tracebacks print (and a failed job's stored error ends with), as before the
runner became a package."""


class TaskUnavailable(RuntimeError):
    """The spec's task kind cannot be loaded in this process."""

    __module__ = "hebbx.runner"


class PoolUnavailable(RuntimeError):
    """The backend could not be started (e.g. the dask scheduler is unreachable)."""

    __module__ = "hebbx.runner"


class StoreUnwritable(RuntimeError):
    """The store cannot be written (read-only, disk full, no permission): the run stops."""

    __module__ = "hebbx.runner"


class PublishRefused(RuntimeError):
    """A run would add jobs made from uncommitted code to a published store."""

    __module__ = "hebbx.runner"


class JobTimedOut(BaseException):
    """Raised inside an inline job (``--workers 0``) when its timeout passes. A
    BaseException, so that a task's own ``except Exception`` does not swallow it."""

    __module__ = "hebbx.runner"
