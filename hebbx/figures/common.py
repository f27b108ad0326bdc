"""Shared figure plumbing: Agg-only figures (no pyplot state), saving, method colours."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

DEFAULT_OUT = Path("results/figures")
FORMATS = ("png", "pdf")

# The paper's colours where it names them (Hebbian blue, Baseline orange; MARL figure:
# MADDPG yellow, MATD3 green, Baseline grey); the rest chosen to stay distinct.
_METHOD_STYLE = {
    "hebbian": ("Hebbian", "#1f77b4"),
    "baseline": ("Baseline", "#ff7f0e"),
    "baseline_a": ("Baseline-A", "#8c564b"),
    "baseline_reservoir": ("Baseline (reservoir)", "#ffbb78"),
    "baseline_a_reservoir": ("Baseline-A (reservoir)", "#c49c94"),
    "recurrent": ("Recurrent", "#9467bd"),
    "hebbian_1": ("Hebbian-1", "#17becf"),
    "maddpg": ("MADDPG", "#e6b400"),
    "matd3": ("MATD3", "#2ca02c"),
}
_FALLBACK = ("#d62728", "#e377c2", "#7f7f7f", "#bcbd22", "#393b79", "#637939")
MARL_BASELINE_COLOUR = "#7f7f7f"


def method_key(name: str) -> str:
    return str(name).strip().lower().replace("-", "_").replace(" ", "_")


def method_label(name: str) -> str:
    """Paper spelling of a method name ('baseline_a' -> 'Baseline-A'); others unchanged."""
    style = _METHOD_STYLE.get(method_key(name))
    return style[0] if style else str(name)


def method_colours(names: Sequence[str], marl: bool = False) -> dict[str, str]:
    """A colour per name: the paper's where known, then distinct fallbacks in order."""
    colours, spare = {}, iter(_FALLBACK * (len(names) // len(_FALLBACK) + 1))
    for name in names:
        key = method_key(name)
        if marl and key == "baseline":
            colours[name] = MARL_BASELINE_COLOUR
        elif key in _METHOD_STYLE:
            colours[name] = _METHOD_STYLE[key][1]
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
