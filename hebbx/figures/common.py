"""Shared figure plumbing: Agg-only figures (no pyplot state), saving, method colours
(from the table of methods, hebbx/core/methods.py)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from hebbx.core.methods import BY_KEY, FALLBACK_COLOURS, MARL_BASELINE_COLOUR, method_key

DEFAULT_OUT = Path("results/figures")
FORMATS = ("png", "pdf")


def method_colours(names: Sequence[str], marl: bool = False) -> dict[str, str]:
    """A colour per name: the paper's where known, then distinct fallbacks in order."""
    colours, spare = {}, iter(FALLBACK_COLOURS * (len(names) // len(FALLBACK_COLOURS) + 1))
    for name in names:
        key = method_key(name)
        if marl and key == "baseline":
            colours[name] = MARL_BASELINE_COLOUR
        elif key in BY_KEY:
            colours[name] = BY_KEY[key].colour
        else:
            colours[name] = next(spare)
    return colours


def new_figure(width: float, height: float) -> Figure:
    """A figure bound to no GUI backend and no global pyplot state."""
    return Figure(figsize=(width, height), layout="constrained")


def save(
    fig: Figure, out_dir: str | Path, name: str, formats: Sequence[str] = FORMATS, dpi: int = 150
) -> list[Path]:
    """Write fig as out_dir/name.<fmt> for each format; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = out / f"{name}.{fmt}"
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths


def unique_in_order(values) -> list:
    seen: dict = {}
    for v in values:
        seen.setdefault(v, None)
    return list(seen)


def column(table, name: str) -> np.ndarray:
    """A column of a pyarrow table (or a dict of arrays) as numpy, with a clear error."""
    names = table.column_names if hasattr(table, "column_names") else list(table)
    if name not in names:
        raise ValueError(f"table: missing column {name!r} (has {sorted(names)})")
    if hasattr(table, "column_names"):
        return np.asarray(table.column(name).to_numpy())
    return np.asarray(table[name])
