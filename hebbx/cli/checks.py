"""Checks of command-line input, each failing as one line ``what: problem`` with exit code 2
before anything is computed or written."""

from __future__ import annotations

import math
from pathlib import Path
from typing import NoReturn

import typer

MAX_SWARM = 100_000  # robots in one world: far beyond the paper's 1000, still fits memory
MAX_SEED = 2**63 - 1


def fail(message: str, code: int = 2) -> NoReturn:
    """The one way a command stops on bad input (2) or an unusable store (1)."""
    typer.echo(message, err=True)
    raise typer.Exit(code)


def seed(value: int, option: str = "--seed") -> int:
    if not 0 <= value <= MAX_SEED:
        fail(f"{option}: must be between 0 and 2**63 - 1, not {value}")
    return value


def swarm_size(value: int, option: str = "--swarm-size") -> int:
    if not 1 <= value <= MAX_SWARM:
        fail(f"{option}: must be between 1 and {MAX_SWARM} robots, not {value}")
    return value


def seconds(value: float | None, option: str) -> float | None:
    if value is not None and not (math.isfinite(value) and value > 0):
        fail(f"{option}: must be a finite number of seconds > 0, not {value}")
    return value


def results_dir(path: Path, option: str = "--results") -> Path:
    if path.exists() and not path.is_dir():
        fail(f"{option}: {path} is not a directory")
    return path


def out_dir(path: Path | None, option: str = "--out") -> Path | None:
    if path is not None and path.exists() and not path.is_dir():
        fail(f"{option}: {path} exists and is not a directory")
    return path


def out_file(path: Path, option: str = "--out") -> Path:
    if path.is_dir():
        fail(f"{option}: {path} is a directory, not a file")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        fail(f"{option}: {parent} is not a directory")
    return path


def controller(spec: dict, what: str):
    """A Controller from its spec; an unknown kind or option is the user's input error."""
    from hebbx.tasks.swarm import controller_from

    try:
        return controller_from(spec)
    except TypeError as exc:  # an option the controller does not take
        bad = str(exc).split("argument")[-1].strip(" '\"")
        fail(f"{what}: controller option {bad!r} does not exist for kind {spec.get('kind')!r}")
    except (ValueError, KeyError) as exc:
        fail(f"{what}: {exc}")


def genome(values, ctrl, what: str):
    """The genome as float64, checked against the controller: its length, finite values."""
    import numpy as np

    try:
        arr = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        fail(f"{what}: genome: not a list of numbers")
    if arr.size != ctrl.genome_size:
        fail(f"{what}: genome: {arr.size} values, but {ctrl.kind} needs {ctrl.genome_size}")
    if not np.all(np.isfinite(arr)):
        fail(f"{what}: genome: {int(np.sum(~np.isfinite(arr)))} values are NaN or infinite")
    return arr


def load(source: str, controller_kind: str | None, profile: str, results: Path):
    """(genome, controller) from any SOURCE `hebbx simulate` takes, fully checked."""
    from hebbx.pipeline.genomes import load_genome

    try:
        values, spec = load_genome(source, controller_kind, profile, results)
    except (ValueError, FileNotFoundError, KeyError, TypeError, OSError) as exc:
        fail(f"{source}: {exc}")
    ctrl = controller(spec, source)
    return genome(values, ctrl, source), ctrl


def world(spec: dict):
    from hebbx.tasks.swarm import world_from

    try:
        return world_from(spec)
    except (ValueError, TypeError) as exc:
        text = str(exc)
        if text.startswith("trial_s: "):  # the option's name, as the user typed it
            text = "--trial-s: " + text[len("trial_s: ") :]
        fail(text)


def stored_profile(results: Path, profile: str) -> None:
    """The store holds experiments in ``profile`` (else reading it yields nothing)."""
    from hebbx.store import Store

    results_dir(results)
    have = sorted({p for _e, p in Store(results).experiments()})
    if profile not in have:
        fail(
            f"--profile: no stored experiments in profile {profile!r} in {results} "
            f"(have: {', '.join(have) or 'none'})"
        )
