"""Tasks: a job is a pure function (config, seed) -> record tables.

A task receives its canonical config (a JSON-able dict, profile already applied), a
SeedSequence that the runner derives from the experiment seed and the job's position in the
matrix, and a JobContext. It returns named pyarrow Tables (e.g. "generations", "trials"),
which the store writes atomically. Long tasks checkpoint into `ctx.checkpoint_dir` and resume
from it, so a killed job ends with the numbers an uninterrupted one gives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa


def _ignore(_message: object) -> None:
    return None


@dataclass
class JobContext:
    checkpoint_dir: Path | None = None  # private to the job; None: no checkpoints
    report: Callable[[dict], None] = field(default=_ignore)  # progress, e.g. {"generation": 3}
    note: Callable[[str], None] = field(default=_ignore)  # a line for the user (a warning)


Task = Callable[[dict, np.random.SeedSequence, JobContext], dict[str, pa.Table]]

TASKS: dict[str, Task] = {}


def register(kind: str) -> Callable[[Task], Task]:
    def deco(fn: Task) -> Task:
        TASKS[kind] = fn
        return fn

    return deco


def get_task(kind: str) -> Task:
    # Import the task modules lazily so `hebbx --help` stays fast.
    from hebbx.tasks import evolve_task, marl_task, retest_task  # noqa: F401

    if kind not in TASKS:
        raise ValueError(f"kind: unknown task kind {kind!r} (known: {sorted(TASKS)})")
    return TASKS[kind]
