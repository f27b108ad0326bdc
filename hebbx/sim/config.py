"""Frozen configuration of the swarm world, with the defaults of METHOD.md sections 1-2.

Every *option* of METHOD.md is a field here, so a user can reproduce either the paper's reading
or the authors' reference code. All lengths in metres, times in seconds, light in 0..255.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

LIGHT_MAPS = ("circular", "linear", "bimodal", "rosenbrock")
SPAWN_MODES = ("circle", "edge")


@dataclass(frozen=True)
class WorldConfig:
    # --- arena and light (METHOD 1) ---
    arena_size: float = 30.0  # square arena, origin at a corner; no walls
    light_map: str = "circular"
    light_centre: tuple[float, float] | None = None  # None: the arena centre
    light_radius: float = 15.0  # circular map: light reaches 0 at this distance
    # Dynamic switch: at switch_time_s the source moves; the circular map re-centres there.
    switch_time_s: float | None = None
    switch_centre: tuple[float, float] = (3.0, 3.0)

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

    # --- spawn (METHOD 4) ---
    spawn_mode: str = "circle"  # circle: a point on spawn_radius; edge: x = arena - 3, y ~ U
    spawn_radius: float = 12.0
    spawn_box: float = 3.0
    spawn_min_separation: float = 0.2

    # Neighbour search switches from all-pairs to a cell grid above this swarm size.
    grid_threshold: int = 150  # measured crossover on 2 cores: all-pairs wins below

    def __post_init__(self) -> None:
        problems = []
        if self.light_map not in LIGHT_MAPS:
            problems.append(f"light_map: unknown map {self.light_map!r} (known: {LIGHT_MAPS})")
        if self.spawn_mode not in SPAWN_MODES:
            problems.append(f"spawn_mode: unknown mode {self.spawn_mode!r}")
        for name in ("arena_size", "dt", "trial_s", "robot_radius", "sensor_range", "track"):
            if not getattr(self, name) > 0:
                problems.append(f"{name}: must be > 0, got {getattr(self, name)}")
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


def preset(name: str, **overrides) -> WorldConfig:
    """Named worlds of the paper. `overrides` replace any field afterwards."""
    presets: dict[str, dict] = {
        "circular": {},
        "linear": {"light_map": "linear", "spawn_mode": "edge"},
        "bimodal": {"light_map": "bimodal"},
        "rosenbrock": {"light_map": "rosenbrock"},
        "dynamic": {"switch_time_s": 300.0},
        # Simulated counterpart of the real-robot test: 8 x 8 m, source at the centre,
        # robots starting about 3.5 m away (in a box small enough for 10 robots).
        "reality_gap": {
            "arena_size": 8.0,
            "light_radius": 4.0,
            "spawn_radius": 3.5,
            "spawn_box": 1.5,
        },
    }
    if name not in presets:
        raise ValueError(f"arena: unknown arena {name!r} (known: {sorted(presets)})")
    return WorldConfig(**{**presets[name], **overrides})


ARENAS = ("circular", "linear", "bimodal", "rosenbrock", "dynamic", "reality_gap")


def config_dict(cfg: WorldConfig) -> dict:
    """Plain dict of every field, for records and job hashing."""
    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}

