"""A task plugin, complete (docs/spec-format.md, "Any other kind"): the spreading of a 1-D
random walk, run by hebbx's runner into its store like any of its own tasks.

A task is ``task(config, seed, ctx) -> {table name: pyarrow.Table}``: ``config`` is the job's
canonical config (what ``validate`` returned), ``seed`` a ``numpy.random.SeedSequence`` that is
the job's own (draw every random number from it, and a job's numbers are the same on any
worker and after any resume), ``ctx`` a ``hebbx.tasks.JobContext`` (``checkpoint_dir``,
``report`` for progress, ``note`` for a warning). Every returned table is stored under its
name, one row per ... whatever the task makes it; the runner adds the job id and the axes'
labels as columns. The spec names this module in ``plugins``; a module beside the spec is
found without PYTHONPATH, in every worker.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from hebbx.spec import Problem
from hebbx.tasks import ConfigSchema, register


def validate(config: dict) -> dict:
    """The canonical config: every key explicit, so that leaving one out or writing its
    default gives the same job id."""
    known = {"steps", "walkers", "step_size"}
    for key in config:
        if key not in known:
            raise Problem((key,), f"unknown key (known: {', '.join(sorted(known))})")
    canonical = {"steps": 100, "walkers": 50, "step_size": 1.0, **config}
    for key in ("steps", "walkers"):
        if not isinstance(canonical[key], int) or canonical[key] < 1:
            raise Problem((key,), "must be an integer >= 1")
    if not canonical["step_size"] > 0:
        raise Problem(("step_size",), "must be > 0")
    canonical["step_size"] = float(canonical["step_size"])
    return canonical


@register(
    "random_walk",
    schema=ConfigSchema(validate, cost=lambda c: c["steps"] * c["walkers"], cost_unit="steps"),
)
def random_walk(config: dict, seed: np.random.SeedSequence, ctx) -> dict[str, pa.Table]:
    """Each walker's distance from the start after ``steps`` steps of +-``step_size``."""
    rng = np.random.default_rng(seed)
    steps = rng.choice([-1.0, 1.0], size=(config["walkers"], config["steps"]))
    distance = np.abs(steps.sum(axis=1)) * config["step_size"]
    ctx.report({"walkers": config["walkers"]})
    return {
        "walks": pa.table(
            {"walker": np.arange(config["walkers"]), "distance": distance.astype(np.float64)}
        )
    }
