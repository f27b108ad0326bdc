"""The public face of hebbx: what a notebook needs, each one call (README "Python API").

    import hebbx
    store = hebbx.Store("results")
    hebbx.run("experiments/scalability.toml", profile="ci", store=store)
    controller, genome = hebbx.best(store, "best:evolution/hebbian", profile="ci")
    fitness = hebbx.retest(controller, genome, hebbx.preset("linear"), swarm_size=50)
    for table in hebbx.analyse(store, "scalability", profile="ci"):
        print(table.to_markdown())
    run = hebbx.evolve("hebbian", generations=5, population=6, store=store)  # `hebbx evolve`

The CLI commands are these calls plus argument checks and printing. Stores may be given as
a `Store` or as its directory.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hebbx.analysis.experiment_tables import ExperimentTable, analyses_of, table_of
from hebbx.control import Controller
from hebbx.core.budget import GENERATIONS, POPULATION, REPEATS, REPETITIONS, SWARM_SIZE
from hebbx.pipeline.experiments import PlanStatus, load_specs, plan_status, run_specs
from hebbx.pipeline.genomes import stored_genome
from hebbx.sim import WorldConfig
from hebbx.sim import preset as _world_preset
from hebbx.store import Store

PathOrPaths = str | Path | Sequence[str | Path]


def _store(store: str | Path | Store) -> Store:
    return store if isinstance(store, Store) else Store(store)


def _paths(specs: PathOrPaths) -> list:
    return [specs] if isinstance(specs, str | Path) else list(specs)


def plan(
    specs: PathOrPaths,
    profile: str = "default",
    store: str | Path | Store = "results",
    follow: bool = True,
) -> list[PlanStatus]:
    """Each spec's jobs (and, with ``follow``, those of the specs it references, found
    beside it, first) with their status in ``store`` and the cost of the rest. Writes
    nothing. Raises hebbx.spec.SpecError."""
    store = _store(store)
    return [
        plan_status(spec, profile, store)
        for spec in load_specs(_paths(specs), profile, follow=follow)
    ]


def run(
    specs: PathOrPaths,
    profile: str = "default",
    store: str | Path | Store = "results",
    workers: int | None = None,
    follow: bool = True,
    progress: bool = False,
    ready: bool = False,
    **options,
) -> list:
    """Run every job of the specs not stored yet (referenced experiments' specs first) and
    store the results; a rerun resumes. ``workers``: local processes (None: one per core;
    0: in this process); ``options``: the other fields of hebbx.runner.RunOptions
    (fail_fast, restart, timeout_s, backend, scheduler, ...); ``ready``: only the jobs whose
    references resolve now, the others wait (`hebbx run --ready`). -> a RunSummary per spec run
    (``.ok``, ``.failures``). Raises hebbx.spec.SpecError before writing anything for a bad
    spec."""
    from hebbx.pipeline.progress import make_progress
    from hebbx.runner import RunOptions

    store = _store(store)
    specs_ = load_specs(_paths(specs), profile, follow=follow)
    run_options = RunOptions(workers=workers, **options)
    return list(
        run_specs(
            specs_,
            profile,
            store,
            run_options,
            make_progress(not progress),
            ready=ready,
            note=print if progress else None,
        )
    )


def best(
    store: str | Path | Store, reference: str, profile: str = "default"
) -> tuple[Controller, np.ndarray]:
    """(Controller, genome) a store reference names, resolved as retest specs resolve it:
    "best:EXPERIMENT/LABEL..." (the best genome of the matching jobs) or
    "run:EXPERIMENT/LABEL.../RUN". Raises ValueError when it is missing or unfinished."""
    from hebbx.tasks.swarm import controller_from

    genome, spec = stored_genome(_store(store), reference, profile)
    return controller_from(spec), genome


def evolve(
    controller: str | dict = "hebbian",
    generations: int = GENERATIONS,
    population: int = POPULATION,
    swarm_size: int = SWARM_SIZE,
    repeats: int = REPEATS,
    arena: str = "circular",
    trial_s: float = 600.0,
    seed: int = 0,
    store: str | Path | Store = "results",
    progress: bool = False,
):
    """One CMA-ES run of a controller on the swarm task, as `hebbx evolve` runs it: a
    one-job spec through the runner into the store ``store``/adhoc (experiment "evolve", the
    run's name ``<kind>-<arena>-s<seed>`` as profile), checkpointed every generation; a
    second call resumes it, or returns the stored run. ``controller``: a kind name or a
    controller table ({"kind": "mlp", "depth": 3, "width": 36}). -> hebbx.pipeline.adhoc.AdhocResult
    (``.path``: its generations.parquet, ``.best``, ``.already``: stored before the call,
    ``.interrupted``). Raises hebbx.spec.SpecError before writing anything for a bad
    controller or world."""
    from hebbx.pipeline.adhoc import run_adhoc_evolve
    from hebbx.pipeline.progress import make_progress

    table = {"kind": controller} if isinstance(controller, str) else dict(controller)
    return run_adhoc_evolve(
        table,
        generations,
        population,
        swarm_size,
        repeats,
        arena,
        trial_s,
        seed,
        _store(store).root,
        make_progress(not progress),
    )


def preset(arena: str = "circular", preset: str = "paper-text", **overrides) -> WorldConfig:
    """A world: one of the paper's arenas (hebbx.sim.ARENAS) read under a preset
    ("paper-text" or "authors-code"), then ``overrides`` of any WorldConfig field."""
    return _world_preset(arena, preset, **overrides)


def retest(
    controller: Controller | dict | str,
    genome,
    world: WorldConfig | dict | str,
    swarm_size: int = SWARM_SIZE,
    repetitions: int = REPETITIONS,
    seed=0,
) -> np.ndarray:
    """Fitness of ``repetitions`` trials of one genome (each its own random start), as a
    retest job computes it: a retest job's trials are ``retest(..., seed=job.seed_sequence())``.
    ``controller``: a Controller, a kind name or a controller table; ``world``: a WorldConfig,
    an arena name or a world table; ``seed``: an int or a SeedSequence."""
    from hebbx.tasks.swarm import controller_from, trial_fitness, world_from

    if not isinstance(controller, Controller):
        controller = controller_from(
            {"kind": controller} if isinstance(controller, str) else controller
        )
    if not isinstance(world, WorldConfig):
        world = world_from({"arena": world} if isinstance(world, str) else world)
    genome = np.asarray(genome, dtype=np.float64)
    return trial_fitness(
        controller, genome[None, :], world, seed, int(swarm_size), int(repetitions)
    )[0]


def analyse(
    store: str | Path | Store,
    target: str | Path | Sequence[str | Path] = (),
    profile: str = "default",
    analysis: str | None = None,
) -> list[ExperimentTable]:
    """The [[analysis]] tables of a stored experiment (by name), of a spec file's current
    plan, or (no target) of every experiment stored in ``profile``; only the analysis named
    ``analysis`` if given. Each table has ``.to_markdown()``, ``.to_latex()``,
    ``.details_markdown()``, ``.write(dir)`` and ``.notes``. Raises
    hebbx.analysis.experiment_tables.AnalysisError (a table that cannot be computed) and
    UnknownExperiment."""
    store = _store(store)
    targets = [] if not target else _paths(target)
    return [
        table_of(store, manifest, spec_analysis)
        for manifest, spec_analysis in analyses_of(targets, profile, store, analysis)
    ]
