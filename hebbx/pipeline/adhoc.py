"""`hebbx evolve`: one evolution as a one-job spec built in memory, run by the runner.

The job goes through the same path as `hebbx run` (checkpoints, provenance, progress, the
store), into a store of its own under RESULTS/adhoc/ (a name the main store reserves):

    RESULTS/adhoc/evolve/<controller>-<arena>-s<seed>[-g..]/  the run's store folder (its
        metadata/, generations/, checkpoints/ ...), the run's name as the profile
        generations.parquet                              the stored generations with the run's
                                                         config in the schema metadata

The one job has no matrix, so its seed sequence is SeedSequence(seed) and its numbers are
those `hebbx evolve` made before it used the runner.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from hebbx.core.budget import GENERATIONS, POPULATION, REPEATS, SWARM_SIZE
from hebbx.pipeline.genomes import CONFIG_KEY
from hebbx.store import Store, write_parquet_atomic

EXPERIMENT = "evolve"
ADHOC = "adhoc"


@dataclass(frozen=True)
class AdhocResult:
    path: Path  # generations.parquet
    already: bool  # stored before this call
    best: float | None  # best fitness so far at the last generation
    interrupted: bool = False


def evolve_config(
    controller: dict,
    generations: int,
    population: int,
    swarm_size: int,
    repeats: int,
    arena: str,
    trial_s: float,
) -> dict:
    return {
        "controller": controller,
        "world": {"arena": arena, "trial_s": trial_s},
        "swarm_size": swarm_size,
        "repeats": repeats,
        "population": population,
        "generations": generations,
        "sigma0": 1.0,
    }


# what a run's name leaves out when it has its default (the paper's budget, 600 s trials, the
# mlp's default shape): a run of the defaults keeps the name runs had before (kind-arena-sSEED)
_NAME_DEFAULTS = {
    "g": GENERATIONS,
    "p": POPULATION,
    "n": SWARM_SIZE,
    "r": REPEATS,
    "t": 600.0,
    "d": 2,
    "w": 9,
}


def run_name(config: dict, seed: int) -> str:
    """``<kind>-<arena>-s<seed>``, then every setting of ``config`` (``evolve_config``'s) that
    is not its default (``-g5-p6``: 5 generations of 6), so that another budget is another
    run, never the same one's folder."""
    controller, world = config["controller"], config["world"]
    values = {
        "g": config["generations"],
        "p": config["population"],
        "n": config["swarm_size"],
        "r": config["repeats"],
        "t": world["trial_s"],
        "d": controller.get("depth", 2),
        "w": controller.get("width", 9),
    }
    extra = "".join(
        f"-{key}{value:g}" for key, value in values.items() if value != _NAME_DEFAULTS[key]
    )
    return f"{controller['kind']}-{world['arena']}-s{seed}{extra}"


def adhoc_spec(config: dict, seed: int, run: str):
    """The one-job evolve spec of a config, with the run's name as its (empty) profile."""
    from hebbx.spec.load import spec_from_table

    raw = {
        "experiment": {"name": EXPERIMENT, "kind": "evolve", "seed": seed},
        "settings": config,
        "profiles": {run: {}},
    }
    digest = hashlib.sha256(json.dumps(raw, sort_keys=True).encode()).hexdigest()
    return spec_from_table(raw, Path(f"<hebbx evolve {run}>"), digest)


def run_adhoc_evolve(
    controller: dict,
    generations: int,
    population: int,
    swarm_size: int,
    repeats: int,
    arena: str,
    trial_s: float,
    seed: int,
    out: Path,
    progress=None,
) -> AdhocResult:
    """Evolve one controller into RESULTS/adhoc (resumes from its checkpoint). Raises
    ValueError (hebbx.spec.SpecError) for a bad controller or world before any file."""
    from hebbx.pipeline.experiments import run_specs
    from hebbx.runner import RunOptions
    from hebbx.spec.plan import build_plan

    config = evolve_config(controller, generations, population, swarm_size, repeats, arena, trial_s)
    run = run_name(config, seed)
    spec = adhoc_spec(config, seed, run)  # validates everything before any file
    store = Store(Path(out) / ADHOC)
    target = store.exp_dir(EXPERIMENT, run) / "generations.parquet"
    plan = build_plan(spec, run, store)
    already = all(store.is_completed(EXPERIMENT, run, job.id) for job in plan.jobs)
    interrupted = False
    if not already:
        # in this process, as the old `hebbx evolve` ran (the runner still pins BLAS)
        (summary,) = run_specs([spec], run, store, RunOptions(workers=0), progress)
        if not summary.ok:
            interrupted = summary.interrupted
            if not interrupted:
                raise RuntimeError(f"{run}: the evolution failed: {summary.failures}")
            return AdhocResult(target, False, None, True)
    table = store.read_table(EXPERIMENT, run, "generations")
    if already and target.exists():
        return AdhocResult(target, True, _last_best(table), interrupted)
    # the config as the old format kept it (plus the seed), for `hebbx simulate` and readers
    meta = {CONFIG_KEY: json.dumps({**config, "seed": seed}, sort_keys=True).encode()}
    write_parquet_atomic(target, table.replace_schema_metadata(meta))
    return AdhocResult(target, already, _last_best(table), interrupted)


def _last_best(table) -> float:
    return float(table.column("best_so_far").to_pylist()[-1])
