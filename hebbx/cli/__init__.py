"""The `hebbx` command line. Each submodule registers its commands on `app`."""

import typer

app = typer.Typer(
    help="hebbx: evolve Hebbian swarm controllers, run the paper's experiments, get its tables.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Command modules register themselves on import (help lists them in this order).
from hebbx.cli import (  # noqa: E402,F401
    core_commands,
    figure_commands,
    paper_commands,
    run_commands,
)
