"""`hebbx figures paper`: every figure of the paper from the experiments in the store."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hebbx.cli.figure_commands import figures_app


@figures_app.command(epilog="Example: hebbx figures paper --profile ci")
def paper(
    profile: Annotated[str, typer.Option("--profile", "-p", help="Store profile to read.")]
    = "default",
    results: Annotated[Path, typer.Option(help="The results store.")] = Path("results"),
    out: Annotated[Path | None, typer.Option(
        help="Output directory (default: RESULTS/figures/PROFILE).")] = None,
    trial_s: Annotated[float | None, typer.Option(
        help="Length of the re-simulated trials (trajectories, dynamics); default 600 s.")]
    = None,
) -> None:
    """Learning curves, architecture grid, trajectories of the best controllers, weight
    dynamics, light maps, reality-gap bars and MARL curves, from the stored experiments."""
    from hebbx.figures.paper import paper_figures
    from hebbx.store import Store

    out_dir = out if out is not None else results / "figures" / profile
    for path in paper_figures(Store(results), profile, out_dir, trial_s, echo=typer.echo):
        typer.echo(f"wrote {path}")
