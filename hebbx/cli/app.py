"""The Typer application the command modules register on (apart from hebbx.cli, so that
they import it without importing the package that imports them)."""

from typing import Annotated

import typer
from typer.core import TyperGroup


class _Commands(TyperGroup):
    """Every command's damaged-store refusal, said the one way: a line per damaged file
    (naming it and the repair), exit code 1 (a bad input is 2)."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except Exception as exc:
            # imported only now: it imports pyarrow, which `hebbx --help` need not load
            from hebbx.store.damage import DamagedData

            if not isinstance(exc, DamagedData):
                raise
            for line in exc.lines:
                typer.echo(line, err=True)
            raise typer.Exit(1) from None


app = typer.Typer(
    cls=_Commands,
    help="hebbx: evolve Hebbian swarm controllers, run the paper's experiments, get its tables.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _print_version(value: bool) -> None:
    if value:
        import hebbx
        from hebbx.runner.versions import git_commit

        typer.echo(f"hebbx {hebbx.__version__} (commit {git_commit() or 'unknown'})")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            is_eager=True,
            callback=_print_version,
            help="Print hebbx's version and the commit of its code, and exit.",
        ),
    ] = False,
) -> None:
    """hebbx: evolve Hebbian swarm controllers, run the paper's experiments, get its tables."""
