"""Genomes and their controllers from wherever hebbx keeps them: a store reference, a run
folder or generations table of `hebbx evolve`, a .npy or .json genome file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from hebbx.spec import Problem, parse_reference, resolve_reference
from hebbx.store import Store

# The parquet metadata key under which `hebbx evolve` keeps the run's config.
CONFIG_KEY = b"hebbx.config"


def load_genome(
    source: str,
    controller: str | None,
    profile: str = "default",
    results: str | Path | Store = Path("results"),
) -> tuple[np.ndarray, dict]:
    """(genome, controller spec). A generations table gives its best genome over all
    generations; its metadata names the controller. A store reference
    ("best:evolution/hebbian", "run:evolution/hebbian/3") is resolved in `results` under
    `profile`, exactly as retest specs resolve it."""
    if source.startswith(("best:", "run:")):
        return stored_genome(results, source, profile)
    path = Path(source)
    if path.is_dir():
        path = path / "generations.parquet"
    if not path.exists():
        raise FileNotFoundError(f"no such file {path}")
    if path.suffix == ".parquet":
        table = pq.read_table(path)
        best = int(np.argmax(table.column("best").to_numpy()))
        genome = np.asarray(table.column("best_genome")[best].as_py(), dtype=np.float64)
        meta = table.schema.metadata or {}
        spec = json.loads(meta[CONFIG_KEY])["controller"] if CONFIG_KEY in meta else None
    elif path.suffix == ".npy":
        try:
            genome, spec = np.load(path).astype(np.float64).ravel(), None
        except (EOFError, ValueError) as exc:  # numpy's EOFError: an empty file
            raise ValueError(f"not a .npy genome file ({exc or 'empty'})") from None
    elif path.suffix == ".json":
        data = json.loads(path.read_text())
        genome = np.asarray(data["genome"] if isinstance(data, dict) else data, dtype=float)
        spec = data.get("controller") if isinstance(data, dict) else None
    else:
        raise ValueError(f"unknown genome format {path.suffix!r} (parquet, npy or json)")
    if controller is not None:
        spec = {"kind": controller}
    if spec is None:
        raise ValueError("the source does not name its controller: pass --controller")
    return genome, spec


def stored_genome(
    store: str | Path | Store, reference: str, profile: str = "default"
) -> tuple[np.ndarray, dict]:
    """(genome, controller spec) of a store reference, as a retest spec resolves it.
    Raises ValueError when the reference is malformed, missing or not finished."""
    store = store if isinstance(store, Store) else Store(store)
    try:
        spec, genome, _ = resolve_reference(parse_reference(reference), profile, store)
    except Problem as problem:
        raise ValueError(problem.message) from None
    return np.asarray(genome, dtype=np.float64), spec
