"""Where a batched step's time goes: each per-robot phase of the kernel timed on its own, on
the state of a real batch, plus the serial phases measured by switching them off."""

from __future__ import annotations

import time

import numpy as np

from hebbx.control.network import forward_range
from hebbx.core._jit import jit
from hebbx.sim import kernel as K
from hebbx.sim.world import _kernel_params


@jit()
def _sense_worlds(pos, heading, fp, ip, raster, reps):
    n = pos.shape[1]
    use_grid = n > ip[K.I_GRID_THRESHOLD]
    f, best_d2, best_j, inputs, act, acc, out, cell_start, cell_ids, dims, scan, ident, anchor = (
        K._scratch(n, 3, 9, 9, 1)
    )
    for _ in range(reps):
        for w in range(pos.shape[0]):
            K._prepare(pos[w], n, use_grid, fp[K.F_RANGE], f, cell_start, cell_ids, dims)
            K._geometry(
                0,
                n,
                n,
                pos[w],
                heading[w],
                use_grid,
                fp[K.F_RANGE] ** 2,
                f,
                best_d2,
                best_j,
                cell_start,
                cell_ids,
                dims,
                ident,
                scan[0],
                ip[K.I_MAP],
                fp[K.F_ARENA],
                fp[K.F_CX],
                fp[K.F_CY],
                fp[K.F_RADIUS],
                0,
                raster,
                fp[K.F_CELLS_PER_M],
            )


@jit()
def _network_worlds(weights, rules, sizes, acts, plastic, mu, reps):
    n = weights.shape[2]
    x = np.zeros((sizes[0], n))
    act = np.zeros((sizes.size, 9, n))
    acc = np.empty(n)
    out = np.empty((2, n))
    for _ in range(reps):
        for w in range(weights.shape[0]):
            forward_range(x, weights[w], rules[w], sizes, acts, plastic, mu, act, acc, out, 0, n)


def _best(fn, *args, repeats=5):
    fn(*args[:-1], 1)
    best = np.inf
    for _ in range(repeats):
        started = time.perf_counter()
        fn(*args)
        best = min(best, time.perf_counter() - started)
    return best / args[-1]


def phase_breakdown(cfg, controller, state, per_step_of) -> dict:
    """ms per batched step of each phase (1 thread: the phases run inside one world's loop).
    per_step_of(cfg, controller) times a whole step of a variant of this batch."""
    fp, ip, raster = _kernel_params(cfg, controller, 1)
    sizes = np.asarray(controller.sizes, dtype=np.int64)
    acts = np.asarray(controller.activation_codes, dtype=np.int64)
    reps = 50
    full = per_step_of(cfg, controller)
    sense = _best(_sense_worlds, state.pos, state.heading, fp, ip, raster, reps)
    forward = _best(
        _network_worlds, state.weights.copy(), state.rules, sizes, acts, False, controller.mu, reps
    )
    learn = (
        _best(
            _network_worlds,
            state.weights.copy(),
            state.rules,
            sizes,
            acts,
            True,
            controller.mu,
            reps,
        )
        - forward
    )
    draws = full - per_step_of(cfg.replace(noise=False, fault_prob=0.0), controller)
    collide = full - per_step_of(cfg.replace(collisions=False), controller)
    rest = full - sense - forward - learn - draws - collide
    parts = {
        "step": full * 1e3,
        "sensing (neighbours, light)": sense * 1e3,
        "random numbers (noise, faults)": draws * 1e3,
        "network forward": forward * 1e3,
        "plasticity (ABCD)": learn * 1e3,
        "collisions": collide * 1e3,
    }
    # The phases timed alone and those found by switching one off (draws, collisions: with
    # faults off a robot sees more neighbours) overlap in the fused step; when they add up to
    # more than the step, what is left is not measurable this way: say so, not a negative.
    if rest >= 0:
        parts["movement, readings, fitness (the rest)"] = rest * 1e3
    else:
        parts["the parts above sum past the step by (overlap; rest not measurable)"] = -rest * 1e3
    return parts
