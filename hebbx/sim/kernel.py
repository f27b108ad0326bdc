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

Kept whole (over 600 lines): the step's phases share the parameter indices and are compiled
together into one kernel; split across modules they would only be imported back here.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from hebbx.control.network import forward_range
from hebbx.core._fastmath import fast_sincos
from hebbx.core._jit import jit
from hebbx.sim.collide import collide_grid, collide_pairs
from hebbx.sim.maps import CIRCULAR, light_at
from hebbx.sim.neighbours import SENSE_REACH, build_grid, nearest_grid, nearest_pairs
from hebbx.sim.rng import load_state, normal_t, store_state, uniform_t

# float parameters
(
    F_ARENA,
    F_CX,
    F_CY,
    F_RADIUS,
    F_SW_CX,
    F_SW_CY,
    F_DT,
    F_ROBOT_R,
    F_HALF_TRACK,
    F_WHEEL_MAX,
    F_V_GAIN,
    F_V_BIAS,
    F_OMEGA_GAIN,
    F_RANGE,
    F_EMPTY_D,
    F_LIGHT_STD,
    F_HEAD_STD,
    F_DIST_STD,
    F_FAULT_P,
    F_MU,
    F_SW_RADIUS,
    F_CELLS_PER_M,
    F_LIGHT_CONST,
    N_FP,
) = range(24)
# int parameters
(
    I_MAP,
    I_SWITCH_STEP,
    I_COLLISIONS,
    I_COLL_ITERS,
    I_NOISE,
    I_NOISE_EMPTY,
    I_GRID_THRESHOLD,
    I_PLASTIC,
    I_RECURRENT,
    I_SWITCH_INTERVAL,
    I_RECORD_EVERY,
    I_GREEN,
    I_OFFMAP,
    I_QUANTISE,
    I_LIGHT_CONST,
    I_FEEDBACK,
    I_FEEDBACK_TILE,
    N_IP,
) = range(18)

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
def _noisy(value, std, st):
    """value + std N(0, 1) and the stream's new state."""
    z, st = normal_t(st)
    return value + std * z, st


@jit(inline="always")
def _quantised(value, full_range):
    """Rounded to 8 bits of its range, as the authors' hardware model does."""
    return np.round(value / full_range * 255.0) / 255.0 * full_range


@jit(inline="always")
def _light_params(step, fp, ip):
    """(map code, centre x, centre y, radius) in force at `step` (the moved light after it)."""
    if ip[I_SWITCH_STEP] >= 0 and step >= ip[I_SWITCH_STEP]:
        return CIRCULAR, fp[F_SW_CX], fp[F_SW_CY], fp[F_SW_RADIUS]
    return ip[I_MAP], fp[F_CX], fp[F_CY], fp[F_RADIUS]


@jit()
def _scratch(n, n_layers, max_width, n_in, n_scan):
    """Per-world buffers; n_scan rows of candidate scratch (one per thread that scans)."""
    f = np.empty((5, n))  # cos, sin, light, px, py
    return (
        f,
        np.empty((n, 4)),
        np.empty((n, 4), dtype=np.int64),
        np.empty((n_in, n)),
        np.zeros((n_layers + 1, max_width, n)),
        np.empty(n),
        np.empty((2, n)),
        np.empty(4 * n + 2, dtype=np.int64),
        np.empty((2, n), dtype=np.int64),
        np.empty(2, dtype=np.int64),
        np.empty((n_scan, 2, n), dtype=np.int64),
        np.arange(n),
        np.empty((n, 2)),
    )


@jit()
def _prepare(p, n, use_grid, sensor_range, f, cell_start, cell_ids, dims):
    """Serial, O(n): the grid (cell order: ids, x, y into f[3], f[4]) or contiguous x, y."""
    if use_grid:
        build_grid(
            p, n, sensor_range / SENSE_REACH, cell_start, cell_ids[0], f[3], f[4], cell_ids[1], dims
        )
    else:
        for i in range(n):
            f[3, i] = p[i, 0]
            f[4, i] = p[i, 1]


@jit()
def _geometry(
    lo,
    hi,
    n,
    p,
    h,
    use_grid,
    range2,
    f,
    best_d2,
    best_j,
    cell_start,
    cell_ids,
    dims,
    ident,
    scan,
    kind,
    arena,
    lcx,
    lcy,
    lradius,
    offmap,
    raster,
    scale,
):
    """Robots lo..hi, each on its own: heading's sin / cos, nearest neighbour per quadrant
    (on the grid: the robots at places lo..hi of the cell order), true light."""
    for i in range(lo, hi):
        f[1, i], f[0, i] = fast_sincos(h[i])
    if use_grid:
        nearest_grid(
            lo,
            hi,
            p,
            h,
            range2,
            best_d2,
            best_j,
            cell_start,
            cell_ids[0],
            f[3],
            f[4],
            cell_ids[1],
            dims,
            scan[0],
            scan[1],
        )
    else:
        nearest_pairs(
            lo, hi, n, f[3], f[4], ident, f[0], f[1], range2, best_d2, best_j, scan[0], scan[1]
        )
    for i in range(lo, hi):
        f[2, i] = light_at(kind, p[i, 0], p[i, 1], arena, lcx, lcy, lradius, offmap, raster, scale)


# How a Recurrent robot reads the previous outputs (hebbx.control.registry.FEEDBACKS): its
# own; none (zeros); robot i mod tile's (a state sized for `tile` robots); robot 0's (one
# state shared); its own two swapped. The last four are deployment faults to probe.
FEEDBACK_OWN, FEEDBACK_NONE, FEEDBACK_TILED, FEEDBACK_SHARED, FEEDBACK_SWAPPED = range(5)


@jit(inline="always")
def _feedback(i, inputs, prev_out_w, mode, tile):
    if mode == FEEDBACK_OWN:
        inputs[9, i] = prev_out_w[0, i]
        inputs[10, i] = prev_out_w[1, i]
    elif mode == FEEDBACK_NONE:
        inputs[9, i] = 0.0
        inputs[10, i] = 0.0
    elif mode == FEEDBACK_SWAPPED:
        inputs[9, i] = prev_out_w[1, i]
        inputs[10, i] = prev_out_w[0, i]
    else:
        j = i % tile if mode == FEEDBACK_TILED else 0
        inputs[9, i] = prev_out_w[0, j]
        inputs[10, i] = prev_out_w[1, j]


@jit()
def _readings(
    step,
    n,
    h,
    f,
    best_d2,
    best_j,
    inputs,
    prev_out_w,
    group_w,
    wts,
    sets_w,
    s,
    fp,
    ip,
    switch_thresholds,
    switch_probs,
):
    """Serial over robots, in index order, because every random draw of the world comes from
    its one stream: the draw order is that of the per-robot loop, whatever the threads.
    Returns the swarm's summed true light."""
    empty_d = fp[F_EMPTY_D]
    noise = ip[I_NOISE] != 0
    noise_empty = ip[I_NOISE_EMPTY] != 0
    fault_p = fp[F_FAULT_P]
    quantise = ip[I_QUANTISE] != 0
    light_blind = ip[I_LIGHT_CONST] != 0
    sensor_range = fp[F_RANGE]
    switch_interval = ip[I_SWITCH_INTERVAL]
    green = ip[I_GREEN]
    n_params = wts.shape[0]
    total_light = 0.0
    st = load_state(s)  # the stream's state in registers for the whole pass
    for i in range(n):
        true_light = f[2, i]
        total_light += true_light
        reading = true_light
        if noise:
            reading, st = _noisy(reading, fp[F_LIGHT_STD], st)
        if quantise:
            reading = _quantised(reading, 255.0)
        if light_blind:  # after the noise draw, so every later draw stays where it was
            reading = fp[F_LIGHT_CONST]
        for q in range(4):
            j = best_j[i, q]
            # a faulty reading is exactly 'empty' (authors: set after noise and rounding)
            faulted = False
            if fault_p > 0.0:
                u, st = uniform_t(st)
                faulted = u < fault_p
            if faulted:
                d = empty_d
                rel = 0.0
            elif j >= 0:
                d = math.sqrt(best_d2[i, q])
                rel = wrap_angle(h[j] - h[i])
                if noise:
                    d, st = _noisy(d, fp[F_DIST_STD], st)
                    rel, st = _noisy(rel, fp[F_HEAD_STD], st)
                    rel = wrap_angle(rel)
            else:
                d = empty_d
                rel = 0.0
                if noise and noise_empty:
                    d, st = _noisy(d, fp[F_DIST_STD], st)
                    rel, st = _noisy(rel, fp[F_HEAD_STD], st)
                    rel = wrap_angle(rel)
            if quantise and not faulted:
                d = _quantised(d, sensor_range)
                rel = _quantised(rel, _TWO_PI)
            inputs[q, i] = d - 1.0
            inputs[4 + q, i] = rel / math.pi
        inputs[8, i] = reading / 127.5 - 1.0
        if ip[I_RECURRENT] != 0:
            _feedback(i, inputs, prev_out_w, ip[I_FEEDBACK], ip[I_FEEDBACK_TILE])
        # --- 2. Baseline-A: re-draw the network from the light reading ---
        if switch_interval > 0 and step % switch_interval == 0:
            band = 0
            for t_idx in range(switch_thresholds.size):
                if reading > switch_thresholds[t_idx]:
                    band += 1
            u, st = uniform_t(st)
            g = green if u < switch_probs[band] else 1 - green
            group_w[i] = g
            for q in range(n_params):
                wts[q, i] = sets_w[g, q]
    store_state(s, st)
    return total_light


@jit()
def _record(
    w, r, n, p, h, f, inputs, wts, rec_pos, rec_heading, rec_light, rec_weights, rec_inputs
):
    for i in range(n):
        rec_pos[w, r, i, 0] = p[i, 0]
        rec_pos[w, r, i, 1] = p[i, 1]
        rec_heading[w, r, i] = h[i]
        rec_light[w, r, i] = f[2, i]
    if rec_inputs.shape[1] > 0:
        for i in range(n):
            for k in range(inputs.shape[0]):
                rec_inputs[w, r, i, k] = inputs[k, i]
    if rec_weights.shape[1] > 0:
        for i in range(n):
            for q in range(wts.shape[0]):
                rec_weights[w, r, i, q] = wts[q, i]


@jit()
def _move(lo, hi, p, h, f, out, prev_out_w, fp):
    """Differential drive with the wheel cap, Euler step, robots lo..hi."""
    dt = fp[F_DT]
    half_track = fp[F_HALF_TRACK]
    wheel_max = fp[F_WHEEL_MAX]
    for i in range(lo, hi):
        prev_out_w[0, i] = out[0, i]
        prev_out_w[1, i] = out[1, i]
        v = fp[F_V_GAIN] * out[0, i] + fp[F_V_BIAS]
        omega = fp[F_OMEGA_GAIN] * out[1, i]
        left = min(max(v - omega * half_track, -wheel_max), wheel_max)
        right = min(max(v + omega * half_track, -wheel_max), wheel_max)
        v = 0.5 * (left + right)
        omega = (right - left) / (2.0 * half_track)
        p[i, 0] += v * f[0, i] * dt
        p[i, 1] += v * f[1, i] * dt
        h[i] = wrap_angle(h[i] + omega * dt)


@jit()
def _collide(p, n, use_grid, fp, ip, cell_start, cell_ids, dims, f, anchor, best_d2):
    if ip[I_COLLISIONS] == 0:
        return
    min_d = 2.0 * fp[F_ROBOT_R]
    # Skip the sweeps when no pair can overlap: before the move no two robots were closer
    # than the nearest sensed neighbour (best_d2, exact; an empty quadrant is beyond the
    # range), and a move shifts each robot at most wheel_max dt. A sweep would then find
    # nothing to push, so skipping it changes no bit.
    nearest2 = np.inf
    for i in range(n):
        for q in range(4):
            nearest2 = min(nearest2, best_d2[i, q])
    clear = min_d + 2.0 * fp[F_WHEEL_MAX] * fp[F_DT] + 1e-9
    if nearest2 > clear * clear and fp[F_RANGE] > clear:
        return
    if use_grid:
        collide_grid(
            p,
            n,
            min_d,
            ip[I_COLL_ITERS],
            cell_start,
            cell_ids[0],
            f[3],
            f[4],
            cell_ids[1],
            dims,
            anchor,
        )
    else:
        collide_pairs(p, n, min_d, ip[I_COLL_ITERS])


@jit(inline="always")
def _max_width(sizes):
    width = 0
    for k in range(sizes.size):
        width = max(width, sizes[k])
    return width


# Robots per parallel chunk in run_steps_wide (or a multiple, to keep to ~32 chunks and their
# scratch small): a multiple of the SIMD width, and enough work to dwarf the scheduling.
CHUNK = 128


@jit(parallel=True)
def run_steps(
    pos,
    heading,
    prev_out,
    weights,
    rules,
    weight_sets,
    group,
    rng,
    fitness_sum,
    t0,
    n_steps,
    fp,
    ip,
    raster,
    sizes,
    acts,
    switch_thresholds,
    switch_probs,
    rec_pos,
    rec_heading,
    rec_light,
    rec_weights,
    rec_inputs,
):
    """Advance all worlds n_steps from step index t0, in place; worlds in parallel.

    Shapes: pos (W, N, 2), heading (W, N), prev_out (W, 2, N), weights (W, P, N) (robot
    innermost, see hebbx.control.network), rules (W, 4 * P) or (W, 0), weight_sets (W, G, P)
    (G = 0 unless switching), acts (n_layers,) activation codes, group (W, N), rng (W, 4)
    uint64, fitness_sum (W,), raster (rows, columns) a raster map's light (1 x 1 for a formula
    map); records (W, R, N, ...) with R = 0 when off, else one row per
    `record_every` steps (weights and network inputs as at the start of the step, before its
    update).
    """
    n = pos.shape[1]
    use_grid = n > ip[I_GRID_THRESHOLD]
    range2 = fp[F_RANGE] * fp[F_RANGE]
    plastic = ip[I_PLASTIC] != 0
    record_every = ip[I_RECORD_EVERY]
    recording = rec_pos.shape[1] > 0
    for w in prange(pos.shape[0]):
        (
            f,
            best_d2,
            best_j,
            inputs,
            act,
            acc,
            out,
            cell_start,
            cell_ids,
            dims,
            scan,
            ident,
            anchor,
        ) = _scratch(n, sizes.size - 1, _max_width(sizes), sizes[0], 1)
        p = pos[w]
        h = heading[w]
        for step in range(t0, t0 + n_steps):
            kind, lcx, lcy, lradius = _light_params(step, fp, ip)
            # --- 1. sense, 2. Baseline-A re-draw ---
            _prepare(p, n, use_grid, fp[F_RANGE], f, cell_start, cell_ids, dims)
            _geometry(
                0,
                n,
                n,
                p,
                h,
                use_grid,
                range2,
                f,
                best_d2,
                best_j,
                cell_start,
                cell_ids,
                dims,
                ident,
                scan[0],
                kind,
                fp[F_ARENA],
                lcx,
                lcy,
                lradius,
                ip[I_OFFMAP],
                raster,
                fp[F_CELLS_PER_M],
            )
            total = _readings(
                step,
                n,
                h,
                f,
                best_d2,
                best_j,
                inputs,
                prev_out[w],
                group[w],
                weights[w],
                weight_sets[w],
                rng[w],
                fp,
                ip,
                switch_thresholds,
                switch_probs,
            )
            fitness_sum[w] += total / (255.0 * n)
            if recording and (step - t0) % record_every == 0:
                _record(
                    w,
                    (step - t0) // record_every,
                    n,
                    p,
                    h,
                    f,
                    inputs,
                    weights[w],
                    rec_pos,
                    rec_heading,
                    rec_light,
                    rec_weights,
                    rec_inputs,
                )
            # --- 3. act (and learn), 4. move, push apart ---
            forward_range(
                inputs, weights[w], rules[w], sizes, acts, plastic, fp[F_MU], act, acc, out, 0, n
            )
            _move(0, n, p, h, f, out, prev_out[w], fp)
            _collide(p, n, use_grid, fp, ip, cell_start, cell_ids, dims, f, anchor, best_d2)


@jit(parallel=True)
def run_steps_wide(
    pos,
    heading,
    prev_out,
    weights,
    rules,
    weight_sets,
    group,
    rng,
    fitness_sum,
    t0,
    n_steps,
    fp,
    ip,
    raster,
    sizes,
    acts,
    switch_thresholds,
    switch_probs,
    rec_pos,
    rec_heading,
    rec_light,
    rec_weights,
    rec_inputs,
):
    """run_steps for fewer worlds than threads: worlds one after another, and within a step
    the per-robot phases (geometry, network, movement) in parallel chunks of CHUNK robots.
    Every robot's numbers are computed the same way in any chunk and the serial phases
    (random draws, fitness sum, collisions) are run_steps' own, so both give the same bits.
    The step is the same sequence as in run_steps, written again with prange: Numba
    parallelises only the outermost prange."""
    n = pos.shape[1]
    use_grid = n > ip[I_GRID_THRESHOLD]
    range2 = fp[F_RANGE] * fp[F_RANGE]
    plastic = ip[I_PLASTIC] != 0
    record_every = ip[I_RECORD_EVERY]
    recording = rec_pos.shape[1] > 0
    chunk = CHUNK * max(1, (n + 32 * CHUNK - 1) // (32 * CHUNK))  # at most ~32 chunks
    n_chunks = (n + chunk - 1) // chunk
    for w in range(pos.shape[0]):
        (
            f,
            best_d2,
            best_j,
            inputs,
            act,
            acc,
            out,
            cell_start,
            cell_ids,
            dims,
            scan,
            ident,
            anchor,
        ) = _scratch(n, sizes.size - 1, _max_width(sizes), sizes[0], n_chunks)
        p = pos[w]
        h = heading[w]
        for step in range(t0, t0 + n_steps):
            kind, lcx, lcy, lradius = _light_params(step, fp, ip)
            _prepare(p, n, use_grid, fp[F_RANGE], f, cell_start, cell_ids, dims)
            for c in prange(n_chunks):
                _geometry(
                    c * chunk,
                    min(n, (c + 1) * chunk),
                    n,
                    p,
                    h,
                    use_grid,
                    range2,
                    f,
                    best_d2,
                    best_j,
                    cell_start,
                    cell_ids,
                    dims,
                    ident,
                    scan[c],
                    kind,
                    fp[F_ARENA],
                    lcx,
                    lcy,
                    lradius,
                    ip[I_OFFMAP],
                    raster,
                    fp[F_CELLS_PER_M],
                )
            total = _readings(
                step,
                n,
                h,
                f,
                best_d2,
                best_j,
                inputs,
                prev_out[w],
                group[w],
                weights[w],
                weight_sets[w],
                rng[w],
                fp,
                ip,
                switch_thresholds,
                switch_probs,
            )
            fitness_sum[w] += total / (255.0 * n)
            if recording and (step - t0) % record_every == 0:
                _record(
                    w,
                    (step - t0) // record_every,
                    n,
                    p,
                    h,
                    f,
                    inputs,
                    weights[w],
                    rec_pos,
                    rec_heading,
                    rec_light,
                    rec_weights,
                    rec_inputs,
                )
            for c in prange(n_chunks):
                lo = c * chunk
                hi = min(n, lo + chunk)
                forward_range(
                    inputs,
                    weights[w],
                    rules[w],
                    sizes,
                    acts,
                    plastic,
                    fp[F_MU],
                    act,
                    acc,
                    out,
                    lo,
                    hi,
                )
                _move(lo, hi, p, h, f, out, prev_out[w], fp)
            _collide(p, n, use_grid, fp, ip, cell_start, cell_ids, dims, f, anchor, best_d2)
