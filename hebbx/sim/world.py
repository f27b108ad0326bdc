"""Pure functions over explicit swarm state: spawn, reset, step, rollout.

`state = step(cfg, controller, state)` returns a new state and never touches its input;
`rollout` runs many steps in one compiled call (the same kernel). Arrays carry a leading axis
of independent worlds and an axis of robots.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba
import numpy as np

from hebbx.control.registry import FEEDBACKS, Controller
from hebbx.core.seeding import child, children
from hebbx.sim import kernel as K
from hebbx.sim.config import WorldConfig
from hebbx.sim.maps import MAP_CODES, OFFMAP_CODES
from hebbx.sim.raster import lookup
from hebbx.sim.rng import seed_states

_SPAWN_BATCH = 64  # candidate positions drawn at once per robot
_SPAWN_ROUNDS = 50  # failed rounds before the box grows (so spawning always terminates)
_SPAWN_GRID_ABOVE = 256  # swarm size from which spawn checks neighbours through a cell grid


class _SpawnGrid:
    """Placed robots by square cell a hair wider than the separation, so every robot closer
    than it to a candidate lies in the candidate's 3 x 3 cells."""

    def __init__(self, separation: float) -> None:
        self.cell = max(separation, 1e-12) * (1.0 + 1e-9)
        self.cells: dict[tuple[int, int], list[int]] = {}

    def _key(self, x: float, y: float) -> tuple[int, int]:
        return (math.floor(x / self.cell), math.floor(y / self.cell))

    def add(self, index: int, p: np.ndarray) -> None:
        self.cells.setdefault(self._key(p[0], p[1]), []).append(index)

    def _clear(self, x: float, y: float, pos: np.ndarray, sep2: float) -> bool:
        cx, cy = self._key(x, y)
        for gx in (cx - 1, cx, cx + 1):
            for gy in (cy - 1, cy, cy + 1):
                for j in self.cells.get((gx, gy), ()):
                    if (x - pos[j, 0]) ** 2 + (y - pos[j, 1]) ** 2 < sep2:
                        return False
        return True

    def first_clear(self, cand: np.ndarray, pos: np.ndarray, sep2: float) -> int:
        """Index of the first candidate at least the separation from every placed robot
        (the same comparison, dx**2 + dy**2 >= sep2, as the all-pairs check), or -1."""
        for k in range(cand.shape[0]):
            if self._clear(float(cand[k, 0]), float(cand[k, 1]), pos, sep2):
                return k
        return -1


@dataclass
class SwarmState:
    pos: np.ndarray  # (W, N, 2)
    heading: np.ndarray  # (W, N)
    prev_out: np.ndarray  # (W, 2, N), last outputs, fed back by recurrent controllers
    weights: np.ndarray  # (W, P, N): robot innermost (see hebbx.control.network)
    rules: np.ndarray  # (W, 4P) or (W, 0)
    weight_sets: np.ndarray  # (W, G, P), Baseline-A deployment only
    group: np.ndarray  # (W, N) int8, which weight set each robot runs
    rng: np.ndarray  # (W, 4) uint64, one stream per world
    fitness_sum: np.ndarray  # (W,), sum over steps of mean light / 255
    t: int = 0  # control steps done

    @property
    def n_worlds(self) -> int:
        return self.pos.shape[0]

    @property
    def n_robots(self) -> int:
        return self.pos.shape[1]

    def copy(self) -> SwarmState:
        return dataclasses.replace(
            self,
            **{
                f.name: getattr(self, f.name).copy()
                for f in dataclasses.fields(self)
                if f.name != "t"
            },
        )

    def fitness(self) -> np.ndarray:
        """Per-world fitness so far: time-averaged normalised swarm light."""
        return self.fitness_sum / max(self.t, 1)


def _close_pair_chance(x: float) -> float:
    """Chance that two uniform points of the unit square lie within distance x <= 1 of each
    other: the area of the disc of radius x, less what the square's edges cut off."""
    return math.pi * x**2 - 8.0 / 3.0 * x**3 + x**4 / 2.0


def rejection_side(n_robots: int, separation: float, chance: float) -> float:
    """The smallest square side in which a uniform draw of n_robots points keeps every pair
    at least `separation` apart with probability `chance` (the authors' `random_start`
    redraws the whole set until that holds, so below this side it rarely finishes).

    Poisson approximation: the n (n - 1) / 2 pairs taken as independent, each too close with
    the exact chance q(separation / side), so chance = exp(-pairs q); solved for the side by
    bisection (q rises on [0, 1])."""
    pairs = n_robots * (n_robots - 1) / 2.0
    if pairs == 0 or separation == 0.0:
        return 0.0
    target = -math.log(chance) / pairs
    if target >= _close_pair_chance(1.0):
        return separation
    lo, hi = 0.0, 1.0
    for _ in range(100):
        mid = (lo + hi) / 2.0
        lo, hi = (mid, hi) if _close_pair_chance(mid) < target else (lo, mid)
    return separation / hi


def spawn_side(cfg: WorldConfig, n_robots: int) -> float:
    """Side of the start box for a swarm of n_robots (WorldConfig.spawn_scaling)."""
    if cfg.spawn_scaling == "rejection":
        return max(
            cfg.spawn_box,
            rejection_side(n_robots, cfg.spawn_min_separation, cfg.spawn_rejection_chance),
        )
    # growth 0 gives exactly spawn_box (x ** 0.0 == 1.0): hebbx's start, as stored
    return cfg.spawn_box * (n_robots / cfg.spawn_growth_from) ** cfg.spawn_growth


def spawn(cfg: WorldConfig, n_robots: int, rng: np.random.Generator):
    """Start positions (N, 2) and headings (N,) of one world (METHOD section 4).

    The start box (3 x 3 m unless WorldConfig.spawn_scaling grows it with the swarm:
    spawn_side) is centred by the arena's start rule (the authors' `random_start`):
    "circle", a uniform point on the spawn circle around the light centre; "edge",
    x = L - L/10, y ~ U[L/10, L - L/10]; "uniform", both ~ U[L/10, L - L/10] (L/10 = 3 m at
    L = 30). A box reaching outside the arena is shifted inside it, so every robot starts in
    the arena. Robots are placed one by one, uniform in the box, at least
    spawn_min_separation from every robot already placed; if a robot finds no room within
    _SPAWN_ROUNDS batches the box grows by 10%, so the sampler terminates for any swarm size.
    """
    if n_robots < 1:
        raise ValueError(f"swarm_size: must be >= 1, got {n_robots}")
    cx, cy = cfg.centre
    arena = cfg.arena_size
    margin = arena / 10.0
    if cfg.spawn_mode == "circle":
        angle = rng.uniform(-np.pi, np.pi)
        bx, by = cx + cfg.spawn_radius * np.cos(angle), cy + cfg.spawn_radius * np.sin(angle)
    elif cfg.spawn_mode == "edge":
        bx, by = arena - margin, rng.uniform(margin, arena - margin)
    else:
        bx, by = rng.uniform(margin, arena - margin), rng.uniform(margin, arena - margin)
    half = spawn_side(cfg, n_robots) / 2
    sep2 = cfg.spawn_min_separation**2
    pos = np.empty((n_robots, 2))
    # Which placed robots a candidate must keep clear of: all of them (numpy, fast for small
    # swarms) or those in the 3 x 3 cells around it (large swarms, where all-pairs checks
    # are quadratic). Both accept exactly the same candidates.
    grid = _SpawnGrid(cfg.spawn_min_separation) if n_robots > _SPAWN_GRID_ABOVE else None
    placed = 0
    failures = 0
    while placed < n_robots:
        # inside the arena by a robot radius; a box wider than the arena is centred on it
        inner = min(half, arena / 2 - cfg.robot_radius)
        lo, hi = inner + cfg.robot_radius, arena - inner - cfg.robot_radius
        sx, sy = min(max(bx, lo), hi), min(max(by, lo), hi)
        cand = rng.uniform(-inner, inner, size=(_SPAWN_BATCH, 2)) + (sx, sy)
        if not placed or sep2 == 0.0:
            first = 0
        elif grid is not None:
            first = grid.first_clear(cand, pos, sep2)
        else:
            d2 = ((cand[:, None, :] - pos[None, :placed, :]) ** 2).sum(-1)
            ok = np.flatnonzero((d2 >= sep2).all(axis=1))
            first = int(ok[0]) if ok.size else -1
        if first >= 0:
            pos[placed] = cand[first]
            if grid is not None:
                grid.add(placed, pos[placed])
            placed += 1
            failures = 0
        else:
            failures += 1
            if failures >= _SPAWN_ROUNDS:
                half *= 1.1
                failures = 0
    heading = rng.uniform(-np.pi, np.pi, size=n_robots)
    return pos, heading


def reset(
    cfg: WorldConfig,
    controller: Controller,
    genomes: np.ndarray,
    n_robots: int,
    seeds: list[np.random.SeedSequence],
    genome_of: np.ndarray | None = None,
) -> SwarmState:
    """One world per row of `genomes` (W, G), each seeded by its own SeedSequence.

    genome_of[w] names the first world of w's genome: worlds of one genome share what
    weight_share = "genome" draws (seeded by that first world). Default: every world is its
    own genome."""
    genomes = np.atleast_2d(np.asarray(genomes, dtype=np.float64))
    if len(seeds) != genomes.shape[0]:
        raise ValueError(f"reset: {genomes.shape[0]} genomes but {len(seeds)} seeds")
    n_worlds = genomes.shape[0]
    p = controller.n_weights
    pos = np.empty((n_worlds, n_robots, 2))
    heading = np.empty((n_worlds, n_robots))
    weights = np.empty((n_worlds, p, n_robots))
    rules = np.zeros((n_worlds, 4 * p if controller.plastic else 0))
    n_sets = controller.groups if controller.switching else 0
    weight_sets = np.zeros((n_worlds, n_sets, p))
    group = np.zeros((n_worlds, n_robots), dtype=np.int8)
    if genome_of is None:
        genome_of = np.arange(n_worlds)
    kernel_streams = []
    for w, ss in enumerate(seeds):
        spawn_ss, weight_ss, kernel_ss = children(ss, 3)
        pos[w], heading[w] = spawn(cfg, n_robots, np.random.default_rng(spawn_ss))
        genome_rng = np.random.default_rng(child(seeds[int(genome_of[w])], 3))
        robot_weights, rules[w], weight_sets[w], group[w] = controller.init_robots(
            genomes[w], n_robots, np.random.default_rng(weight_ss), genome_rng
        )
        weights[w] = robot_weights.T
        kernel_streams.append(kernel_ss)
    return SwarmState(
        pos=pos,
        heading=heading,
        prev_out=np.zeros((n_worlds, 2, n_robots)),
        weights=weights,
        rules=rules,
        weight_sets=weight_sets,
        group=group,
        rng=seed_states(kernel_streams),
        fitness_sum=np.zeros(n_worlds),
        t=0,
    )


@dataclass(frozen=True)
class Recording:
    """Which per-step records to keep: every `every` steps; weights are the big one."""

    every: int = 1
    weights: bool = False
    inputs: bool = False  # the rescaled network inputs (sensor vector), as the robot saw them


def _kernel_params(cfg: WorldConfig, controller: Controller, record_every: int):
    fp = np.zeros(K.N_FP)
    cx, cy = cfg.centre
    fp[K.F_ARENA], fp[K.F_CX], fp[K.F_CY], fp[K.F_RADIUS] = cfg.arena_size, cx, cy, cfg.light_radius
    fp[K.F_SW_CX], fp[K.F_SW_CY] = cfg.switch_centre
    fp[K.F_DT], fp[K.F_ROBOT_R], fp[K.F_HALF_TRACK] = cfg.dt, cfg.robot_radius, cfg.track / 2
    fp[K.F_WHEEL_MAX], fp[K.F_V_GAIN], fp[K.F_V_BIAS] = cfg.wheel_speed_max, cfg.v_gain, cfg.v_bias
    fp[K.F_OMEGA_GAIN], fp[K.F_RANGE], fp[K.F_EMPTY_D] = (
        cfg.omega_gain,
        cfg.sensor_range,
        cfg.empty_distance,
    )
    fp[K.F_LIGHT_STD], fp[K.F_HEAD_STD], fp[K.F_DIST_STD] = (
        cfg.light_noise_std,
        cfg.heading_noise_std,
        cfg.distance_noise_std,
    )
    fp[K.F_FAULT_P], fp[K.F_MU] = cfg.fault_prob, controller.mu
    fp[K.F_SW_RADIUS] = cfg.switch_radius
    raster, fp[K.F_CELLS_PER_M] = lookup(cfg)
    ip = np.zeros(K.N_IP, dtype=np.int64)
    ip[K.I_MAP], ip[K.I_SWITCH_STEP] = MAP_CODES[cfg.light_map], cfg.switch_step
    ip[K.I_COLLISIONS], ip[K.I_COLL_ITERS] = int(cfg.collisions), cfg.collision_iterations
    ip[K.I_NOISE], ip[K.I_NOISE_EMPTY] = int(cfg.noise), int(cfg.noise_on_empty)
    ip[K.I_GRID_THRESHOLD] = cfg.grid_threshold
    ip[K.I_PLASTIC], ip[K.I_RECURRENT] = int(controller.plastic), int(controller.recurrent)
    ip[K.I_OFFMAP], ip[K.I_QUANTISE] = OFFMAP_CODES[cfg.offmap], int(cfg.quantise)
    ip[K.I_LIGHT_CONST] = int(cfg.light_constant is not None)
    ip[K.I_FEEDBACK] = FEEDBACKS.index(controller.feedback)
    ip[K.I_FEEDBACK_TILE] = controller.feedback_tile
    fp[K.F_LIGHT_CONST] = 0.0 if cfg.light_constant is None else cfg.light_constant
    switch_steps = 0  # off
    if controller.switching:  # re-draw every this many control steps, at least every step
        switch_steps = max(int(round(controller.switch_interval_s / cfg.dt)), 1)
    ip[K.I_SWITCH_INTERVAL], ip[K.I_RECORD_EVERY] = switch_steps, record_every
    ip[K.I_GREEN] = controller.green_set
    return fp, ip, raster


def rollout(
    cfg: WorldConfig,
    controller: Controller,
    state: SwarmState,
    n_steps: int | None = None,
    record: Recording | None = None,
    in_place: bool = False,
):
    """Run n_steps (default: to the end of the trial). Returns (state, records); records is
    None unless `record` asks for them: dict of arrays pos (W, R, N, 2), heading, light
    (W, R, N), step (R,), and if requested weights (W, R, N, P) and inputs
    (W, R, N, n_in). Rows are taken at the start of each recorded step."""
    if n_steps is None:
        n_steps = cfg.n_steps - state.t
    if n_steps < 0:
        raise ValueError(f"n_steps: must be >= 0, got {n_steps}")
    if not in_place:
        state = state.copy()
    every = record.every if record else 1
    n_rec = (n_steps + every - 1) // every if record else 0
    w, p, n = state.weights.shape
    rec_pos = np.zeros((w, n_rec, n, 2))
    rec_heading = np.zeros((w, n_rec, n))
    rec_light = np.zeros((w, n_rec, n))
    rec_weights = np.zeros((w, n_rec if record and record.weights else 0, n, p))
    rec_inputs = np.zeros((w, n_rec if record and record.inputs else 0, n, controller.sizes[0]))
    fp, ip, raster = _kernel_params(cfg, controller, every)
    # Fewer worlds than threads: parallel over robots instead (same numbers, see run_steps_wide)
    wide = w < numba.get_num_threads() and n > cfg.grid_threshold
    run = K.run_steps_wide if wide else K.run_steps
    run(
        state.pos,
        state.heading,
        state.prev_out,
        state.weights,
        state.rules,
        state.weight_sets,
        state.group,
        state.rng,
        state.fitness_sum,
        state.t,
        n_steps,
        fp,
        ip,
        raster,
        np.asarray(controller.sizes, dtype=np.int64),
        np.asarray(controller.activation_codes, dtype=np.int64),
        np.asarray(controller.switch_thresholds, dtype=np.float64),
        np.asarray(controller.switch_probs, dtype=np.float64),
        rec_pos,
        rec_heading,
        rec_light,
        rec_weights,
        rec_inputs,
    )
    records = None
    if record:
        records = {
            "step": state.t + every * np.arange(n_rec),
            "pos": rec_pos,
            "heading": rec_heading,
            "light": rec_light,
        }
        if record.weights:
            records["weights"] = rec_weights
        if record.inputs:
            records["inputs"] = rec_inputs
    state.t += n_steps
    return state, records


def step(cfg: WorldConfig, controller: Controller, state: SwarmState) -> SwarmState:
    """One control step of every world; a new state."""
    return rollout(cfg, controller, state, 1)[0]
