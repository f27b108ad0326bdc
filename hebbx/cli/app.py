"""The Typer application the command modules register on (apart from hebbx.cli, so that
they import it without importing the package that imports them)."""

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
