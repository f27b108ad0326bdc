"""Reality-gap bars (paper Fig. "res_real" b): fitness per method, mean +- std.

Simulated repetitions are light hatched bars; real-robot values, where given, are solid dark
bars beside them, like the paper's. hebbx has no robots, so `real` is optional input.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.patches import Patch

from hebbx.core.methods import method_label
from hebbx.figures.common import (
    DEFAULT_OUT,
    column,
    method_colours,
    new_figure,
    save,
    unique_in_order,
)


def group_values(
    table, value: str = "fitness", method_col: str = "method", methods: Sequence[str] | None = None
) -> dict[str, np.ndarray]:
    """{method: values} from a long-form table, in `methods` order or first appearance."""
    meths, vals = column(table, method_col), column(table, value).astype(np.float64)
    order = list(methods) if methods else unique_in_order(meths.tolist())
    out = {}
    for m in order:
        sel = meths == m
        if not sel.any():
            raise ValueError(f"methods: {m!r} has no rows in the table")
        out[m] = vals[sel]
    return out


def plot_reality_gap(
    table,
    out_dir: str | Path = DEFAULT_OUT,
    name: str = "reality_gap",
    value: str = "fitness",
    method_col: str = "method",
    methods: Sequence[str] | None = None,
    real: Mapping[str, Sequence[float]] | None = None,
) -> list[Path]:
    """Bars of mean fitness +- std (ddof 1) per method over the simulated repetitions
    (table: method, `value`), and beside them the real-robot runs if `real` gives them."""
    sim = group_values(table, value, method_col, methods)
    colours = method_colours(list(sim))
    fig = new_figure(1.2 * len(sim) + 2.0, 3.4)
    ax = fig.add_subplot()
    x = np.arange(len(sim))
    width = 0.38 if real else 0.6
    n_real = 0
    for i, (m, v) in enumerate(sim.items()):
        sd = v.std(ddof=1) if v.size > 1 else 0.0
        ax.bar(
            x[i] - (width / 2 if real else 0),
            v.mean(),
            width,
            yerr=sd,
            capsize=3,
            color=colours[m],
            alpha=0.45,
            hatch="//",
            edgecolor=colours[m],
        )
        if real and m in real:
            r = np.asarray(real[m], dtype=np.float64)
            rsd = r.std(ddof=1) if r.size > 1 else 0.0
            ax.bar(
                x[i] + width / 2,
                r.mean(),
                width,
                yerr=rsd,
                capsize=3,
                color=colours[m],
                edgecolor="k",
                linewidth=0.5,
            )
            n_real = max(n_real, r.size)
    ax.set_xticks(x, [method_label(m) for m in sim])
    ax.set_ylabel("fitness (mean ± std)")
    ax.set_title("Reality-gap arena (8 x 8 m, 10 robots)", fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    # neutral legend patches: the bars' colours are the methods'
    n_sim = max(v.size for v in sim.values())
    handles = [
        Patch(
            facecolor="#bbbbbb", edgecolor="#777777", hatch="//", label=f"simulation (N = {n_sim})"
        )
    ]
    if n_real:
        handles.append(
            Patch(facecolor="#555555", edgecolor="k", label=f"real robots (N = {n_real})")
        )
    ax.legend(handles=handles, fontsize=8)
    return save(fig, out_dir, name)
