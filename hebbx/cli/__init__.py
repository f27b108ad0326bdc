"""The `hebbx` command line. Each submodule registers its commands on `app`; each command is
argument checks, one library call (hebbx.faces.api and the modules under it) and printing."""

# Command modules register themselves on import (help lists them in this order).
from hebbx.cli import (  # noqa: F401
    core_commands,
    figure_commands,
    paper_commands,
    run_commands,
    stats_commands,
    store_commands,
)
from hebbx.cli.app import app

__all__ = ["app"]
