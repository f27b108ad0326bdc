"""Tasks: a job is a pure function (config, seed) -> record tables.

A task receives its canonical config (a JSON-able dict, profile already applied), a
SeedSequence that the runner derives from the experiment seed and the job's position in the
matrix, and a JobContext. It returns named pyarrow Tables (e.g. "generations", "trials"),
which the store writes atomically. Long tasks checkpoint into `ctx.checkpoint_dir` and resume
from it, so a killed job ends with the numbers an uninterrupted one gives.

A task registers itself and its config schema in one call, beside its function:
``@register("retest", schema=ConfigSchema(validate, shorthands, cost=...))``. The spec layer
(hebbx.spec) validates every job's config once with that schema and gives the task the
canonical result. This module imports no other part of hebbx, so that task modules may use
the spec layer's helpers without an import circle.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa


def _ignore(_message: object) -> None:
    return None


@dataclass
class JobContext:
    checkpoint_dir: Path | None = None  # private to the job; None: no checkpoints
    report: Callable[[dict], None] = field(default=_ignore)  # progress, e.g. {"generation": 3}
    note: Callable[[str], None] = field(default=_ignore)  # a line for the user (a warning)
    # the job's sources (hebbx.spec.Job.sources): what its plan resolved, and where the
    # files that its config names by content are (ConfigSchema.locate)
    sources: Mapping[str, Any] = field(default_factory=dict)


Task = Callable[[dict, np.random.SeedSequence, JobContext], dict[str, pa.Table]]


@dataclass(frozen=True)
class ConfigSchema:
    """How the spec layer checks and canonicalises one task kind's job config."""

    # raises hebbx.spec.Problem(key path, message); returns the canonical config
    validate: Callable[[dict], dict]
    shorthands: Mapping[str, Callable[[str], dict]] = field(default_factory=dict)
    cost: Callable[[dict], float] | None = None  # for `hebbx plan`; None: 1 per job
    references: bool = False  # may its controller be "best:..." / "run:..."?
    # (config) -> (config, {source name: path}): moves the places of the files a validated
    # config names by content (a hash) out of it, into the job's sources, so a job's id does
    # not depend on where its files are; None: a config names no files
    locate: Callable[[dict], tuple[dict, dict]] | None = None
    cost_unit: str = "cost units"
    # Seconds per unit of cost on one core, from a benchmark, for `hebbx plan` before any
    # job of the kind is stored (stored jobs' wall time replaces it); and where it is from.
    rate: float | None = None
    rate_from: str = ""
    # (canonical config, seed) -> the genome a job of the kind starts from (generation 0's
    # mean of an evolution), for retests of that start (`genome_draw = "x0"`); None: the
    # kind has no such start
    initial_genome: Callable[[dict, np.random.SeedSequence], list[float]] | None = None


# The registry: kind -> task function, and kind -> its config schema (kinds registered
# without one take any JSON-able config as it is). Only `register` writes them.
TASKS: dict[str, Task] = {}
SCHEMAS: dict[str, ConfigSchema] = {}


def register(kind: str, schema: ConfigSchema | None = None) -> Callable[[Task], Task]:
    def deco(fn: Task) -> Task:
        TASKS[kind] = fn
        if schema is not None:
            SCHEMAS[kind] = schema
        return fn

    return deco


def load_builtin() -> None:
    """Import hebbx's own task modules (they register on import); lazily, so that
    `hebbx --help` stays fast."""
    from hebbx.tasks import evolve_task, marl_task, retest_task  # noqa: F401


def get_task(kind: str) -> Task:
    load_builtin()
    if kind not in TASKS:
        raise ValueError(f"kind: unknown task kind {kind!r} (known: {sorted(TASKS)})")
    return TASKS[kind]
