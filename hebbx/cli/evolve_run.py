"""`hebbx evolve`: one evolution run with a rich progress display, stored as parquet."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import typer

from hebbx.genomes import CONFIG_KEY
from hebbx.store import write_parquet_atomic
from hebbx.tasks import JobContext
from hebbx.tasks.evolve_task import evolve_task


def run_evolve(
    controller: str,
    options: dict,
    generations: int,
    population: int,
    swarm_size: int,
    repeats: int,
    arena: str,
    trial_s: float,
    seed: int,
    out: Path,
) -> Path:
    config = {
        "controller": {"kind": controller, **options},
        "world": {"arena": arena, "trial_s": trial_s},
        "swarm_size": swarm_size,
        "repeats": repeats,
        "population": population,
        "generations": generations,
        "sigma0": 1.0,
        "seed": seed,
    }
    # Validate everything before any work or any file.
    from hebbx.tasks.evolve_task import cma_config
    from hebbx.tasks.swarm import controller_from, world_from

    controller_from(config["controller"])
    world_from(config["world"])
    cma_config(config)

    run_dir = out / "adhoc" / "evolve" / f"{controller}-{arena}-s{seed}"
    target = run_dir / "generations.parquet"
    if target.exists():
        typer.echo(f"{target} exists: already done (delete it to rerun)")
        return target
    from hebbx.runner import pin_blas

    pin_blas(1)  # pycma's eigendecompositions vary with the BLAS thread count; as `hebbx run`
    started = time.perf_counter()
    with _progress(generations) as report:
        ctx = JobContext(
            checkpoint_dir=run_dir / "checkpoint",
            report=report,
            note=lambda text: typer.echo(f"warning: {text}", err=True),
        )
        tables = evolve_task(config, np.random.SeedSequence(seed), ctx)
    table = tables["generations"]
    meta = {CONFIG_KEY: json.dumps(config, sort_keys=True).encode()}
    write_parquet_atomic(target, table.replace_schema_metadata(meta))
    best = table.column("best_so_far").to_pylist()[-1]
    typer.echo(
        f"{controller}: best fitness {best:.4f} after {generations} generations "
        f"({time.perf_counter() - started:.1f} s) -> {target}"
    )
    return target


class _progress:
    """A rich progress bar on a terminal, plain lines otherwise (CI logs)."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.tty = sys.stdout.isatty()

    def __enter__(self):
        if self.tty:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeRemainingColumn,
            )

            self.bar = Progress(
                TextColumn("generation"),
                MofNCompleteColumn(),
                BarColumn(),
                TextColumn("best {task.fields[best]}"),
                TimeRemainingColumn(),
            )
            self.bar.__enter__()
            self.task = self.bar.add_task("evolve", total=self.total, best="-")
        return self.report

    def report(self, message: dict) -> None:
        if "generation" not in message:
            return
        if self.tty:
            self.bar.update(
                self.task, completed=message["generation"], best=f"{message['best']:.4f}"
            )
        else:
            typer.echo(
                f"generation {message['generation']}/{self.total} best {message['best']:.4f}"
            )

    def __exit__(self, *exc) -> None:
        if self.tty:
            self.bar.__exit__(*exc)
