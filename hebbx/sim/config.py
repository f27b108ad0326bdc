"""Frozen configuration of the swarm world, with the defaults of METHOD.md sections 1-2.

Every *option* of METHOD.md is a field here, so a user can reproduce either the paper's reading
or the authors' reference code. All lengths in metres, times in seconds, light in 0..255.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

LIGHT_MAPS = (
    "circular",
    "linear",
    "bimodal",
    "rosenbrock",
    "bimodal_gauss",
    "rosenbrock_log",
    "raster",
)
SPAWN_MODES = ("circle", "edge", "uniform")
SPAWN_SCALINGS = ("power", "rejection")
OFFMAP_MODES = ("zero", "wrap")


@dataclass(frozen=True)
class WorldConfig:
    # --- arena and light (METHOD 1) ---
    arena_size: float = 30.0  # square arena, origin at a corner; no walls
    light_map: str = "circular"
    light_centre: tuple[float, float] | None = None  # None: the arena centre
    light_radius: float = 15.0  # circular map: light reaches 0 at this distance
    offmap: str = "zero"  # light off the map: 0; "wrap": the authors' index wrap (see maps)
    # light_map = "raster": the array in light_file (hebbx.sim.raster), known by the SHA-256
    # of the file's bytes; a job config holds only the hash (the file's place is the job's
    # source, so moving the file keeps its jobs). light_cell: the side of a cell in metres
    # (None: arena_size / columns, as the authors' maps are made).
    light_file: str | None = None
    light_sha256: str | None = None
    light_cell: float | None = None
    # Dynamic switch: at switch_time_s the source moves: from then on the light is the circular
    # map around switch_centre with switch_radius (authors: the corner, 30 m; text: (3, 3)).
    switch_time_s: float | None = None
    switch_centre: tuple[float, float] = (0.0, 0.0)
    switch_radius: float = 30.0

    # --- time ---
    dt: float = 0.1  # control period (10 Hz); hardware branch used 20 Hz
    trial_s: float = 600.0

    # --- robot (Thymio II) and output mapping ---
    robot_radius: float = 0.055
    track: float = 0.085  # wheel separation
    wheel_speed_max: float = 0.147  # 7 rad/s x 0.021 m
    v_gain: float = 0.1  # v = v_gain * o0 + v_bias
    v_bias: float = 0.025  # the reference's forward bias (option)
    omega_gain: float = 0.628  # omega = omega_gain * o1
    collisions: bool = True
    collision_iterations: int = 1000  # push-apart sweeps per step at most (1-3 usually do)

    # --- sensors (METHOD 2) ---
    sensor_range: float = 2.0
    empty_distance: float = 2.01  # the reference simulation used 2.0 (option)
    noise: bool = True
    light_noise_std: float = 12.75  # 0.05 of the 0..255 range
    heading_noise_std: float = 0.043  # rad
    distance_noise_std: float = 0.0046  # m
    noise_on_empty: bool = False  # the paper's default reading is exact; option
    fault_prob: float = 0.20  # a quadrant reads 'no neighbour'; the reference used 26/1339
    # Authors' hardware model: each reading rounded to 8 bits of its range (distance over
    # sensor_range, heading over 2 pi, light over 255), after the noise.
    quantise: bool = False
    # Light-blind (a null level): every robot's light sensor reads this constant (0..255)
    # instead of the light, Baseline-A's switch included; fitness still counts the true light.
    light_constant: float | None = None

    # --- spawn (METHOD 4) ---
    # Where the 3 x 3 m start box is centred (authors' `random_start`): circle: a uniform point
    # on the circle of spawn_radius (x r_dist) around the centre; edge: x = L - 3,
    # y ~ U[3, L - 3]; uniform: (x, y) ~ U[3, L - 3]^2. Every robot starts inside the arena.
    spawn_mode: str = "circle"
    spawn_radius: float = 12.0
    spawn_box: float = 3.0
    spawn_min_separation: float = 0.2
    # How the box grows with the swarm size N (the paper never says what 50 or 100 robots
    # start from; METHOD section 9). "power": side = spawn_box * (N / spawn_growth_from) **
    # spawn_growth (0: the same box for every N, hebbx's start; 0.5: constant density, the
    # authors' earlier `3 sqrt(N / 14)`; 1: side grows as N). "rejection": the side at which
    # the authors' whole-set rejection (redraw until no pair is closer than
    # spawn_min_separation) finishes a draw with chance spawn_rejection_chance, never below
    # spawn_box (hebbx.sim.world.spawn_side).
    spawn_scaling: str = "power"
    spawn_growth: float = 0.0
    spawn_growth_from: int = 20  # the swarm size the controllers evolved with
    spawn_rejection_chance: float = 1e-4

    # Neighbour search switches from all-pairs to a cell grid above this swarm size.
    grid_threshold: int = 150  # measured crossover on 2 cores: all-pairs wins below

    # How pydantic.TypeAdapter(WorldConfig) reads a spec's world table (hebbx.tasks): no
    # unknown keys, finite numbers only.
    __pydantic_config__ = {"extra": "forbid", "allow_inf_nan": False}

    def __post_init__(self) -> None:
        problems = []
        if self.light_map not in LIGHT_MAPS:
            problems.append(f"light_map: unknown map {self.light_map!r} (known: {LIGHT_MAPS})")
        if self.spawn_mode not in SPAWN_MODES:
            problems.append(f"spawn_mode: unknown mode {self.spawn_mode!r} (known: {SPAWN_MODES})")
        if self.offmap not in OFFMAP_MODES:
            problems.append(f"offmap: unknown mode {self.offmap!r} (known: {OFFMAP_MODES})")
        problems += _raster_problems(self)
        if not self.switch_radius > 0:
            problems.append(f"switch_radius: must be > 0, got {self.switch_radius}")
        if self.spawn_scaling not in SPAWN_SCALINGS:
            problems.append(
                f"spawn_scaling: unknown rule {self.spawn_scaling!r} (known: {SPAWN_SCALINGS})"
            )
        if not self.spawn_growth >= 0:
            problems.append(f"spawn_growth: must be >= 0, got {self.spawn_growth}")
        if not self.spawn_growth_from >= 1:
            problems.append(f"spawn_growth_from: must be >= 1, got {self.spawn_growth_from}")
        if not 0.0 < self.spawn_rejection_chance < 1.0:
            problems.append(
                f"spawn_rejection_chance: must be in (0, 1), got {self.spawn_rejection_chance}"
            )
        if self.spawn_box > self.arena_size:
            problems.append(f"spawn_box: {self.spawn_box} m does not fit the arena")
        for name in ("arena_size", "dt", "trial_s", "robot_radius", "sensor_range", "track"):
            if not getattr(self, name) > 0:
                problems.append(f"{name}: must be > 0, got {getattr(self, name)}")
        if self.light_constant is not None and not 0.0 <= self.light_constant <= 255.0:
            problems.append(f"light_constant: must be in [0, 255], got {self.light_constant}")
        if not 0.0 <= self.fault_prob <= 1.0:
            problems.append(f"fault_prob: must be in [0, 1], got {self.fault_prob}")
        if self.collision_iterations < 0:
            problems.append("collision_iterations: must be >= 0")
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def n_steps(self) -> int:
        return int(round(self.trial_s / self.dt))

    @property
    def centre(self) -> tuple[float, float]:
        if self.light_centre is not None:
            return self.light_centre
        return (self.arena_size / 2, self.arena_size / 2)

    @property
    def switch_step(self) -> int:
        """First control step that sees the moved source (-1: never)."""
        if self.switch_time_s is None:
            return -1
        return int(round(self.switch_time_s / self.dt))

    def replace(self, **changes) -> WorldConfig:
        return dataclasses.replace(self, **changes)


def _raster_problems(cfg: WorldConfig) -> list[str]:
    if cfg.light_map != "raster":
        return [
            f"{name}: only for light_map = 'raster'"
            for name in ("light_file", "light_sha256", "light_cell")
            if getattr(cfg, name) is not None
        ]
    problems = []
    if cfg.light_file is None and cfg.light_sha256 is None:
        problems.append("light_file: required with light_map = 'raster'")
    sha = cfg.light_sha256
    if sha is not None and not (len(sha) == 64 and all(c in "0123456789abcdef" for c in sha)):
        problems.append(f"light_sha256: not a SHA-256 (64 lower-case hex digits): {sha!r}")
    if cfg.light_cell is not None and not cfg.light_cell > 0:
        problems.append(f"light_cell: must be > 0, got {cfg.light_cell}")
    return problems


# Arenas: the map and its start rule (authors' `random_start`).
ARENA_PRESETS: dict[str, dict] = {
    "circular": {},
    "linear": {"light_map": "linear", "spawn_mode": "edge"},
    "bimodal": {"light_map": "bimodal", "spawn_mode": "edge"},
    "rosenbrock": {"light_map": "rosenbrock", "spawn_mode": "uniform"},
    # The moved light (authors' `circle_corner_30x30`) from 300 s on.
    "dynamic": {"switch_time_s": 300.0},
    # Simulated counterpart of the real-robot test: 8 x 8 m, source at the centre, robots
    # starting about 3.5 m away, every one inside the arena (a box small enough for 10).
    "reality_gap": {
        "arena_size": 8.0,
        "light_radius": 4.0,
        "spawn_radius": 3.5,
        "spawn_box": 1.5,
    },
}

# What a swarm of N robots starts from (METHOD section 9; `world = {start = "linear"}` in a
# spec): "fixed", hebbx's start, the evolved 3 m box at 0.2 m for every N; "sqrt", the box
# grown to constant density (the authors' earlier swarm code, `3 sqrt(N / 14)`); "linear",
# the side grown as N; "rejection", the smallest box in which the authors' whole-set
# rejection finishes (chance 1e-4 per draw). The grown starts keep the authors' 0.4 m.
START_PRESETS: dict[str, dict] = {
    "fixed": {},
    "sqrt": {"spawn_growth": 0.5, "spawn_min_separation": 0.4},
    "linear": {"spawn_growth": 1.0, "spawn_min_separation": 0.4},
    "rejection": {"spawn_scaling": "rejection", "spawn_min_separation": 0.4},
}

# Sensor and world readings: the paper's text (the defaults) or the authors' public code
# (CrazyThymio `utils/Sensors.py`, EC_swarm `Hebbian`); the table is in the README. The code's
# 20 Hz control (CrazyThymio) is the separate option dt = 0.05; its initial weights are the
# controller's `preset = "authors-code"`.
WORLD_PRESETS: dict[str, dict] = {
    "paper-text": {},
    "authors-code": {
        "fault_prob": 26 / 1339,
        "noise_on_empty": True,
        "empty_distance": 2.0,
        "quantise": True,
        "offmap": "wrap",
    },
}


def preset(
    name: str, world_preset: str = "paper-text", start: str = "fixed", **overrides
) -> WorldConfig:
    """A named arena of the paper read under a named preset with a named start rule;
    `overrides` replace any field afterwards."""
    if name not in ARENA_PRESETS:
        raise ValueError(f"arena: unknown arena {name!r} (known: {sorted(ARENA_PRESETS)})")
    if world_preset not in WORLD_PRESETS:
        raise ValueError(
            f"preset: unknown preset {world_preset!r} (known: {sorted(WORLD_PRESETS)})"
        )
    if start not in START_PRESETS:
        raise ValueError(f"start: unknown start {start!r} (known: {sorted(START_PRESETS)})")
    return WorldConfig(
        **{
            **WORLD_PRESETS[world_preset],
            **ARENA_PRESETS[name],
            **START_PRESETS[start],
            **overrides,
        }
    )


ARENAS = tuple(ARENA_PRESETS)
