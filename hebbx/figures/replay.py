"""An animated GIF of one trial: robots as discs with heading ticks over the light map, with
a time stamp; the map changes at a dynamic world's switch.

Robots are drawn at a fixed on-screen size (a 5.5 cm Thymio would be a fraction of a pixel
in a 30 m arena); the heading tick is `tick_m` metres long in the arena.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.collections import LineCollection

from hebbx.figures.arena import draw_light_map
from hebbx.figures.common import new_figure
from hebbx.sim.config import WorldConfig
from hebbx.sim.maps import light_grid


def _ticks(pos: np.ndarray, heading: np.ndarray, length: float) -> np.ndarray:
    tips = pos + length * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    return np.stack([pos, tips], axis=1)  # (N, 2 points, xy)


def animate_trial(
    records: dict,
    cfg: WorldConfig,
    out_path: str | Path,
    fps: int = 15,
    frame_stride: int = 1,
    title: str = "",
    world: int = 0,
    dpi: int = 80,
    tick_m: float | None = None,
) -> Path:
    """Write an animated GIF of `rollout` records (pos, heading, step) of world `world`,
    one frame per `frame_stride` records. Returns the path."""
    for key in ("pos", "heading", "step"):
        if key not in records:
            raise ValueError(f"records: missing {key!r}")
    if frame_stride < 1 or fps < 1:
        raise ValueError("frame_stride and fps: must be >= 1")
    pos = np.asarray(records["pos"][world])[::frame_stride]
    heading = np.asarray(records["heading"][world])[::frame_stride]
    steps = np.asarray(records["step"])[::frame_stride]
    if pos.shape[0] == 0:
        raise ValueError("records: no frames to draw")
    tick = tick_m if tick_m is not None else cfg.arena_size / 40
    marker_size = 28 if pos.shape[1] <= 50 else 12

    fig = new_figure(4.6, 4.6)
    ax = fig.add_subplot()
    image = draw_light_map(ax, cfg, int(steps[0]), resolution=cfg.arena_size / 150)
    ax.set_title(title, fontsize=9)
    discs = ax.scatter(
        pos[0, :, 0],
        pos[0, :, 1],
        s=marker_size,
        c="#4fc3f7",
        edgecolors="k",
        linewidths=0.5,
        zorder=3,
    )
    ticks = LineCollection(
        _ticks(pos[0], heading[0], tick), colors="white", linewidths=1.0, zorder=4
    )
    ax.add_collection(ticks)
    stamp = ax.text(
        0.02,
        0.97,
        "",
        transform=ax.transAxes,
        va="top",
        ha="left",
        color="white",
        fontsize=9,
        family="monospace",
    )
    switched = {"done": False}

    def draw(frame: int):
        if cfg.switch_step >= 0 and not switched["done"] and steps[frame] >= cfg.switch_step:
            image.set_data(light_grid(cfg, cfg.arena_size / 150, int(steps[frame]))[2])
            switched["done"] = True
        discs.set_offsets(pos[frame])
        ticks.set_segments(_ticks(pos[frame], heading[frame], tick))
        stamp.set_text(f"t = {steps[frame] * cfg.dt:6.1f} s")
        return discs, ticks, stamp, image

    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    anim = FuncAnimation(fig, draw, frames=pos.shape[0], blit=False)
    anim.save(out, writer=PillowWriter(fps=fps), dpi=dpi)
    return out
