"""Task "retest": a stored controller deployed `repetitions` times in one condition."""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
import pyarrow as pa
from pydantic import Field, ValidationError

from hebbx.core.budget import REPETITIONS, SWARM_SIZE
from hebbx.core.seeding import child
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


# Which genomes a retest deploys: "stored", the one genome given (or referenced: the best);
# "uniform", a fresh U[-1, 1] genome of the controller's shape for every repetition (a
# random controller, the null level of an untrained one); "x0", generation 0's mean of every
# referenced run (the controllers evolution started from), repetition k running run k mod n.
GENOME_DRAWS = ("stored", "uniform", "x0")


class RetestConfig(Strict):
    controller: dict[str, Any]
    genome: list[float] | None = None
    genome_draw: Literal[GENOME_DRAWS] = "stored"  # type: ignore[valid-type]
    genome_pool: list[list[float]] | None = None  # genome_draw = "x0": one genome per run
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
    genome, draw, pool = out["genome"], out.pop("genome_draw"), out.pop("genome_pool")
    if draw != "stored":  # absent at the default: the ids of stored retests stay as they were
        out["genome_draw"] = draw
    if pool is not None and draw != "x0":
        raise Problem(("genome_pool",), "only with genome_draw = 'x0'")
    if "ref" in out["controller"]:
        if genome is not None or pool is not None:
            raise Problem(("genome",), "give either a genome or a controller reference")
        del out["genome"]
        return out
    if draw == "uniform":  # only the controller's shape matters
        del out["genome"]
        return out
    if draw == "x0":
        if not pool:
            raise Problem(("genome_pool",), "genome_draw = 'x0' needs a controller reference")
        del out["genome"]
        out["genome_pool"] = [
            _checked_genome(g, out, ("genome_pool", i)) for i, g in enumerate(pool)
        ]
        return out
    if genome is None:
        raise Problem(
            ("genome",),
            "required with an explicit controller (or use a "
            "reference such as controller = 'best:evolution/hebbian')",
        )
    out["genome"] = _checked_genome(genome, out, ("genome",))
    return out


def _checked_genome(genome: list[float], config: dict, key: tuple) -> list[float]:
    if not all(math.isfinite(g) for g in genome):
        raise Problem(key, "has non-finite values")
    size = controller_genome_size(config["controller"])
    if len(genome) != size:
        raise Problem(
            key, f"has {len(genome)} values; controller {config['controller']['kind']} needs {size}"
        )
    return [float(g) for g in genome]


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
    reps = int(config.get("repetitions", REPETITIONS))
    swarm_size = int(config.get("swarm_size", SWARM_SIZE))
    draw = config.get("genome_draw", "stored")
    if draw == "stored":
        genome = np.asarray(config["genome"], dtype=np.float64)
        fit = trial_fitness(controller, genome[None, :], world, seed, swarm_size, reps)[0]
    else:  # one genome per repetition; repetition k's trial has the seed it has when stored
        genomes = deployed_genomes(config, controller.genome_size, seed, reps)
        fit = trial_fitness(controller, genomes, world, seed, swarm_size, 1)[:, 0]
    ctx.report({"repetitions": reps})
    return {"trials": pa.table({"rep": np.arange(reps), "fitness": fit}, schema=TRIAL_SCHEMA)}


def deployed_genomes(
    config: dict, genome_size: int, seed: np.random.SeedSequence, reps: int
) -> np.ndarray:
    """(reps, genome_size): the genome each repetition of a "uniform" or "x0" retest runs.
    A uniform draw comes from its own child seed (k, 1), apart from every trial's (k)."""
    if config["genome_draw"] == "uniform":
        return np.stack(
            [
                np.random.default_rng(child(seed, k, 1)).uniform(-1.0, 1.0, genome_size)
                for k in range(reps)
            ]
        )
    pool = np.asarray(config["genome_pool"], dtype=np.float64)
    return pool[np.arange(reps) % len(pool)]
