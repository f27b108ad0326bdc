"""Core commands: evolve a controller, retest a genome, benchmark the simulator, show the
CPU kernels jobs run on."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from hebbx.cli import checks
from hebbx.cli.app import app
from hebbx.cli.options import (
    ControllerOpt,
    SeedOpt,
    SourceProfileOpt,
    SourceResultsOpt,
    SwarmSizeOpt,
    TrialSecondsOpt,
)
from hebbx.core.budget import GENERATIONS, POPULATION, REPEATS, SWARM_SIZE


@app.command(
    epilog="Example: hebbx evolve --controller hebbian --generations 5 "
    "--population 6 --swarm-size 20 --seed 0"
)
def evolve(
    controller: Annotated[
        str, typer.Option(help="Controller kind (hebbian, baseline, baseline_a, recurrent, mlp).")
    ] = "hebbian",
    generations: Annotated[int, typer.Option(min=1)] = GENERATIONS,
    population: Annotated[int, typer.Option(min=2)] = POPULATION,
    swarm_size: SwarmSizeOpt = SWARM_SIZE,
    repeats: Annotated[int, typer.Option(min=1, help="Trials per evaluation (median).")] = REPEATS,
    arena: Annotated[str, typer.Option(help="Training arena preset.")] = "circular",
    trial_s: TrialSecondsOpt = 600.0,
    depth: Annotated[int, typer.Option(help="mlp only: hidden layers.")] = 2,
    width: Annotated[int, typer.Option(help="mlp only: hidden width.")] = 9,
    seed: SeedOpt = 0,
    results: Annotated[
        Path,
        typer.Option("--results", "--out", help="The results root (--out: its former name)."),
    ] = Path("results"),
) -> None:
    """Evolve one controller with CMA-ES on the source-localisation task.

    Runs it as a one-job spec through the runner into the store RESULTS/adhoc (experiment
    evolve, the run's name as profile) and writes its per-generation records (with the best
    genome) to RESULTS/adhoc/evolve/<name>/generations.parquet, where the name is
    <controller>-<arena>-s<seed> followed by every setting not at its default (-g5-p6: 5
    generations of 6), so that another budget is another run; resumes from its checkpoint
    if interrupted. `hebbx ls --results RESULTS/adhoc` lists the runs.
    """
    from hebbx.faces.api import evolve as evolve_run

    checks.seed(seed)
    checks.swarm_size(swarm_size)
    checks.seconds(trial_s, "--trial-s")
    checks.out_dir(results)
    options = {"depth": depth, "width": width} if controller == "mlp" else {}
    try:
        # the old checks first: their messages are the CLI's (before any file)
        from hebbx.tasks.swarm import controller_from, world_from

        controller_from({"kind": controller, **options})
        world_from({"arena": arena, "trial_s": trial_s})
        started = time.perf_counter()
        result = evolve_run(
            {"kind": controller, **options},
            generations=generations,
            population=population,
            swarm_size=swarm_size,
            repeats=repeats,
            arena=arena,
            trial_s=trial_s,
            seed=seed,
            store=results,
            progress=True,
        )
    except ValueError as exc:
        checks.fail(f"error: {exc}")
    if result.interrupted:
        checks.fail(f"interrupted: rerun to resume from its checkpoint ({result.path.parent})", 130)
    if result.already:
        typer.echo(f"{result.path} exists: already done (delete its folder to rerun)")
        return
    typer.echo(
        f"{controller}: best fitness {result.best:.4f} after {generations} generations "
        f"({time.perf_counter() - started:.1f} s) -> {result.path}"
    )


@app.command(
    epilog="Example: hebbx simulate best:evolution/hebbian --profile ci "
    "--arena linear --swarm-size 50 --reps 3"
)
def simulate(
    source: Annotated[
        str,
        typer.Argument(
            help="A stored best or run (best:EXPERIMENT/LABEL, "
            "run:EXPERIMENT/LABEL/RUN; the label may be left out only where the experiment "
            "has one method), a `hebbx evolve` "
            "run folder or generations.parquet, or a "
            ".json/.npy genome file."
        ),
    ],
    controller: ControllerOpt = None,
    arena: Annotated[str, typer.Option()] = "circular",
    preset: Annotated[
        str, typer.Option(help="How the world is read: paper-text or authors-code.")
    ] = "paper-text",
    swarm_size: SwarmSizeOpt = SWARM_SIZE,
    reps: Annotated[int, typer.Option(min=1)] = 3,
    trial_s: TrialSecondsOpt = 600.0,
    seed: SeedOpt = 0,
    profile: SourceProfileOpt = "default",
    results: SourceResultsOpt = Path("results"),
) -> None:
    """Retest a controller: fitness of `reps` fresh trials in an arena."""
    import numpy as np

    from hebbx.tasks.swarm import trial_fitness

    checks.seed(seed)
    checks.swarm_size(swarm_size)
    checks.seconds(trial_s, "--trial-s")
    world = checks.world({"arena": arena, "preset": preset, "trial_s": trial_s})
    genome, ctrl = checks.load(source, controller, profile, results)
    started = time.perf_counter()
    fit = trial_fitness(ctrl, genome[None, :], world, seed, swarm_size, reps)[0]
    typer.echo(
        f"{ctrl.kind} in {arena} ({preset}), {swarm_size} robots, {reps} trials "
        f"({time.perf_counter() - started:.1f} s)"
    )
    typer.echo("fitness: " + " ".join(f"{f:.4f}" for f in fit))
    typer.echo(
        f"mean {np.mean(fit):.4f}  std {np.std(fit, ddof=1) if reps > 1 else 0:.4f}"
        f"  median {np.median(fit):.4f}"
    )


@app.command(epilog="Example: hebbx bench --steps 300")
def bench(
    steps: Annotated[int, typer.Option(min=10, help="Steps per measurement.")] = 600,
    threads: Annotated[int | None, typer.Option(help="Numba threads (default: all).")] = None,
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Also write figures here.")
    ] = None,
    generation: Annotated[bool, typer.Option(help="Also time one full paper generation.")] = True,
    phases: Annotated[
        bool, typer.Option(help="Also break one batched step down by phase (compiles variants).")
    ] = True,
) -> None:
    """Measure simulator speed: robot-steps/s for the evolution batch (90 worlds x 20 robots,
    Hebbian, noise and faults on), one world of 20, 100 and 1000 robots, and one generation."""
    from hebbx.faces.bench import run_bench

    figures = run_bench(
        steps=steps, threads=threads, echo=typer.echo, generation=generation, phases=phases
    )
    if json_out is not None:
        json_out.write_text(json.dumps(figures, indent=2))


@app.command(epilog="Example: hebbx kernels --env   (the lines to start a dask worker with)")
def kernels(
    env: Annotated[
        bool, typer.Option("--env", help="Print only the pin's variables, as export lines.")
    ] = False,
) -> None:
    """The CPU kernels this machine's jobs run on (what each job's metadata records as
    `kernels`): the pin (HEBBX_KERNELS, default x86-64-v3) and what OpenBLAS, numpy, torch
    and numba load under it (docs/store.md, "Across CPUs")."""
    from hebbx.core import kernels as pin

    if env:
        for var, value in pin.PIN_ENV.items():
            typer.echo(f"export {var}={json.dumps(value)}")
        return
    import numba  # noqa: F401  (loaded, so that their kernels are reported)
    import numpy  # noqa: F401
    import torch  # noqa: F401

    made = pin.record()
    problem = pin.pin_problem()
    typer.echo(f"mode      {made['mode']}  (CPU: {made['cpu']})")
    for lib in made["blas"]:
        typer.echo(f"blas      {lib['library']} {lib['version']} {lib['coretype']} ({lib['file']})")
    typer.echo(f"numpy     up to {made['numpy']}")
    typer.echo(f"torch     {made['torch']}")
    typer.echo(f"numba     {made['numba']}")
    for var, value in made["env"].items():
        typer.echo(f"env       {var}={value}")
    if problem:
        checks.fail(problem, 1)
