"""Arena figures: light maps, and swarm trajectories over them (start and end marks).

A dynamic world (cfg.switch_time_s set) is drawn as two panels, before and after the switch,
each over the map in force then; robots' positions at the switch are marked in both.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hebbx.figures.common import DEFAULT_OUT, new_figure, save
from hebbx.sim.config import WorldConfig, preset
from hebbx.sim.maps import light_grid
from hebbx.sim.world import spawn_side

LIGHT_CMAP = "inferno"
MAP_TITLES = {
    "circular": "Circular",
    "linear": "Linear",
    "bimodal": "Bi-modal",
    "rosenbrock": "Rosenbrock",
}
START_STYLE = {"marker": "^", "s": 22, "c": "#2ca02c", "edgecolors": "k", "linewidths": 0.4}
END_STYLE = {"marker": "*", "s": 40, "c": "#ffd700", "edgecolors": "k", "linewidths": 0.4}
SWITCH_STYLE = {"marker": "X", "s": 22, "c": "#00bfff", "edgecolors": "k", "linewidths": 0.4}


def draw_light_map(ax, cfg: WorldConfig, t_step: int = 0, resolution: float | None = None):
    """The light map in force at control step t_step as an image; returns the image. A
    raster is drawn cell by cell (light_grid samples it at its cells' centres)."""
    res = resolution or cfg.arena_size / 300
    xs, ys, values = light_grid(cfg, res, t_step)
    half = (xs[1] - xs[0]) / 2 if xs.size > 1 else res / 2
    image = ax.imshow(
        values,
        origin="lower",
        cmap=LIGHT_CMAP,
        vmin=0,
        vmax=255,
        extent=(xs[0] - half, xs[-1] + half, ys[0] - half, ys[-1] + half),
        interpolation="nearest",
    )
    ax.set_xlim(0, cfg.arena_size)
    ax.set_ylim(0, cfg.arena_size)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return image


def draw_start_region(ax, cfg: WorldConfig, colour: str = "#7fdbff") -> None:
    """Outline where robots can start under the arena's start rule (the union of the 3 x 3 m
    boxes the rule can place; hebbx.sim.world.spawn), for the swarm size the controllers
    evolved with (a grown start's box is larger for larger swarms)."""
    half, arena = spawn_side(cfg, cfg.spawn_growth_from) / 2, cfg.arena_size
    margin = arena / 10
    style = {"color": colour, "lw": 1.0, "ls": "--"}
    if cfg.spawn_mode == "circle":
        cx, cy = cfg.centre
        t = np.linspace(0, 2 * np.pi, 200)
        for r in (cfg.spawn_radius - half, cfg.spawn_radius + half * np.sqrt(2)):
            if r > 0:
                ax.plot(cx + r * np.cos(t), cy + r * np.sin(t), **style)
        return
    x0, x1 = (
        (arena - margin - half, arena - margin + half)
        if cfg.spawn_mode == "edge"
        else (margin - half, arena - margin + half)
    )
    y0, y1 = margin - half, arena - margin + half
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], **style)


def plot_light_maps(
    out_dir: str | Path = DEFAULT_OUT,
    name: str = "light_maps",
    arenas: Sequence[str] = ("circular", "linear", "bimodal", "rosenbrock", "dynamic"),
) -> list[Path]:
    """The light maps side by side with one shared colour bar, each with its start region
    (dashed); "dynamic" shows the moved light (after the switch)."""
    panels = []
    for arena in arenas:
        cfg = preset(arena)
        if cfg.switch_step >= 0:
            panels.append((f"Moved light (after {cfg.switch_time_s:g} s)", cfg, cfg.switch_step))
        else:
            panels.append((MAP_TITLES.get(cfg.light_map, arena), cfg, 0))
    return plot_worlds(panels, out_dir, name)


def spec_worlds(spec, profile: str) -> list[tuple[str, WorldConfig, int]]:
    """Panels for plot_worlds: every distinct world of a swarm spec's jobs in ``profile``
    (a raster titled by its file), and the moved light of one with a switch."""
    from hebbx.spec.expansion import expand
    from hebbx.tasks.swarm import world_from

    tables = {}
    for config in expand(spec, profile).configs.values():
        world = config.get("world")
        if isinstance(world, dict):
            tables.setdefault(json.dumps(world, sort_keys=True), world)
    panels = []
    for world in tables.values():
        cfg = world_from(world)
        title = Path(cfg.light_file).name if cfg.light_file else world.get("arena", "circular")
        panels.append((title, cfg, 0))
        if cfg.switch_step >= 0:
            panels.append((f"{title} after {cfg.switch_time_s:g} s", cfg, cfg.switch_step))
    return panels


def plot_worlds(
    panels: Sequence[tuple[str, WorldConfig, int]],
    out_dir: str | Path = DEFAULT_OUT,
    name: str = "light_maps",
) -> list[Path]:
    """(title, world, control step) panels side by side with one shared colour bar; a panel
    at step 0 shows its start region (dashed)."""
    if not panels:
        raise ValueError("light maps: no worlds to draw")
    fig = new_figure(3.0 * len(panels) + 0.8, 3.2)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    image = None
    for ax, (title, cfg, t_step) in zip(axes, panels, strict=True):
        image = draw_light_map(ax, cfg, t_step)
        if t_step == 0:
            draw_start_region(ax, cfg)
        ax.set_title(title, fontsize=10)
    fig.colorbar(image, ax=list(axes), label="light (0..255)", shrink=0.85)
    return save(fig, out_dir, name)


@dataclass(frozen=True)
class Trajectory:
    """Positions of one trial, with the world they ran in."""

    label: str
    pos: np.ndarray  # (R, N, 2)
    times_s: np.ndarray  # (R,) time of each record
    cfg: WorldConfig

    def __post_init__(self) -> None:
        pos = np.asarray(self.pos)
        if pos.ndim != 3 or pos.shape[2] != 2:
            raise ValueError(f"{self.label}: pos must be (R, N, 2), got {pos.shape}")
        if np.shape(self.times_s) != (pos.shape[0],):
            raise ValueError(f"{self.label}: times_s must have {pos.shape[0]} entries")


def _draw_paths(
    ax, pos: np.ndarray, start_style: dict, end_style: dict, line_colour: str = "#e0f3ff"
) -> None:
    for robot in range(pos.shape[1]):
        ax.plot(pos[:, robot, 0], pos[:, robot, 1], color=line_colour, lw=0.6, alpha=0.75)
    ax.scatter(pos[0, :, 0], pos[0, :, 1], zorder=3, **start_style)
    ax.scatter(pos[-1, :, 0], pos[-1, :, 1], zorder=4, **end_style)


def _panels(tr: Trajectory) -> list[tuple[str, np.ndarray, int, dict, dict]]:
    """(title, positions, map step, start style, end style) for each panel of a trajectory."""
    cfg = tr.cfg
    switch_s = cfg.switch_time_s
    if switch_s is None or not (tr.times_s[0] < switch_s <= tr.times_s[-1]):
        return [(tr.label, tr.pos, 0, START_STYLE, END_STYLE)]
    cut = int(np.searchsorted(tr.times_s, switch_s))  # first record at or after the switch
    before = tr.pos[: cut + 1] if cut < len(tr.times_s) else tr.pos
    after = tr.pos[cut:]
    return [
        (f"{tr.label}: 0-{switch_s:g} s", before, 0, START_STYLE, SWITCH_STYLE),
        (
            f"{tr.label}: {switch_s:g}-{cfg.trial_s:g} s",
            after,
            cfg.switch_step,
            SWITCH_STYLE,
            END_STYLE,
        ),
    ]


def plot_trajectories(
    trials: Sequence[Trajectory] | Sequence[Sequence[Trajectory]],
    out_dir: str | Path = DEFAULT_OUT,
    name: str = "trajectories",
) -> list[Path]:
    """Each trial over its light map (two panels for a dynamic world): start as green
    triangles, end as yellow stars, positions at the switch as blue crosses. A flat list is
    one row; a list of lists gives one row per inner list (e.g. a row per method)."""
    rows = (
        [list(trials)]
        if trials and isinstance(trials[0], Trajectory)
        else [list(row) for row in trials]
    )
    if not rows or not all(rows):
        raise ValueError("trajectories: no trials to draw")
    panel_rows = [[(tr, q) for tr in row for q in _panels(tr)] for row in rows]
    n_cols = max(len(r) for r in panel_rows)
    fig = new_figure(3.1 * n_cols + 0.9, 3.2 * len(rows) + 0.4)
    axes = fig.subplots(len(rows), n_cols, squeeze=False)
    image = None
    for r, panels in enumerate(panel_rows):
        for c in range(n_cols):
            ax = axes[r, c]
            if c >= len(panels):
                ax.set_axis_off()
                continue
            tr, (title, pos, map_step, start, end) = panels[c]
            image = draw_light_map(ax, tr.cfg, map_step)
            _draw_paths(ax, pos, start, end)
            ax.set_title(title, fontsize=9)
    first = axes[0, 0]
    handles = [
        first.scatter([], [], label="start", **START_STYLE),
        first.scatter([], [], label="end", **END_STYLE),
    ]
    if any(len(_panels(tr)) > 1 for row in rows for tr in row):
        handles.append(first.scatter([], [], label="at switch", **SWITCH_STYLE))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)
    fig.colorbar(image, ax=axes.ravel().tolist(), label="light (0..255)", shrink=0.85)
    return save(fig, out_dir, name)
