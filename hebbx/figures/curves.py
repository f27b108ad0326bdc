"""Learning curves: over generations per method (paper Fig. "Results b"), the architecture
grid as a panel of them, and MARL returns over timesteps (paper Fig. "MARL").

Inputs are long-form tables (pyarrow tables, or dicts of equal-length arrays), one row per
(group, run, x). A band is the 95% confidence interval of the mean over runs,
mean +- t_{0.975, n-1} * s / sqrt(n) (Student t, s the sample std with ddof 1); with fewer
than two runs at an x there is no band.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator
from scipy import stats

from hebbx.core.methods import method_label
from hebbx.figures.common import (
    DEFAULT_OUT,
    column,
    method_colours,
    new_figure,
    save,
    unique_in_order,
)


@dataclass(frozen=True)
class CurveStats:
    x: np.ndarray  # (X,)
    mean: np.ndarray  # (X,) mean over the runs present at x
    lo: np.ndarray  # (X,) lower 95% CI bound (NaN where n < 2)
    hi: np.ndarray
    n: np.ndarray  # (X,) runs present at x
    best: np.ndarray  # (X,) generations: max over runs; MARL: the best run's curve


def mean_ci(values: np.ndarray, confidence: float = 0.95):
    """Column-wise mean, CI bounds and count of a (runs, X) array with NaN for missing."""
    values = np.asarray(values, dtype=np.float64)
    present = ~np.isnan(values)
    n = present.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.nansum(values, axis=0) / np.maximum(n, 1), np.nan)
        dev = np.where(present, values - mean, 0.0)
        sd = np.sqrt((dev**2).sum(axis=0) / (n - 1))
        half = stats.t.ppf(0.5 + confidence / 2, n - 1) * sd / np.sqrt(n)
    half = np.where(n >= 2, half, np.nan)
    return mean, mean - half, mean + half, n


def _pivot(runs: np.ndarray, xs: np.ndarray, ys: np.ndarray, what: str):
    """(run ids, x grid, values[run, x]) with NaN where a run lacks an x."""
    run_ids = unique_in_order(runs.tolist())
    grid = np.unique(xs)
    out = np.full((len(run_ids), grid.size), np.nan)
    seen = np.zeros_like(out, dtype=bool)
    row = {r: i for i, r in enumerate(run_ids)}
    cols = np.searchsorted(grid, xs)
    for r, c, y in zip(runs.tolist(), cols, ys, strict=True):
        i = row[r]
        if seen[i, c]:
            raise ValueError(f"{what}: run {r!r} has two rows at x = {grid[c]}")
        seen[i, c] = True
        out[i, c] = y
    return run_ids, grid, out


def generation_curves(
    table,
    value: str = "best",
    group_col: str = "method",
    run_col: str = "run",
    x_col: str = "generation",
    confidence: float = 0.95,
) -> dict[str, CurveStats]:
    """Per group: mean over runs of `value` per generation with its CI, and the max over runs
    per generation (the paper's dots)."""
    groups, runs = column(table, group_col), column(table, run_col)
    xs, ys = column(table, x_col), column(table, value).astype(np.float64)
    curves = {}
    for g in unique_in_order(groups.tolist()):
        sel = groups == g
        _, grid, vals = _pivot(runs[sel], xs[sel], ys[sel], f"group {g!r}")
        mean, lo, hi, n = mean_ci(vals, confidence)
        curves[g] = CurveStats(grid, mean, lo, hi, n, np.nanmax(vals, axis=0))
    return curves


def draw_curves(
    ax,
    curves: dict[str, CurveStats],
    colours: dict[str, str],
    labels: dict[str, str] | None = None,
    best: str = "dots",
) -> None:
    """Mean lines, CI bands, and best as dots (generations) or a dotted line (MARL)."""
    for name, c in curves.items():
        colour = colours[name]
        label = (labels or {}).get(name, name)
        ax.plot(c.x, c.mean, color=colour, lw=1.6, label=label)
        ax.fill_between(c.x, c.lo, c.hi, color=colour, alpha=0.25, lw=0)
        if best == "dots":
            ax.plot(c.x, c.best, ".", color=colour, ms=3.5)
        else:
            ax.plot(c.x, c.best, ":", color=colour, lw=1.3)
    ax.grid(alpha=0.3)


def _ordered(curves: dict, order: Sequence[str] | None) -> dict:
    if order is None:
        return curves
    missing = [m for m in order if m not in curves]
    if missing:
        raise ValueError(f"methods: {missing} not in the table (has {list(curves)})")
    return {m: curves[m] for m in order}


def plot_learning_curves(
    table,
    out_dir: str | Path = DEFAULT_OUT,
    name: str = "learning_curves",
    value: str = "best",
    method_col: str = "method",
    run_col: str = "run",
    methods: Sequence[str] | None = None,
    title: str | None = None,
    ylim: tuple[float, float] | None = None,
) -> list[Path]:
    """Fitness over generations per method: mean over runs (line) with 95% CI (band), max
    over runs per generation (dots). Table columns: method, run, generation, `value`.
    `ylim` bounds the axis (swarm fitness lives in [0, 1]; with few runs the t band is wide)."""
    curves = _ordered(generation_curves(table, value, method_col, run_col), methods)
    fig = new_figure(5.0, 3.6)
    ax = fig.add_subplot()
    draw_curves(ax, curves, method_colours(list(curves)), {m: method_label(m) for m in curves})
    n_runs = max(int(c.n.max()) for c in curves.values())
    ax.set_xlabel("generation")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("fitness")
    ax.set_title(
        title or f"Learning curves (mean, 95% CI, N_runs = {n_runs}; dots: best)", fontsize=9
    )
    ax.legend(fontsize=8, loc="lower right")
    if ylim is not None:
        ax.set_ylim(*ylim)
    return save(fig, out_dir, name)


def plot_architecture_grid(
    table,
    out_dir: str | Path = DEFAULT_OUT,
    name: str = "architecture_grid",
    value: str = "best",
    depth_col: str = "depth",
    width_col: str = "width",
    run_col: str = "run",
    ylim: tuple[float, float] | None = None,
) -> list[Path]:
    """One panel per depth (hidden layers), a curve per width (paper Appendix "Neural
    architecture design"). Table columns: depth, width, run, generation, `value`."""
    depths = column(table, depth_col)
    widths = column(table, width_col)
    runs = column(table, run_col)
    depth_values = sorted(unique_in_order(depths.tolist()))
    width_values = sorted(unique_in_order(widths.tolist()))
    palette = dict(
        zip(
            width_values,
            ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02") * 4,
            strict=False,
        )
    )
    fig = new_figure(3.3 * len(depth_values), 3.3)
    axes = fig.subplots(1, len(depth_values), sharey=True, squeeze=False)[0]
    for ax, depth in zip(axes, depth_values, strict=True):
        sel = depths == depth
        sub = {
            "group": widths[sel].astype(str),
            "run": runs[sel],
            "generation": column(table, "generation")[sel],
            value: column(table, value)[sel],
        }
        curves = generation_curves(sub, value, "group", "run")
        curves = {str(w): curves[str(w)] for w in width_values if str(w) in curves}
        draw_curves(
            ax,
            curves,
            {str(w): palette[w] for w in width_values},
            {str(w): f"width {w}" for w in width_values},
        )
        ax.set_title(f"{depth}-Layer", fontsize=10)
        ax.set_xlabel("generation")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.legend(fontsize=8, loc="lower right")
    axes[0].set_ylabel("fitness")
    if ylim is not None:
        axes[0].set_ylim(*ylim)  # shared by every panel
    return save(fig, out_dir, name)


def _rolling_mean(y: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or y.size < window:
        return y
    kernel = np.ones(window) / window
    head = np.cumsum(y[: window - 1]) / np.arange(1, window)  # partial windows at the start
    return np.concatenate([head, np.convolve(y, kernel, mode="valid")])


def step_curves(
    table,
    value: str = "episode_return",
    x_col: str = "step",
    run_col: str = "run",
    points: int = 200,
    smooth: int = 1,
    confidence: float = 0.95,
) -> CurveStats:
    """Mean over runs of `value` against `x_col` on a common grid of `points` steps.

    Each run is linearly interpolated within its own first..last step (NaN outside), after an
    optional trailing rolling mean over `smooth` rows. `best` is the curve of the run with the
    highest final value (the paper's dotted "best-performing controller")."""
    runs, xs = column(table, run_col), column(table, x_col).astype(np.float64)
    ys = column(table, value).astype(np.float64)
    run_ids = unique_in_order(runs.tolist())
    grid = np.linspace(xs.min(), xs.max(), points)
    vals = np.full((len(run_ids), points), np.nan)
    finals = np.empty(len(run_ids))
    for i, r in enumerate(run_ids):
        sel = runs == r
        order = np.argsort(xs[sel], kind="stable")
        rx, ry = xs[sel][order], _rolling_mean(ys[sel][order], smooth)
        inside = (grid >= rx[0]) & (grid <= rx[-1])
        vals[i, inside] = np.interp(grid[inside], rx, ry)
        finals[i] = ry[-1]
    mean, lo, hi, n = mean_ci(vals, confidence)
    return CurveStats(grid, mean, lo, hi, n, vals[int(np.argmax(finals))])


def plot_marl_curves(
    table,
    out_dir: str | Path = DEFAULT_OUT,
    name: str = "marl_curves",
    value: str = "episode_return",
    x_col: str = "step",
    method_col: str = "method",
    env_col: str = "env",
    run_col: str = "run",
    methods: Sequence[str] | None = None,
    smooth: int = 1,
    env_order: Sequence[str] = ("multiwalker", "waterworld"),
) -> list[Path]:
    """One panel per environment (the paper's order first, then any other in table order):
    mean return over runs (line) with 95% CI (band), the best run dotted. Table columns:
    method, env, run, step, episode_return."""
    envs, meths = column(table, env_col), column(table, method_col)
    runs, xs, ys = column(table, run_col), column(table, x_col), column(table, value)
    seen = unique_in_order(envs.tolist())
    env_names = [e for e in env_order if e in seen] + [e for e in seen if e not in env_order]
    all_methods = list(methods) if methods else unique_in_order(meths.tolist())
    colours = method_colours(all_methods, marl=True)
    fig = new_figure(4.2 * len(env_names), 3.4)
    axes = fig.subplots(1, len(env_names), squeeze=False)[0]
    for ax, env in zip(axes, env_names, strict=True):
        curves = {}
        for m in all_methods:
            sel = (envs == env) & (meths == m)
            if sel.any():
                curves[m] = step_curves(
                    {run_col: runs[sel], x_col: xs[sel], value: ys[sel]},
                    value,
                    x_col,
                    run_col,
                    smooth=smooth,
                )
        draw_curves(ax, curves, colours, {m: method_label(m) for m in curves}, best="line")
        ax.set_title(str(env), fontsize=10)
        ax.set_xlabel("timesteps")
        ax.set_ylabel("return per agent (evaluation episodes)")
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
        handles, _ = ax.get_legend_handles_labels()
        handles.append(Line2D([], [], color="#555555", ls=":", label="best run"))
        ax.legend(handles=handles, fontsize=8, loc="lower right")
    return save(fig, out_dir, name)
