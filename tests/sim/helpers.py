"""Build explicit swarm states for tests."""

from __future__ import annotations

import numpy as np

from hebbx.control import make_controller
from hebbx.sim import Recording, WorldConfig, reset, rollout

QUIET = WorldConfig(noise=False, fault_prob=0.0)


def parked_controller():
    """A baseline with all-zero weights outputs (0, 0); with v_bias = 0 it never moves."""
    return make_controller("baseline")


def state_at(cfg, controller, positions, headings, seed=0, genome=None):
    """One world per row of positions (W, N, 2), headings (W, N)."""
    positions = np.asarray(positions, dtype=float)
    headings = np.asarray(headings, dtype=float)
    if positions.ndim == 2:
        positions, headings = positions[None], headings[None]
    n_worlds, n = positions.shape[:2]
    if genome is None:
        genome = np.zeros(controller.genome_size)
    genomes = np.tile(genome, (n_worlds, 1))
    state = reset(cfg, controller, genomes, n, np.random.SeedSequence(seed).spawn(n_worlds))
    state.pos[:] = positions
    state.heading[:] = headings
    return state


def first_inputs(cfg, controller, positions, headings, seed=0):
    state = state_at(cfg, controller, positions, headings, seed)
    _, rec = rollout(cfg, controller, state, 1, Recording(inputs=True))
    return rec["inputs"][:, 0]
