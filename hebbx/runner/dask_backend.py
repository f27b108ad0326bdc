"""The dask backend: jobs on a dask.distributed cluster (``client.get_executor``), a
scheduler's at an address or a LocalCluster of this machine's cores. Workers send their
messages as worker events on one topic; the runner holds the store, so the cluster needs
no shared filesystem."""

from __future__ import annotations

import queue
import uuid
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

from hebbx.runner.errors import PoolUnavailable
from hebbx.runner.pool import Pool, cores, drain
from hebbx.runner.worker import JobPayload, execute_job


@dataclass(frozen=True)
class DaskChannel:
    """Worker -> client messages on a dask cluster, as worker events on one topic."""

    topic: str

    def put(self, message: dict) -> None:
        from distributed import get_worker

        worker = get_worker()
        # the worker's address: a timed-out job's worker is restarted by it
        worker.log_event(self.topic, dict(message, worker=worker.address))


DASK_MISSING = "--backend dask: dask.distributed is not installed (pip install 'hebbx[dist]')"


def dask_installed() -> bool:
    """Whether the dask backend can start here (its extra is installed)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


class DaskPool(Pool):
    """A client of the scheduler at ``scheduler`` (None: a LocalCluster of ``workers``
    processes, one per core when 0), one thread per worker."""

    def __init__(self, workers: int, scheduler: str | None) -> None:
        self.scheduler = scheduler
        self.client: Any = None
        self.cluster: Any = None
        self._inbox: queue.Queue = queue.Queue()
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
        return self.executor.submit(execute_job, payload)

    def messages(self) -> list[dict]:
        return drain(self._inbox)

    def restart_worker(self, address: str) -> str | None:
        """Restart one dask worker (through its nanny), ending the task running there; a
        problem in words, or None."""
        try:
            status = self.client.restart_workers([address], timeout=60, raise_for_error=False)
        except Exception as exc:  # noqa: BLE001 (any dask failure is only reported)
            return f"{type(exc).__name__}: {exc}"
        result = status.get(address) if isinstance(status, dict) else None
        return None if result == "OK" else f"restart: {result}"

    def close(self, stop: bool) -> None:
        self.executor.shutdown(wait=not stop)
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
