"""The Typer application the command modules register on (apart from hebbx.cli, so that
they import it without importing the package that imports them)."""

import typer

app = typer.Typer(
    help="hebbx: evolve Hebbian swarm controllers, run the paper's experiments, get its tables.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
