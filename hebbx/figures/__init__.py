"""The paper's figures (matplotlib, Agg only; PNG and PDF into results/figures by default).

Every function takes plain arrays or long-form pyarrow tables and returns the paths written.
"""

from hebbx.figures.arena import (
    Trajectory,
    draw_light_map,
    plot_light_maps,
    plot_trajectories,
    plot_worlds,
    spec_worlds,
)
from hebbx.figures.bars import plot_reality_gap
from hebbx.figures.common import DEFAULT_OUT, save
from hebbx.figures.curves import (
    generation_curves,
    plot_architecture_grid,
    plot_learning_curves,
    plot_marl_curves,
    step_curves,
)
from hebbx.figures.dynamics import DynamicsTrial, plot_weight_dynamics, trial_from_records
from hebbx.figures.replay import animate_trial

__all__ = [
    "DEFAULT_OUT",
    "DynamicsTrial",
    "Trajectory",
    "animate_trial",
    "draw_light_map",
    "generation_curves",
    "plot_architecture_grid",
    "plot_learning_curves",
    "plot_light_maps",
    "plot_marl_curves",
    "plot_reality_gap",
    "plot_trajectories",
    "plot_weight_dynamics",
    "plot_worlds",
    "save",
    "spec_worlds",
    "step_curves",
    "trial_from_records",
]
