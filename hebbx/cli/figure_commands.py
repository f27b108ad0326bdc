"""`hebbx figures ...` (the paper's figures from genomes and runs) and `hebbx replay` (a GIF).

Commands that need a controller take SOURCE as `hebbx simulate` does: a run folder or
generations.parquet (its best genome), or a .json / .npy genome file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from hebbx.cli import checks
from hebbx.cli.app import app
from hebbx.cli.options import (
    ControllerOpt,
    ProfileOpt,
    SeedOpt,
    SourceProfileOpt,
    SourceResultsOpt,
    SwarmSizeOpt,
    SwitchSecondsOpt,
    TrialSecondsOpt,
    load_specs_or_fail,
)
from hebbx.core.budget import SWARM_SIZE

figures_app = typer.Typer(help="Draw the paper's figures (PNG and PDF).", no_args_is_help=True)
app.add_typer(figures_app, name="figures")

OUT_HELP = "Folder for the PNG and PDF files."
DEFAULT_FIG_DIR = Path("results/figures")
SourceArg = Annotated[
    str,
    typer.Argument(
        help="A stored best or run (best:EXPERIMENT/LABEL, run:EXPERIMENT/LABEL/RUN; the "
        "label may be left out only where the experiment has one method), a run "
        "folder or generations.parquet (best genome), or a .json/.npy genome file."
    ),
]


def _load(
    source: str, controller: str | None, profile: str = "default", results: Path = Path("results")
):
    return checks.load(source, controller, profile, results)


def _world(arena: str, trial_s: float, switch_s: float | None):
    checks.seconds(trial_s, "--trial-s")
    checks.seconds(switch_s, "--switch-s")
    spec: dict = {"arena": arena, "trial_s": trial_s}
    if switch_s is not None:
        spec["switch_time_s"] = switch_s
    return checks.world(spec)


def _steps_per(seconds: float, dt: float) -> int:
    return max(1, int(round(seconds / dt)))


def _written(paths) -> None:
    for path in paths:
        typer.echo(f"wrote {path}")


@figures_app.command(
    epilog="Examples: hebbx figures maps --out results/figures; "
    "hebbx figures maps docs/examples/two_lights.toml"
)
def maps(
    specs: Annotated[
        list[Path] | None,
        typer.Argument(help="Specs whose worlds to draw, rasters included (default: the paper's)."),
    ] = None,
    profile: ProfileOpt = "default",
    out: Annotated[Path, typer.Option(help=OUT_HELP)] = DEFAULT_FIG_DIR,
) -> None:
    """The light maps side by side: the paper's four and the moved light, or every world of
    the specs given (one figure per spec, light_maps_NAME)."""
    from hebbx.figures import plot_light_maps, plot_worlds, spec_worlds

    checks.out_dir(out)
    if not specs:
        _written(plot_light_maps(out))
        return
    for spec in load_specs_or_fail(specs, profile):
        panels = spec_worlds(spec, profile)
        if not panels:
            checks.fail(f"{spec.path}: its jobs have no swarm world to draw")
        _written(plot_worlds(panels, out, f"light_maps_{spec.name}"))


@figures_app.command(
    epilog="Example: hebbx figures trajectories results/adhoc/evolve/"
    "hebbian-circular-s0 --arena circular --arena dynamic"
)
def trajectories(
    sources: Annotated[
        list[str],
        typer.Argument(help="One or more run folders / genome files (one row of panels each)."),
    ],
    arena: Annotated[
        list[str] | None,
        typer.Option(
            help="Arena preset (repeat for several): circular, linear, bimodal, rosenbrock, "
            "dynamic, reality_gap."
        ),
    ] = None,
    controller: ControllerOpt = None,
    profile: SourceProfileOpt = "default",
    results: SourceResultsOpt = Path("results"),
    swarm_size: SwarmSizeOpt = SWARM_SIZE,
    seed: SeedOpt = 0,
    trial_s: TrialSecondsOpt = 600.0,
    switch_s: SwitchSecondsOpt = None,
    every_s: Annotated[float, typer.Option(help="Seconds between path points.")] = 1.0,
    out: Annotated[Path, typer.Option(help=OUT_HELP)] = DEFAULT_FIG_DIR,
    name: Annotated[str, typer.Option(help="File name without extension.")] = "trajectories",
) -> None:
    """Trajectories of one trial per source and arena over the light map.

    Start: green triangles; end: yellow stars. The dynamic arena is split at the switch
    (blue crosses) into a panel per light map."""
    from hebbx.core.methods import method_label
    from hebbx.figures import Trajectory, plot_trajectories
    from hebbx.tasks.swarm import record_trial

    arenas = arena or ["circular"]
    rows = []
    for source in sources:
        genome, ctrl = _load(source, controller, profile, results)
        row = []
        for a in arenas:
            cfg = _world(a, trial_s, switch_s if a == "dynamic" else None)
            every = _steps_per(every_s, cfg.dt)
            _, rec = record_trial(ctrl, genome, cfg, seed, swarm_size, every)
            row.append(
                Trajectory(
                    f"{method_label(ctrl.kind)}, {a}", rec["pos"][0], rec["step"] * cfg.dt, cfg
                )
            )
        rows.append(row)
    _written(plot_trajectories(rows, out, name))


@figures_app.command(
    epilog="Example: hebbx figures dynamics results/adhoc/evolve/hebbian-circular-s0"
)
def dynamics(
    source: SourceArg,
    controller: ControllerOpt = None,
    profile: SourceProfileOpt = "default",
    results: SourceResultsOpt = Path("results"),
    swarm_size: SwarmSizeOpt = SWARM_SIZE,
    seed: Annotated[
        int, typer.Option(help="One seed for both trials: identical until the switch.")
    ] = 0,
    trial_s: TrialSecondsOpt = 600.0,
    switch_s: Annotated[float, typer.Option(help="Light switch time (dynamic trial).")] = 300.0,
    normalise: Annotated[
        bool, typer.Option(help="Plot c(tau)/c(0) instead of raw c(tau).")
    ] = False,
    out: Annotated[Path, typer.Option(help=OUT_HELP)] = DEFAULT_FIG_DIR,
    name: Annotated[str, typer.Option(help="File name without extension.")] = "weight_dynamics",
) -> None:
    """Weight dynamics of a Hebbian controller, static vs dynamic light.

    Weights recorded every 1 s: mean light, weight autocorrelation, across-robot weight std,
    and weight histograms at five times (0, 150, 300, 450, 600 s for 600 s trials)."""
    from hebbx.figures import plot_weight_dynamics, trial_from_records
    from hebbx.tasks.swarm import record_trial

    genome, ctrl = _load(source, controller, profile, results)
    if not ctrl.plastic:
        checks.fail(
            f"error: {source}: weight dynamics need a plastic (Hebbian) controller, "
            f"got {ctrl.kind!r}"
        )
    if not 0 < switch_s < trial_s:
        checks.fail(
            f"error: --switch-s: must lie inside the trial (0, {trial_s:g}), got {switch_s:g}"
        )
    trials = []
    for arena, switch in (("circular", None), ("dynamic", switch_s)):
        cfg = _world(arena, trial_s, switch)
        state, rec = record_trial(
            ctrl, genome, cfg, seed, swarm_size, _steps_per(1.0, cfg.dt), weights=True
        )
        trials.append(trial_from_records(rec, cfg.dt, state.weights[0].T, state.t))
    _written(
        plot_weight_dynamics(
            trials[0], trials[1], switch_s, out, name, normalise_autocorrelation=normalise
        )
    )


def _run_label(meta: dict, path: Path) -> str:
    spec = meta.get("controller", {})
    kind = spec.get("kind", path.parent.name)
    if kind == "mlp":
        return f"mlp d{spec.get('depth', 2)} w{spec.get('width', 9)}"
    return str(kind)


@figures_app.command(epilog="Example: hebbx figures curves results/adhoc/evolve/*-circular-s*")
def curves(
    runs: Annotated[
        list[Path],
        typer.Argument(
            help="Run folders or generations.parquet files; runs of the same controller are "
            "pooled into one curve."
        ),
    ],
    value: Annotated[
        str, typer.Option(help="Column to plot (best, median, mean, best_so_far).")
    ] = "best",
    out: Annotated[Path, typer.Option(help=OUT_HELP)] = DEFAULT_FIG_DIR,
    name: Annotated[str, typer.Option(help="File name without extension.")] = "learning_curves",
) -> None:
    """Learning curves over generations from stored `hebbx evolve` runs.

    Mean over runs with a 95% CI band; the max over runs per generation as dots."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from hebbx.figures import plot_learning_curves
    from hebbx.pipeline.genomes import CONFIG_KEY

    parts, counts = [], {}
    for run in runs:
        path = run / "generations.parquet" if run.is_dir() else run
        if not path.exists():
            checks.fail(f"error: no such file {path}")
        try:
            table = pq.read_table(path)
            meta = json.loads((table.schema.metadata or {}).get(CONFIG_KEY, b"{}"))
            column = table.column(value)
        except (OSError, ValueError, KeyError, pa.ArrowException) as exc:
            checks.fail(f"error: {path}: {exc}")
        method = _run_label(meta, path)
        counts[method] = counts.get(method, 0) + 1
        parts.append(
            pa.table(
                {
                    "method": [method] * table.num_rows,
                    "run": [f"{method}#{counts[method]}"] * table.num_rows,
                    "generation": table.column("generation"),
                    value: column,
                }
            )
        )
    _written(plot_learning_curves(pa.concat_tables(parts), out, name, value=value))


@app.command(
    epilog="Example: hebbx replay results/adhoc/evolve/hebbian-circular-s0 "
    "--arena dynamic --out trial.gif"
)
def replay(
    source: SourceArg,
    arena: Annotated[str, typer.Option(help="Arena preset.")] = "circular",
    controller: ControllerOpt = None,
    profile: SourceProfileOpt = "default",
    results: SourceResultsOpt = Path("results"),
    swarm_size: SwarmSizeOpt = SWARM_SIZE,
    seed: SeedOpt = 0,
    trial_s: TrialSecondsOpt = 600.0,
    switch_s: SwitchSecondsOpt = None,
    every: Annotated[int, typer.Option(min=1, help="Control steps per frame.")] = 30,
    fps: Annotated[int, typer.Option(min=1, help="Frames per second of the GIF.")] = 15,
    out: Annotated[Path, typer.Option(help="GIF file to write.")] = Path("trial.gif"),
) -> None:
    """An animated GIF of one trial: robots with heading ticks over the light map."""
    from hebbx.core.methods import method_label
    from hebbx.figures import animate_trial
    from hebbx.tasks.swarm import record_trial

    checks.seed(seed)
    checks.swarm_size(swarm_size)
    checks.out_file(out)
    cfg = _world(arena, trial_s, switch_s if arena == "dynamic" else None)
    genome, ctrl = _load(source, controller, profile, results)
    state, rec = record_trial(ctrl, genome, cfg, seed, swarm_size, every)
    title = (
        f"{method_label(ctrl.kind)}, {arena}, {swarm_size} robots, seed {seed}\n"
        f"fitness {state.fitness()[0]:.3f}"
    )
    typer.echo(f"wrote {animate_trial(rec, cfg, out, fps=fps, title=title)}")
