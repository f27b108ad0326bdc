"""Task "evolve": one CMA-ES run of a controller on the swarm task."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
from pydantic import Field, ValidationError

from hebbx.core.budget import GENERATIONS, POPULATION, REPEATS, SWARM_SIZE
from hebbx.core.seeding import child
from hebbx.spec.errors import from_pydantic
from hebbx.spec.models import Strict
from hebbx.spec.schemas import nested
from hebbx.tasks import ConfigSchema, JobContext, register
from hebbx.tasks.swarm import controller_from, evaluate, world_from
from hebbx.tasks.swarm_config import (
    SHORTHANDS,
    check_controller,
    check_world,
    locate_world_file,
    n_steps,
)

if TYPE_CHECKING:
    from hebbx.core.cmaes import CMAConfig

GENERATION_SCHEMA = pa.schema(
    [
        ("generation", pa.int64()),
        ("best", pa.float64()),
        ("median", pa.float64()),
        ("mean", pa.float64()),
        ("std", pa.float64()),
        ("sigma", pa.float64()),
        ("evaluations", pa.int64()),
        ("wall_s", pa.float64()),
        ("best_so_far", pa.float64()),
        ("best_genome", pa.list_(pa.float64())),
    ]
)


class EvolveConfig(Strict):
    controller: dict[str, Any]
    world: dict[str, Any] = {"arena": "circular"}
    swarm_size: int = Field(SWARM_SIZE, ge=1)
    repeats: int = Field(REPEATS, ge=1)
    population: int = Field(POPULATION, ge=2)
    generations: int = Field(GENERATIONS, ge=1)
    sigma0: float = Field(1.0, gt=0, allow_inf_nan=False)
    separable: bool = False  # diagonal CMA-ES, for genomes of thousands of dimensions


def validate_evolve(config: dict) -> dict:
    try:
        out = EvolveConfig.model_validate(config).model_dump()
    except ValidationError as exc:
        raise from_pydantic(exc) from None
    out["controller"] = nested(
        "controller", lambda v: check_controller(v, False), out["controller"]
    )
    out["world"] = nested("world", check_world, out["world"])
    return out


def _full_genomes(controller, seed: np.random.SeedSequence):
    """(evolved positions (n, E)) -> whole genomes (n, G). A reservoir's fixed weights are
    drawn once per run (from the run's seed) and stored in every genome; CMA-ES sees only
    the evolved positions."""
    evolved = controller.evolved_index
    base = None
    if evolved.size < controller.genome_size:
        base = controller.reservoir_genome(np.random.default_rng(child(seed, 3)))

    def full(genomes):
        if base is None:
            return np.asarray(genomes)
        out = np.tile(base, (len(genomes), 1))
        out[:, evolved] = genomes
        return out

    return full


def initial_genome(config: dict, seed: np.random.SeedSequence) -> list[float]:
    """The whole genome of generation 0's mean (x0, and a reservoir's fixed weights) of the
    run with this canonical config and seed: no need to run it."""
    from hebbx.core.cmaes import initial_mean

    controller = controller_from(config["controller"])
    x0 = initial_mean(controller.evolved_index.size, cma_config(config), seed)
    return _full_genomes(controller, seed)([x0])[0].tolist()


SCHEMA = ConfigSchema(
    validate_evolve,
    SHORTHANDS,
    cost=lambda c: float(
        c["population"] * c["generations"] * c["repeats"] * c["swarm_size"] * n_steps(c["world"])
    ),
    cost_unit="robot-steps",
    locate=locate_world_file,
    initial_genome=initial_genome,
)


def cma_config(config: dict) -> CMAConfig:
    # hebbx.core.cmaes imports cma, which imports scipy.stats and matplotlib (1.4 s): only a
    # running job needs it, not `hebbx plan` checking the spec
    from hebbx.core.cmaes import CMAConfig

    return CMAConfig(
        population=int(config.get("population", POPULATION)),
        generations=int(config.get("generations", GENERATIONS)),
        sigma0=float(config.get("sigma0", 1.0)),
        separable=bool(config.get("separable", False)),
    )


@register("evolve", schema=SCHEMA)
def evolve_task(
    config: dict, seed: np.random.SeedSequence, ctx: JobContext, stop_after: int | None = None
) -> dict[str, pa.Table]:
    controller = controller_from(config["controller"])
    world = world_from(config.get("world", {}), ctx.sources)
    swarm_size = int(config.get("swarm_size", SWARM_SIZE))
    repeats = int(config.get("repeats", REPEATS))
    cma_cfg = cma_config(config)
    from hebbx.core.cmaes import run_cmaes

    evolved = controller.evolved_index
    full = _full_genomes(controller, seed)

    def fitness(genomes, gen_seed):
        return (
            evaluate(controller, full(genomes), world, gen_seed, swarm_size, repeats),
            len(genomes),
        )

    def report(rec):
        ctx.report(
            {
                "generation": rec.generation + 1,
                "generations": cma_cfg.generations,
                "best": rec.best_so_far,
            }
        )

    records = run_cmaes(
        fitness,
        evolved.size,
        controller.bounds,
        cma_cfg,
        seed,
        ctx.checkpoint_dir,
        report,
        stop_after=stop_after,
        note=ctx.note,
    )
    columns = {name: [getattr(r, name) for r in records] for name in GENERATION_SCHEMA.names}
    columns["best_genome"] = [full([g])[0].tolist() for g in columns["best_genome"]]
    return {"generations": pa.table(columns, schema=GENERATION_SCHEMA)}
