"""Task "retest": a stored controller deployed `repetitions` times in one condition."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyarrow as pa
from pydantic import Field, ValidationError

from hebbx.core.budget import REPETITIONS, SWARM_SIZE
from hebbx.spec.errors import Problem, from_pydantic
from hebbx.spec.models import Strict
from hebbx.spec.schemas import nested
from hebbx.tasks import ConfigSchema, JobContext, register
from hebbx.tasks.swarm import controller_from, trial_fitness, world_from
from hebbx.tasks.swarm_config import (
    SHORTHANDS,
    check_controller,
    check_world,
    controller_genome_size,
    locate_world_file,
    n_steps,
)

TRIAL_SCHEMA = pa.schema([("rep", pa.int64()), ("fitness", pa.float64())])


class RetestConfig(Strict):
    controller: dict[str, Any]
    genome: list[float] | None = None
    world: dict[str, Any] = {"arena": "circular"}
    swarm_size: int = Field(SWARM_SIZE, ge=1)
    repetitions: int = Field(REPETITIONS, ge=1)


def validate_retest(config: dict) -> dict:
    try:
        out = RetestConfig.model_validate(config).model_dump()
    except ValidationError as exc:
        raise from_pydantic(exc) from None
    out["controller"] = nested("controller", lambda v: check_controller(v, True), out["controller"])
    out["world"] = nested("world", check_world, out["world"])
    genome = out["genome"]
    if "ref" in out["controller"]:
        if genome is not None:
            raise Problem(("genome",), "give either a genome or a controller reference")
        del out["genome"]
        return out
    if genome is None:
        raise Problem(
            ("genome",),
            "required with an explicit controller (or use a "
            "reference such as controller = 'best:evolution/hebbian')",
        )
    if not all(math.isfinite(g) for g in genome):
        raise Problem(("genome",), "has non-finite values")
    size = controller_genome_size(out["controller"])
    if len(genome) != size:
        raise Problem(
            ("genome",),
            f"has {len(genome)} values; controller {out['controller']['kind']} needs {size}",
        )
    out["genome"] = [float(g) for g in genome]
    return out


SCHEMA = ConfigSchema(
    validate_retest,
    SHORTHANDS,
    cost=lambda c: float(c["repetitions"] * c["swarm_size"] * n_steps(c["world"])),
    references=True,
    cost_unit="robot-steps",
    locate=locate_world_file,
)


@register("retest", schema=SCHEMA)
def retest_task(config: dict, seed: np.random.SeedSequence, ctx: JobContext) -> dict[str, pa.Table]:
    controller = controller_from(config["controller"])
    world = world_from(config.get("world", {}), ctx.sources)
    genome = np.asarray(config["genome"], dtype=np.float64)
    reps = int(config.get("repetitions", REPETITIONS))
    fit = trial_fitness(
        controller, genome[None, :], world, seed, int(config.get("swarm_size", SWARM_SIZE)), reps
    )[0]
    ctx.report({"repetitions": reps})
    return {"trials": pa.table({"rep": np.arange(reps), "fitness": fit}, schema=TRIAL_SCHEMA)}
