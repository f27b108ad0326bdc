"""`hebbx figures paper`: every figure of the paper from the experiments in the store."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hebbx.cli import checks
from hebbx.cli.app import app
from hebbx.cli.figure_commands import figures_app


@figures_app.command(epilog="Example: hebbx figures paper --profile ci")
def paper(
    profile: Annotated[
        str, typer.Option("--profile", "-p", help="Store profile to read.")
    ] = "default",
    results: Annotated[Path, typer.Option(help="The results store.")] = Path("results"),
    out: Annotated[
        Path | None, typer.Option(help="Output directory (default: RESULTS/figures/PROFILE).")
    ] = None,
    trial_s: Annotated[
        float | None,
        typer.Option(
            help="Length of the re-simulated trials (trajectories, dynamics); default 600 s."
        ),
    ] = None,
) -> None:
    """Learning curves, architecture grid, trajectories of the best controllers, weight
    dynamics, light maps, reality-gap bars and MARL curves, from the stored experiments."""
    checks.seconds(trial_s, "--trial-s")
    checks.out_dir(out)
    checks.stored_profile(results, profile)  # else only figures of nothing get drawn
    from hebbx.core.atomic import staged_dir
    from hebbx.figures.paper import paper_figures
    from hebbx.store import Store

    out_dir = out if out is not None else results / "figures" / profile
    with staged_dir(out_dir) as stage:  # a damaged store found half-way writes no figure
        paths = paper_figures(Store(results), profile, stage, trial_s, echo=typer.echo)
    for path in paths:
        typer.echo(f"wrote {out_dir / path.relative_to(stage)}")


@app.command(
    epilog="Example: hebbx report --profile paper-code --profile paper --results "
    "results/published --readme docs/reproduction.md"
)
def report(
    profile: Annotated[
        list[str] | None,
        typer.Option(
            "--profile", "-p", help="Store profile to read; repeat to set several side by side."
        ),
    ] = None,
    results: Annotated[Path, typer.Option(help="The results store.")] = Path("results"),
    values: Annotated[
        Path | None, typer.Option(help="The paper's numbers (default: hebbx/paper_values.toml).")
    ] = None,
    claims: Annotated[
        Path | None,
        typer.Option(help="The paper's claims (default: hebbx/paper_claims.toml)."),
    ] = None,
    readme: Annotated[
        Path | None,
        typer.Option(help="Rewrite this file's paper-vs-hebbx section (else print it)."),
    ] = None,
    column: Annotated[
        list[str] | None,
        typer.Option(
            help="A further column: PROFILE:EXPERIMENT=SOURCE/ANALYSIS reads the paper's "
            "EXPERIMENT table (and its claims) from SOURCE's [[analysis]] ANALYSIS, e.g. "
            "paper:scalability=scalability_start/scalability_linear; repeatable."
        ),
    ] = None,
) -> None:
    """The paper's swarm tables beside hebbx's numbers from the store, and whether each of
    the paper's claims of significance reproduces, for the README."""
    from hebbx.analysis.report import (
        PAPER_CLAIMS,
        PAPER_VALUES,
        paper_vs_hebbx,
        parse_column,
        update_readme,
    )

    try:
        columns = [parse_column(p) for p in (profile or ([] if column else ["paper"]))]
        columns += [parse_column(c) for c in column or []]
    except ValueError as exc:
        checks.fail(str(exc))
    for c in columns:
        checks.stored_profile(results, c.profile)  # else a table of dashes would be written
    from hebbx.store import Store

    try:
        text = paper_vs_hebbx(
            Store(results), columns, values or PAPER_VALUES, claims or PAPER_CLAIMS, readme
        )
        if readme is None:
            typer.echo(text)
        else:
            update_readme(readme, text)
            typer.echo(f"updated {readme}")
    except (OSError, ValueError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None


@app.command(epilog="Example: hebbx study --profile paper --results results/published")
def study(
    experiment: Annotated[
        str, typer.Argument(help="The study's retest experiment.")
    ] = "reproduction_retest",
    profile: Annotated[
        str, typer.Option("--profile", "-p", help="Store profile to read.")
    ] = "paper",
    results: Annotated[Path, typer.Option(help="The results store.")] = Path("results"),
    reference: Annotated[str, typer.Option(help="The arm the others are tested against.")] = "text",
    by: Annotated[
        str | None,
        typer.Option(
            help="Also group the runs by a world field their arm ran under "
            "(e.g. world.quantise) and test the groups."
        ),
    ] = None,
    arm: Annotated[
        list[str] | None,
        typer.Option(
            help="Only this arm (repeat for several); the users-against-ignorers table then "
            "counts only their runs."
        ),
    ] = None,
    where: Annotated[
        list[str] | None,
        typer.Option(
            help="Only the trials with this label of another axis, AXIS=LABEL (e.g. "
            "world.start=linear in evolution_runs_start); repeat for several labels or axes."
        ),
    ] = None,
) -> None:
    """The reproduction study per arm: F(20), F(100), F(100)/F(20) and blind - sighted at 100
    robots, each run's best controller as the unit, tested against the reference arm."""
    checks.stored_profile(results, profile)
    from hebbx.analysis.study import summary_markdown
    from hebbx.store import Store

    if by is not None and not by.startswith("world."):
        checks.fail(f"--by: {by!r}: must name a world field, like world.quantise")
    only: dict[str, list[str]] = {}
    for item in where or []:
        axis, eq, label = item.partition("=")
        if not (eq and axis and label):
            checks.fail(f"--where: {item!r}: must be AXIS=LABEL, like world.start=linear")
        only.setdefault(axis, []).append(label)
    if by is not None and only:
        checks.fail("--by and --where: give one (--by groups every stored trial)")
    from hebbx.analysis.study import by_factor_markdown

    try:
        typer.echo(
            summary_markdown(
                Store(results), experiment, profile, reference, arms=arm, where=only or None
            )
        )
        if by is not None:
            typer.echo("")
            typer.echo(by_factor_markdown(Store(results), experiment, profile, by[6:]))
    except ValueError as exc:
        checks.fail(str(exc))
