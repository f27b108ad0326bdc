"""Fitness against swarm size: hebbx's cells beside the paper's (its Scalability table drawn
as the paper's own plot of it)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from hebbx.core.methods import method_label
from hebbx.figures.common import DEFAULT_OUT, method_colours, new_figure, save

# (sizes, means, CI lows, CI highs) of one method
Cells = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def plot_fitness_by_size(
    readings: Mapping[str, Mapping[str, Cells]],
    paper: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    out_dir: str | Path = DEFAULT_OUT,
    name: str = "scalability_by_size",
    methods: Sequence[str] | None = None,
) -> list[Path]:
    """One panel per reading (a stored profile): each method's mean fitness per swarm size
    with its 95% interval (solid, error bars), the paper's mean +- STD (dashed, hollow)."""
    order = (
        list(methods) if methods else list(dict.fromkeys(m for r in readings.values() for m in r))
    )
    colours = method_colours(order)
    fig = new_figure(4.4 * len(readings), 3.6)
    axes = fig.subplots(1, len(readings), squeeze=False, sharey=True)[0]
    for ax, (label, cells) in zip(axes, readings.items(), strict=True):
        for method in order:
            colour = colours[method]
            if method in cells:
                sizes, means, lows, highs = cells[method]
                ax.errorbar(
                    sizes, means, yerr=[means - lows, highs - means], color=colour, marker="o",
                    ms=4, capsize=3, label=f"{method_label(method)} (hebbx)",
                )  # fmt: skip
            if method in paper:
                sizes, means, stds = paper[method]
                ax.errorbar(
                    sizes, means, yerr=stds, color=colour, marker="o", ms=4, mfc="none",
                    ls="--", capsize=2, alpha=0.8, label=f"{method_label(method)} (paper)",
                )  # fmt: skip
        ax.set_xscale("log")
        ax.set_xticks([10, 20, 50, 100], labels=["10", "20", "50", "100"])
        ax.set_xlabel("robots")
        ax.set_title(f"hebbx `{label}` (solid, 95% CI) and the paper (dashed, STD)", fontsize=9)
    axes[0].set_ylabel("fitness (sighted)")
    axes[-1].legend(fontsize=6, ncol=2, loc="best")
    return save(fig, out_dir, name)
