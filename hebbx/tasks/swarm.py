"""The source-localisation task: trial fitness of genomes, all worlds in one batch."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hebbx.control.registry import Controller, make_controller
from hebbx.core.budget import REPEATS, SWARM_SIZE
from hebbx.core.seeding import as_seed_sequence, children
from hebbx.sim.config import WorldConfig, preset


def trial_fitness(
    controller: Controller,
    genomes: np.ndarray,
    cfg: WorldConfig,
    seed,
    swarm_size: int = SWARM_SIZE,
    repeats: int = REPEATS,
) -> np.ndarray:
    """Fitness (pop, repeats): every genome x repeat is one world with a fresh random start
    (spawn, initial weights, sensor noise), all simulated in one vectorised batch."""
    genomes = np.atleast_2d(np.asarray(genomes, dtype=np.float64))
    if repeats < 1:
        raise ValueError(f"repeats: must be >= 1, got {repeats}")
    worlds = np.repeat(genomes, repeats, axis=0)
    seeds = children(as_seed_sequence(seed), worlds.shape[0])
    genome_of = np.repeat(np.arange(genomes.shape[0]) * repeats, repeats)
    from hebbx.sim.world import reset, rollout  # numba: only when a trial runs

    state = reset(cfg, controller, worlds, swarm_size, seeds, genome_of)
    state, _ = rollout(cfg, controller, state, in_place=True)
    return state.fitness().reshape(genomes.shape[0], repeats)


def evaluate(
    controller: Controller,
    genomes: np.ndarray,
    cfg: WorldConfig,
    seed,
    swarm_size: int = SWARM_SIZE,
    repeats: int = REPEATS,
) -> np.ndarray:
    """F = median over `repeats` trials of each genome (METHOD section 4)."""
    return np.median(trial_fitness(controller, genomes, cfg, seed, swarm_size, repeats), axis=1)


def record_trial(
    controller: Controller,
    genome: np.ndarray,
    cfg: WorldConfig,
    seed,
    swarm_size: int = SWARM_SIZE,
    every: int = 1,
    weights: bool = False,
    inputs: bool = False,
):
    """One trial with per-step records (positions, headings, light, optionally weights and
    the network inputs)."""
    from hebbx.sim.world import Recording, reset, rollout

    state = reset(cfg, controller, np.atleast_2d(genome), swarm_size, [as_seed_sequence(seed)])
    record = Recording(every=every, weights=weights, inputs=inputs)
    return rollout(cfg, controller, state, record=record)


def controller_from(spec: dict) -> Controller:
    """{"kind": "mlp", "depth": 3, ...} -> Controller."""
    spec = dict(spec)
    kind = spec.pop("kind")
    for key in ("sizes", "hidden", "switch_thresholds", "switch_probs", "activations"):
        if key in spec and spec[key] is not None:
            spec[key] = tuple(spec[key])
    return make_controller(kind, **spec)


def world_from(spec: dict, sources: Mapping[str, Any] | None = None) -> WorldConfig:
    """{"arena": "linear", "preset": "authors-code", "noise": false, ...} -> WorldConfig (the
    arena under a preset, then overrides). ``sources``: a job's (JobContext.sources), which
    say where the file of a raster world that its config names by SHA-256 is."""
    spec = dict(spec)
    if sources and "light_file" in sources:
        spec.setdefault("light_file", sources["light_file"])
    arena = spec.pop("arena", "circular")
    world_preset = spec.pop("preset", "paper-text")
    for key in ("light_centre", "switch_centre"):
        if key in spec and spec[key] is not None:
            spec[key] = tuple(spec[key])
    world = preset(arena, world_preset, **spec)
    if (problem := world_problem(world)) is not None:
        raise ValueError(f"trial_s: {problem}")
    return world


def world_problem(world: Any) -> str | None:
    """Why a WorldConfig cannot make a trial (infinite, or shorter than one step), or None."""
    if not math.isfinite(world.trial_s) or not math.isfinite(world.dt):
        return f"must be a finite number of seconds, got {world.trial_s}"
    if world.n_steps < 1:
        return f"{world.trial_s} s is shorter than one control step ({world.dt} s)"
    return None
