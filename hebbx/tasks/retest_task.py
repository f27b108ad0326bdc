"""Task "retest": a stored controller deployed `repetitions` times in one condition."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from hebbx.tasks import JobContext, register
from hebbx.tasks.swarm import controller_from, trial_fitness, world_from

TRIAL_SCHEMA = pa.schema([("rep", pa.int64()), ("fitness", pa.float64())])


@register("retest")
def retest_task(config: dict, seed: np.random.SeedSequence, ctx: JobContext
                ) -> dict[str, pa.Table]:
    controller = controller_from(config["controller"])
    world = world_from(config.get("world", {}))
    genome = np.asarray(config["genome"], dtype=np.float64)
    reps = int(config.get("repetitions", 60))
    fit = trial_fitness(controller, genome[None, :], world, seed,
                        int(config.get("swarm_size", 20)), reps)[0]
    ctx.report({"repetitions": reps})
    return {"trials": pa.table({"rep": np.arange(reps), "fitness": fit}, schema=TRIAL_SCHEMA)}
