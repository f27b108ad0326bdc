"""What a run is asked to do (RunOptions) and what it did (RunSummary)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

Backend = Literal["process", "dask"]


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
    # Let a run add jobs to a published store (Store.published) from a tree whose hebbx/
    # differs from its commit; each such job's metadata says so (allow_dirty).
    allow_dirty: bool = False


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
