"""What each world gives for free and what a perfect climber reaches: the scale on which the
paper's and hebbx's fitness numbers are read.

- floor: a swarm that never moves (fitness = mean light of the start positions / 255);
- greedy climber: every robot knows the true light gradient under it and drives up it at the
  wheel cap (0.147 m/s), no collisions: an upper reference no sensor-driven robot attains.

Both use the arena's own start rule (hebbx.sim.world.spawn), 20 robots (10 in the reality-gap
arena), 600 s at 10 Hz, 60 starts. Prints a Markdown table.

    .venv/bin/python benchmarks/world_floors.py [--reps 60]
"""

from __future__ import annotations

import argparse

import numpy as np

from hebbx.sim import preset, spawn
from hebbx.sim.maps import light

# (label, arena, overrides, robots, the paper's range over methods at 20 robots)
WORLDS = [
    ("circular", "circular", {}, 20, "0.22-0.83"),
    ("linear", "linear", {}, 20, "0.18-0.57"),
    ("linear, offmap wrap", "linear", {"offmap": "wrap"}, 20, "0.18-0.57"),
    ("bi-modal", "bimodal", {}, 20, "0.21-0.57"),
    ("Rosenbrock (reconstruction)", "rosenbrock", {}, 20, "0.08-0.41"),
    ("dynamic (moved light at 300 s)", "dynamic", {}, 20, "-"),
    ("reality gap 8 x 8 m", "reality_gap", {}, 10, "-"),
    (
        "hebbx 0.1 bi-modal (Gaussians, circle start)",
        "circular",
        {"light_map": "bimodal_gauss"},
        20,
        "0.21-0.57",
    ),
    (
        "hebbx 0.1 Rosenbrock (log, circle start)",
        "circular",
        {"light_map": "rosenbrock_log"},
        20,
        "0.08-0.41",
    ),
]


def starts(cfg, n_robots: int, reps: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([spawn(cfg, n_robots, rng)[0] for _ in range(reps)])  # (reps, N, 2)


def trial_fitness(cfg, pos: np.ndarray, move: bool) -> float:
    """Mean over starts of the time-averaged swarm light / 255."""
    pos = pos.copy()
    step_len = cfg.wheel_speed_max * cfg.dt
    eps = 0.02
    total = np.zeros(pos.shape[0])
    for t in range(cfg.n_steps):
        x, y = pos[..., 0], pos[..., 1]
        total += light(cfg, x, y, t).mean(axis=1)
        if not move:
            continue
        gx = light(cfg, x + eps, y, t) - light(cfg, x - eps, y, t)
        gy = light(cfg, x, y + eps, t) - light(cfg, x, y - eps, t)
        norm = np.hypot(gx, gy)
        ok = norm > 1e-12  # flat (outside, or a plateau): stay
        scale = np.where(ok, step_len / np.where(ok, norm, 1.0), 0.0)
        pos[..., 0] += gx * scale
        pos[..., 1] += gy * scale
    return float((total / cfg.n_steps).mean() / 255.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print("| world (start rule) | floor (never moves) | greedy climber | paper's methods |")
    print("|---|---|---|---|")
    for label, arena, overrides, n, paper in WORLDS:
        cfg = preset(arena, **overrides)
        pos = starts(cfg, n, args.reps, args.seed)
        floor = trial_fitness(cfg, pos, move=False)
        greedy = trial_fitness(cfg, pos, move=True)
        print(f"| {label} ({cfg.spawn_mode}) | {floor:.2f} | {greedy:.2f} | {paper} |")


if __name__ == "__main__":
    main()
