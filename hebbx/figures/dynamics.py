"""The weight-dynamics panel (paper Fig. "dyn_v_stat" c-e and Appendix "Weight distribution"):
static (black) vs dynamic (red) trial of one Hebbian controller, the switch marked."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.gridspec import GridSpec

from hebbx.analysis import weights as analysis
from hebbx.figures.common import DEFAULT_OUT, new_figure, save

STATIC_COLOUR, DYNAMIC_COLOUR, SWITCH_COLOUR = "black", "#d62728", "#ffb000"


@dataclass(frozen=True)
class DynamicsTrial:
    """What the panel needs from one trial (one world)."""

    light_times_s: np.ndarray  # (T,)
    light: np.ndarray  # (T, N), 0..255
    weight_times_s: np.ndarray  # (Tw,)
    weights: np.ndarray  # (Tw, N, P)

    def __post_init__(self) -> None:
        if np.shape(self.light)[:1] != np.shape(self.light_times_s):
            raise ValueError("light: one row per light time expected")
        if np.ndim(self.weights) != 3 or np.shape(self.weights)[:1] != np.shape(
            self.weight_times_s
        ):
            raise ValueError("weights: (Tw, N, P) with one row per weight time expected")


def trial_from_records(
    records: dict,
    dt: float,
    final_weights: np.ndarray | None = None,
    final_step: int | None = None,
    world: int = 0,
) -> DynamicsTrial:
    """From `rollout` records (with weights) of world `world`. Records are taken at the start
    of their steps, so the weights after the last step (the state's, (N, P)) can be appended
    at `final_step` to get a snapshot at the trial's end (t = 600 s)."""
    if "weights" not in records:
        raise ValueError("records: no weights recorded (use Recording(weights=True))")
    times = np.asarray(records["step"], dtype=np.float64) * dt
    weights = np.asarray(records["weights"][world])
    weight_times = times
    if final_weights is not None:
        if final_step is None:
            raise ValueError("final_step: needed with final_weights")
        weights = np.concatenate([weights, np.asarray(final_weights)[None]], axis=0)
        weight_times = np.append(times, final_step * dt)
    return DynamicsTrial(times, np.asarray(records["light"][world]), weight_times, weights)


def _shared_ranges(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    lo, hi = float(min(a.min(), b.min())), float(max(a.max(), b.max()))
    return (lo, hi) if hi > lo else (lo - 0.5, hi + 0.5)


def plot_weight_dynamics(
    static: DynamicsTrial,
    dynamic: DynamicsTrial,
    switch_time_s: float,
    out_dir: str | Path = DEFAULT_OUT,
    name: str = "weight_dynamics",
    hist_times_s: Sequence[float] | None = None,
    bins: int = 40,
    normalise_autocorrelation: bool = False,
) -> list[Path]:
    """Top: (c) mean swarm light, (d) mean weight autocorrelation c(tau), (e) mean
    across-robot weight std; bottom: weight histograms at `hist_times_s` (default five equally
    spaced times over the trial: 0, 150, 300, 450, 600 s for 600 s)."""
    if hist_times_s is None:
        hist_times_s = analysis.default_snapshot_times(float(static.weight_times_s[-1]))
    # static drawn wider underneath: the two trials coincide until the switch
    trials = (("static", static, STATIC_COLOUR, 2.2), ("dynamic", dynamic, DYNAMIC_COLOUR, 1.0))
    fig = new_figure(13.0, 6.4)
    grid = GridSpec(2, 3 * len(hist_times_s), figure=fig, height_ratios=(1.15, 1.0))
    third = len(hist_times_s)
    ax_light = fig.add_subplot(grid[0, :third])
    ax_auto = fig.add_subplot(grid[0, third : 2 * third])
    ax_std = fig.add_subplot(grid[0, 2 * third :])
    for label, tr, colour, lw in trials:
        ax_light.plot(
            tr.light_times_s, analysis.mean_swarm_light(tr.light), color=colour, lw=lw, label=label
        )
        spacing = (
            float(np.median(np.diff(tr.weight_times_s))) if len(tr.weight_times_s) > 1 else 1.0
        )
        c = analysis.weight_autocorrelation(tr.weights, normalise=normalise_autocorrelation)
        ax_auto.plot(np.arange(c.size) * spacing, c, color=colour, lw=lw, label=label)
        ax_std.plot(
            tr.weight_times_s,
            analysis.across_robot_std(tr.weights),
            color=colour,
            lw=lw,
            label=label,
        )
    for ax in (ax_light, ax_auto, ax_std):
        ax.axvline(switch_time_s, color=SWITCH_COLOUR, lw=1.5, ls="--", label="light switch")
        ax.grid(alpha=0.3)
    ax_light.set(title="(c) Swarm light intensity", xlabel="time [s]", ylabel="mean light (0..255)")
    ax_auto.set(
        title="(d) Weight autocorrelation",
        xlabel="time lag τ [s]",
        ylabel="c(τ) / c(0)" if normalise_autocorrelation else "mean c(τ)",
    )
    ax_std.set(title="(e) Weight variability", xlabel="time [s]", ylabel="mean std across robots")
    ax_light.legend(fontsize=8)
    for k, at in enumerate(hist_times_s):
        ax = fig.add_subplot(grid[1, 3 * k : 3 * k + 3])
        i_s = analysis.snapshot_indices(static.weight_times_s, [at])[0]
        i_d = analysis.snapshot_indices(dynamic.weight_times_s, [at])[0]
        span = _shared_ranges(static.weights[i_s], dynamic.weights[i_d])
        for label, tr, colour, lw in trials:
            h = analysis.weight_histograms(tr.weights, tr.weight_times_s, [at], bins, [span])
            ax.stairs(h.counts[0], h.edges[0], color=colour, fill=True, alpha=0.25)
            ax.stairs(h.counts[0], h.edges[0], color=colour, lw=lw * 0.7, label=label)
        ax.set_title(f"t = {static.weight_times_s[i_s]:g} s", fontsize=9)
        ax.set_xlabel("weight")
        if k == 0:
            ax.set_ylabel("density")
            ax.legend(fontsize=7)
    return save(fig, out_dir, name)
