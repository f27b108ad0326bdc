"""Options and helpers that several experiment commands share."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

import typer

from hebbx.cli import checks

RESULTS_HELP = "The results store (a directory)."
ProfileOpt = Annotated[
    str,
    typer.Option(
        "--profile",
        "-p",
        help="Profile to use: a "
        "[profiles.NAME] table of the spec, or 'default' "
        "for the spec as written.",
    ),
]
ResultsOpt = Annotated[Path, typer.Option("--results", help=RESULTS_HELP)]
PIPED_WIDTH = 100_000  # columns when not on a terminal: a table is only as wide as its cells
LISTED_JOBS = 40  # rows of a job table unless --all: 100 000 rows take rich minutes
SkipDamagedOpt = Annotated[
    bool,
    typer.Option(
        "--skip-damaged",
        help="Leave out the jobs of damaged stored files (named on stderr and in each "
        "table's notes) instead of refusing with exit code 1; `hebbx run SPEC --verify` "
        "repairs them.",
    ),
]
# The options of the commands that run a controller from a source (simulate, figures, replay)
SourceProfileOpt = Annotated[
    str, typer.Option("--profile", "-p", help="Store profile for best:/run: sources.")
]
SourceResultsOpt = Annotated[Path, typer.Option(help="The results store for best:/run: sources.")]
ControllerOpt = Annotated[
    str | None, typer.Option(help="Controller kind; read from the run's metadata when omitted.")
]
SwarmSizeOpt = Annotated[int, typer.Option(min=1, help="Robots in the swarm.")]
SeedOpt = Annotated[int, typer.Option(help="The root seed (every random draw derives from it).")]
TrialSecondsOpt = Annotated[float, typer.Option(help="Trial length in seconds.")]
SwitchSecondsOpt = Annotated[
    float | None,
    typer.Option(help="Dynamic arena: time of the light switch (default: the preset's 300 s)."),
]
AllJobsOpt = Annotated[
    bool, typer.Option("--all", help=f"List every job, not only the first {LISTED_JOBS}.")
]


def load_specs_or_fail(paths: Sequence[Path], profile: str, follow: bool = False) -> list:
    from hebbx.pipeline.experiments import load_specs
    from hebbx.spec import SpecError

    try:
        return load_specs(paths, profile, follow)
    except SpecError as exc:
        checks.fail(str(exc))


def console():
    """A rich Console for tables: the terminal's width on a terminal; piped (``| grep``, a
    file), as wide as the tables are, so that no name is cut to fit 80 columns (COLUMNS,
    when set, still decides)."""
    import os

    from rich.console import Console

    out = Console()
    if out.is_terminal or "COLUMNS" in os.environ:
        return out
    return Console(width=PIPED_WIDTH)


def print_store_warnings(store) -> None:
    """The store's problems (damaged files set aside, ...), once each, on stderr."""
    for problem in dict.fromkeys(store.problems):
        typer.echo(f"warning: {problem}", err=True)
