"""Analysis commands: stats, tables (the [[analysis]] tables of stored experiments)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

import typer

from hebbx.cli import checks, options
from hebbx.cli.app import app
from hebbx.cli.options import ProfileOpt, ResultsOpt, SkipDamagedOpt, print_store_warnings

# ----------------------------------------------------------------------------- stats / tables


def _analyses(targets: Sequence[str], profile: str, store, only: str | None = None):
    from hebbx.analysis.experiment_tables import UnknownExperiment, analyses_of
    from hebbx.spec import SpecError

    try:
        return analyses_of(targets, profile, store, only)
    except (SpecError, UnknownExperiment) as exc:
        checks.fail(str(exc))


@app.command(
    epilog="Example: hebbx stats experiments/scalability.toml --profile ci   |   "
    "hebbx stats scalability -p ci --details"
)
def stats(
    target: Annotated[str, typer.Argument(help="A spec file, or the name of a stored experiment.")],
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    analysis: Annotated[str | None, typer.Option(help="Only the analysis with this name.")] = None,
    details: Annotated[
        bool,
        typer.Option(
            "--details",
            help="Also every cell's n, mean, std "
            "and CI, and every test: Student "
            "and Welch, corrected p, Hedges "
            "g.",
        ),
    ] = False,
    skip_damaged: SkipDamagedOpt = False,
) -> None:
    """Print an experiment's analysis tables in the terminal.

    Per method and condition: mean ± std, Student and Welch t-tests corrected over the
    family the spec declares, the best in bold with its significance marker. A damaged
    stored file refuses the tables (exit code 1, the repair named), unless --skip-damaged."""

    from hebbx.analysis.experiment_tables import AnalysisError, table_of
    from hebbx.store import Store

    checks.results_dir(results)
    store = Store(results, skip_damaged=skip_damaged)
    console = options.console()
    computed = []
    for manifest, spec_analysis in _analyses([target], profile, store, analysis):
        try:
            computed.append(table_of(store, manifest, spec_analysis))
        except AnalysisError as exc:
            checks.fail(str(exc))
    for table in computed:  # each table only once all are known good
        console.print(table.to_rich())
        if details:
            for section in table.details_rich():
                console.print(section)
        for note in table.notes:
            console.print(f"note: {note}", markup=False)
    print_store_warnings(store)


def _refuse_shared_names(found, target_dir: Path) -> None:
    """Files are named by the analysis alone, so two experiments' analyses of one name would
    overwrite each other in one folder: refuse before anything is written."""
    seen: dict[str, str] = {}
    for manifest, spec_analysis in found:
        name, exp = spec_analysis["name"], manifest["experiment"]
        if seen.setdefault(name, exp) != exp:
            checks.fail(
                f"{target_dir}: analysis {name!r} is in both {seen[name]!r} and {exp!r}; their "
                "files would overwrite each other (write them with separate --out folders)"
            )


@app.command(
    epilog="Example: hebbx tables --profile ci   (every stored experiment)   |   "
    "hebbx tables experiments/scalability.toml -p ci"
)
def tables(
    targets: Annotated[
        list[str] | None,
        typer.Argument(help="Spec files or experiment names (default: all stored)."),
    ] = None,
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    out: Annotated[
        Path | None, typer.Option(help="Output directory (default: RESULTS/tables/PROFILE).")
    ] = None,
    skip_unstored: Annotated[
        bool,
        typer.Option(
            "--skip-unstored",
            help="Skip (and name) an analysis with nothing stored at this profile instead of "
            "failing; any other error still fails.",
        ),
    ] = False,
    skip_damaged: SkipDamagedOpt = False,
) -> None:
    """Write the analysis tables as Markdown and LaTeX files.

    One <name>.md and <name>.tex per [[analysis]], laid out like the paper's tables, and
    <name>.details.md / .tex with every cell's CI and every test (CIs of the mean difference
    and of Hedges' g). A table that cannot be computed has its old files removed; with
    --skip-unstored one whose experiment has nothing stored yet does not fail the command.
    A damaged stored file refuses every table before any file is written or removed (exit
    code 1, the repair named), unless --skip-damaged."""
    from hebbx.analysis.experiment_tables import (
        AnalysisError,
        NothingStored,
        remove_stale,
        table_of,
    )
    from hebbx.store import Store

    checks.results_dir(results)
    checks.out_dir(out)
    store = Store(results, skip_damaged=skip_damaged)
    target_dir = out or results / "tables" / profile
    failed = False
    found = _analyses(targets or [], profile, store)
    _refuse_shared_names(found, target_dir)
    computed = []  # every table first: damage found half-way must leave the files as they are
    for manifest, spec_analysis in found:
        try:
            computed.append((spec_analysis, table_of(store, manifest, spec_analysis)))
        except AnalysisError as exc:
            computed.append((spec_analysis, exc))
    for spec_analysis, table in computed:
        if isinstance(table, AnalysisError):
            skipped = skip_unstored and isinstance(table, NothingStored)
            typer.echo(f"skipped: {table}" if skipped else str(table), err=True)
            for stale in remove_stale(target_dir, spec_analysis["name"]):
                typer.echo(f"removed stale {stale}", err=True)
            failed = failed or not skipped
            continue
        typer.echo("\n".join(map(str, table.write(target_dir))))
        for note in table.notes:
            typer.echo(f"note: {note}", err=True)
    print_store_warnings(store)
    if failed:
        raise typer.Exit(1)
