"""The one production implementation of a control step, compiled with Numba.

`run_steps` advances every world by n control steps. Worlds are independent, so they run in
parallel (prange) and each draws only from its own random stream. One step, for every world:

1. sense (all robots from the same positions): the true light under each robot, and per
   90-degree quadrant the nearest neighbour within range (distance, relative heading);
   then faults, noise and rescaling to [-1, 1];
2. (Baseline-A deployment) at the switch interval, each robot re-draws which network it runs;
3. forward the per-robot tanh network, then (if plastic) apply the ABCD update - the action of
   a step uses the weights before that step's update;
4. move (differential drive, wheel cap), then push overlapping discs apart.

Fitness accumulates the swarm's mean true light / 255 at the sensed positions of each step.
Parameters travel as two flat arrays (floats `fp`, ints `ip`, indexed by the constants below)
so the kernel has a single compiled signature.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from hebbx._fastmath import fast_sincos
from hebbx._jit import jit
from hebbx.control.network import forward_update
from hebbx.sim.maps import CIRCULAR, light_at
from hebbx.sim.rng import normal, uniform

# float parameters
(F_ARENA, F_CX, F_CY, F_RADIUS, F_SW_CX, F_SW_CY, F_DT, F_ROBOT_R, F_HALF_TRACK, F_WHEEL_MAX,
 F_V_GAIN, F_V_BIAS, F_OMEGA_GAIN, F_RANGE, F_EMPTY_D, F_LIGHT_STD, F_HEAD_STD, F_DIST_STD,
 F_FAULT_P, F_MU, F_SW_RADIUS, N_FP) = range(22)
# int parameters
(I_MAP, I_SWITCH_STEP, I_COLLISIONS, I_COLL_ITERS, I_NOISE, I_NOISE_EMPTY, I_GRID_THRESHOLD,
 I_PLASTIC, I_RECURRENT, I_SWITCH_INTERVAL, I_RECORD_EVERY, I_GREEN, I_OFFMAP, I_QUANTISE,
 N_IP) = range(15)

N_SENSORS = 9
_TWO_PI = 2.0 * math.pi


@jit(inline="always")
def wrap_angle(a):
    """Into [-pi, pi). Angles here are at most a few turns out, so loops beat fmod."""
    while a >= math.pi:
        a -= _TWO_PI
    while a < -math.pi:
        a += _TWO_PI
    return a


@jit(inline="always")
def quadrant(fx, fy):
    """Quadrant of a point (fx, fy) in the robot frame: 0 front [-45, 45), 1 left [45, 135),
    2 back [135, 180] U [-180, -135), 3 right [-135, -45) degrees of bearing atan2(fy, fx).
    Comparisons replace atan2 (the hot path); ties follow the half-open intervals."""
    if fx > 0.0 and -fx <= fy < fx:
        return 0
    if fy > 0.0 and fy >= fx and fy > -fx:
        return 1
    if fy < 0.0 and fy <= fx and -fy > fx:
        return 3
    return 2


@jit(inline="always")
def _offer(i, j, dx, dy, d2, cos_h, sin_h, best_d2, best_j):
    """Neighbour j at offset (dx, dy) from robot i: keep it if nearest in its quadrant."""
    fx = dx * cos_h[i] + dy * sin_h[i]
    fy = -dx * sin_h[i] + dy * cos_h[i]
    q = quadrant(fx, fy)
    if d2 < best_d2[i, q]:
        best_d2[i, q] = d2
        best_j[i, q] = j


@jit(inline="always")
def _consider(i, j, pos, cos_h, sin_h, range2, best_d2, best_j):
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    d2 = dx * dx + dy * dy
    if d2 <= range2:
        _offer(i, j, dx, dy, d2, cos_h, sin_h, best_d2, best_j)


@jit()
def _build_grid(pos, n, cell_min, cell_start, cell_items, cell_of, grid_dims):
    """Counting-sort robots into square cells of side >= cell_min over their bounding box.
    The cell count is kept <= 4 n, so memory stays O(n) however far robots spread."""
    xmin = pos[0, 0]
    xmax = xmin
    ymin = pos[0, 1]
    ymax = ymin
    for i in range(1, n):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
    cs = cell_min
    nx = int((xmax - xmin) / cs) + 1
    ny = int((ymax - ymin) / cs) + 1
    while nx * ny > 4 * n:
        cs *= 2.0
        nx = int((xmax - xmin) / cs) + 1
        ny = int((ymax - ymin) / cs) + 1
    ncell = nx * ny
    for c in range(ncell + 1):
        cell_start[c] = 0
    for i in range(n):
        cx = int((pos[i, 0] - xmin) / cs)
        cy = int((pos[i, 1] - ymin) / cs)
        c = cy * nx + cx
        cell_of[i] = c
        cell_start[c + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:ncell].copy()
    for i in range(n):
        c = cell_of[i]
        cell_items[fill[c]] = i
        fill[c] += 1
    grid_dims[0] = nx
    grid_dims[1] = ny


@jit()
def _neighbours_grid(pos, n, cos_h, sin_h, range2, best_d2, best_j, cell_start, cell_items,
                     cell_of, grid_dims):
    nx = grid_dims[0]
    ny = grid_dims[1]
    for i in range(n):
        c = cell_of[i]
        cx = c % nx
        cy = c // nx
        for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
            for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
                g = gy * nx + gx
                for k in range(cell_start[g], cell_start[g + 1]):
                    j = cell_items[k]
                    if j != i:
                        _consider(i, j, pos, cos_h, sin_h, range2, best_d2, best_j)


@jit(inline="always")
def _push_apart(pos, i, j, min_d, min_d2):
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    d2 = dx * dx + dy * dy
    if d2 >= min_d2:
        return False
    d = math.sqrt(d2)
    if d > 0.0:
        ux = dx / d
        uy = dy / d
    else:  # coincident: separate along x, deterministically
        ux = 1.0
        uy = 0.0
    # a hair more than the overlap, so rounding never leaves a residual overlap
    half = 0.5 * (min_d - d) * (1.0 + 1e-9) + 1e-12
    pos[i, 0] -= ux * half
    pos[i, 1] -= uy * half
    pos[j, 0] += ux * half
    pos[j, 1] += uy * half
    return True


@jit()
def _resolve_collisions(pos, n, min_d, iterations, use_grid, cell_start, cell_items, cell_of,
                        grid_dims):
    """Gauss-Seidel sweeps of pairwise push-apart until no pair overlaps (or `iterations`)."""
    min_d2 = min_d * min_d
    if use_grid:
        _build_grid(pos, n, max(min_d, 0.5), cell_start, cell_items, cell_of, grid_dims)
    for _ in range(iterations):
        moved = False
        if use_grid:
            # The 3 x 3 cell walk of _neighbours_grid, written out again: a shared candidate
            # list cost 20% at 300-1000 robots.
            nx = grid_dims[0]
            ny = grid_dims[1]
            for i in range(n):
                c = cell_of[i]
                cx = c % nx
                cy = c // nx
                for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
                    for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
                        g = gy * nx + gx
                        for k in range(cell_start[g], cell_start[g + 1]):
                            j = cell_items[k]
                            if j > i and _push_apart(pos, i, j, min_d, min_d2):
                                moved = True
        else:
            for i in range(n):
                for j in range(i + 1, n):
                    if _push_apart(pos, i, j, min_d, min_d2):
                        moved = True
        if not moved:
            break


@jit(inline="always")
def _noisy(value, std, s):
    return value + std * normal(s)


@jit(inline="always")
def _quantised(value, full_range):
    """Rounded to 8 bits of its range, as the authors' hardware model does."""
    return np.round(value / full_range * 255.0) / 255.0 * full_range


@jit(parallel=True)
def run_steps(pos, heading, prev_out, weights, rules, weight_sets, group, rng,
              fitness_sum, t0, n_steps, fp, ip, sizes, acts, switch_thresholds, switch_probs,
              rec_pos, rec_heading, rec_light, rec_weights, rec_inputs):
    """Advance all worlds n_steps from step index t0, in place.

    Shapes: pos (W, N, 2), heading (W, N), prev_out (W, 2, N), weights (W, P, N) (robot
    innermost, see hebbx.control.network), rules (W, 4 * P) or (W, 0), weight_sets (W, G, P)
    (G = 0 unless switching), acts (n_layers,) activation codes, group (W, N), rng (W, 4)
    uint64, fitness_sum (W,); records (W, R, N, ...) with R = 0 when off, else one row per
    `record_every` steps (weights and network inputs as at the start of the step, before its
    update).
    """
    n_worlds = pos.shape[0]
    n = pos.shape[1]
    n_params = weights.shape[1]
    arena = fp[F_ARENA]
    dt = fp[F_DT]
    range2 = fp[F_RANGE] * fp[F_RANGE]
    empty_d = fp[F_EMPTY_D]
    half_track = fp[F_HALF_TRACK]
    wheel_max = fp[F_WHEEL_MAX]
    min_d = 2.0 * fp[F_ROBOT_R]
    noise = ip[I_NOISE] != 0
    noise_empty = ip[I_NOISE_EMPTY] != 0
    fault_p = fp[F_FAULT_P]
    offmap = ip[I_OFFMAP]
    quantise = ip[I_QUANTISE] != 0
    sensor_range = fp[F_RANGE]
    plastic = ip[I_PLASTIC] != 0
    recurrent = ip[I_RECURRENT] != 0
    switch_interval = ip[I_SWITCH_INTERVAL]
    green = ip[I_GREEN]
    record_every = ip[I_RECORD_EVERY]
    recording = rec_pos.shape[1] > 0
    use_grid = n > ip[I_GRID_THRESHOLD]
    max_width = 0
    for k in range(sizes.size):
        max_width = max(max_width, sizes[k])
    n_in = sizes[0]

    for w in prange(n_worlds):
        cos_h = np.empty(n)
        sin_h = np.empty(n)
        best_d2 = np.empty((n, 4))
        best_j = np.empty((n, 4), dtype=np.int64)
        inputs = np.empty((n_in, n))
        light_now = np.empty(n)
        act = np.zeros((sizes.size, max_width, n))
        acc = np.empty(n)
        out = np.empty((2, n))
        cell_start = np.empty(4 * n + 2, dtype=np.int64)
        cell_items = np.empty(n, dtype=np.int64)
        cell_of = np.empty(n, dtype=np.int64)
        grid_dims = np.empty(2, dtype=np.int64)
        p = pos[w]
        h = heading[w]
        s = rng[w]
        wts = weights[w]
        rls = rules[w]
        for step in range(t0, t0 + n_steps):
            if ip[I_SWITCH_STEP] >= 0 and step >= ip[I_SWITCH_STEP]:
                kind = CIRCULAR
                lcx = fp[F_SW_CX]
                lcy = fp[F_SW_CY]
                lradius = fp[F_SW_RADIUS]
            else:
                kind = ip[I_MAP]
                lcx = fp[F_CX]
                lcy = fp[F_CY]
                lradius = fp[F_RADIUS]
            # --- 1. sense ---
            for i in range(n):
                sin_h[i], cos_h[i] = fast_sincos(h[i])
            for i in range(n):
                for q in range(4):
                    best_d2[i, q] = np.inf
                    best_j[i, q] = -1
            if use_grid:
                _build_grid(p, n, fp[F_RANGE], cell_start, cell_items, cell_of, grid_dims)
                _neighbours_grid(p, n, cos_h, sin_h, range2, best_d2, best_j, cell_start,
                                 cell_items, cell_of, grid_dims)
            else:
                for i in range(n):
                    for j in range(n):
                        if j != i:
                            _consider(i, j, p, cos_h, sin_h, range2, best_d2, best_j)
            mean_light = 0.0
            for i in range(n):
                true_light = light_at(kind, p[i, 0], p[i, 1], arena, lcx, lcy, lradius,
                                      offmap)
                light_now[i] = true_light
                mean_light += true_light
                reading = true_light
                if noise:
                    reading = _noisy(reading, fp[F_LIGHT_STD], s)
                if quantise:
                    reading = _quantised(reading, 255.0)
                for q in range(4):
                    j = best_j[i, q]
                    # a faulty reading is exactly 'empty' (authors: set after noise and rounding)
                    faulted = fault_p > 0.0 and uniform(s) < fault_p
                    if faulted:
                        d = empty_d
                        rel = 0.0
                    elif j >= 0:
                        d = math.sqrt(best_d2[i, q])
                        rel = wrap_angle(h[j] - h[i])
                        if noise:
                            d = _noisy(d, fp[F_DIST_STD], s)
                            rel = wrap_angle(_noisy(rel, fp[F_HEAD_STD], s))
                    else:
                        d = empty_d
                        rel = 0.0
                        if noise and noise_empty:
                            d = _noisy(d, fp[F_DIST_STD], s)
                            rel = wrap_angle(_noisy(rel, fp[F_HEAD_STD], s))
                    if quantise and not faulted:
                        d = _quantised(d, sensor_range)
                        rel = _quantised(rel, _TWO_PI)
                    inputs[q, i] = d - 1.0
                    inputs[4 + q, i] = rel / math.pi
                inputs[8, i] = reading / 127.5 - 1.0
                if recurrent:
                    inputs[9, i] = prev_out[w, 0, i]
                    inputs[10, i] = prev_out[w, 1, i]
                # --- 2. Baseline-A: re-draw the network from the light reading ---
                if switch_interval > 0 and step % switch_interval == 0:
                    band = 0
                    for t_idx in range(switch_thresholds.size):
                        if reading > switch_thresholds[t_idx]:
                            band += 1
                    g = green if uniform(s) < switch_probs[band] else 1 - green
                    group[w, i] = g
                    for q in range(n_params):
                        wts[q, i] = weight_sets[w, g, q]
            fitness_sum[w] += mean_light / (255.0 * n)
            if recording and (step - t0) % record_every == 0:
                r = (step - t0) // record_every
                for i in range(n):
                    rec_pos[w, r, i, 0] = p[i, 0]
                    rec_pos[w, r, i, 1] = p[i, 1]
                    rec_heading[w, r, i] = h[i]
                    rec_light[w, r, i] = light_now[i]
                if rec_inputs.shape[1] > 0:
                    for i in range(n):
                        for k in range(n_in):
                            rec_inputs[w, r, i, k] = inputs[k, i]
                if rec_weights.shape[1] > 0:
                    for i in range(n):
                        for q in range(n_params):
                            rec_weights[w, r, i, q] = wts[q, i]
            # --- 3. act (and learn) for all robots at once, 4. move ---
            forward_update(inputs, wts, rls, sizes, acts, plastic, fp[F_MU], act, acc, out)
            for i in range(n):
                prev_out[w, 0, i] = out[0, i]
                prev_out[w, 1, i] = out[1, i]
                v = fp[F_V_GAIN] * out[0, i] + fp[F_V_BIAS]
                omega = fp[F_OMEGA_GAIN] * out[1, i]
                left = min(max(v - omega * half_track, -wheel_max), wheel_max)
                right = min(max(v + omega * half_track, -wheel_max), wheel_max)
                v = 0.5 * (left + right)
                omega = (right - left) / (2.0 * half_track)
                p[i, 0] += v * cos_h[i] * dt
                p[i, 1] += v * sin_h[i] * dt
                h[i] = wrap_angle(h[i] + omega * dt)
            if ip[I_COLLISIONS] != 0:
                _resolve_collisions(p, n, min_d, ip[I_COLL_ITERS], use_grid, cell_start,
                                    cell_items, cell_of, grid_dims)
