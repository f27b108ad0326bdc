"""WaterworldBase.observe_list (pettingzoo 1.25.0), all pursuers and objects at once.

PettingZoo computes a pursuer's sensor readings one object at a time (``get_sensor_reading``:
about fifteen numpy calls on arrays of 30) for every obstacle, evader, poison and other
pursuer: 100 calls per step with 5 pursuers, most of a waterworld step. ``observe_list``
here reads each body once and does the same operations on every (pursuer, object) pair
stacked:

- the projections on the sensors stay one ``matmul`` of a pursuer's sensors (30, 2) by a
  (2, 1) column per pair, now as one stacked ``matmul``: numpy runs the same inner routine
  for each item (the items' shapes and strides are PettingZoo's), so they round as before;
- everything else is elementwise (differences, squares, divisions, comparisons, clipping,
  masks) or a min / argmin over the same values in the same order, which round alike
  however stacked; the barrier readings likewise (``get_sensor_barrier_readings``);
- an object's radius is squared by Python's ``**`` as PettingZoo squares it.

The result is bit for bit PettingZoo's; ``tests/marl/test_marl_waterworld_obs.py`` compares
both on the same states along episodes. Stepping still depends on pymunk's contact order
(``hebbx.marl.envs``), which this does not touch.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np


def supports(env: Any) -> bool:
    """Whether ``observe_list`` can stand in for this env's: at least one object of every kind
    (PettingZoo's fails on an empty kind) and every pursuer with the same number of sensors."""
    return bool(env.obstacles and env.evaders and env.poisons and env.pursuers) and all(
        p._sensors.shape == (env.n_sensors, 2) for p in env.pursuers
    )


def install(env: Any) -> None:
    """Make this ``WaterworldBase`` instance's ``observe_list`` this module's wherever it
    ``supports`` the env's objects (known only once ``reset`` has made them)."""
    own = env.observe_list

    def observe() -> list[np.ndarray]:
        return observe_list(env) if supports(env) else own()

    env.observe_list = observe


def observe_list(env: Any) -> list[np.ndarray]:
    """Every pursuer's observation, as ``WaterworldBase.observe_list`` returns it."""
    pursuers, n_sensors = env.pursuers, env.n_sensors
    n_pursuers = len(pursuers)
    n_obstacles, n_evaders, n_poisons = len(env.obstacles), len(env.evaders), len(env.poisons)
    others = [*env.obstacles, *env.evaders, *env.poisons]
    n_others = len(others)
    # every object as the pursuers see it: the others, then the pursuers themselves
    bodies = [o.body for o in others] + [p.body for p in pursuers]
    positions, velocities = _kinematics(bodies)
    radii = [o.radius for o in others] + [p.radius for p in pursuers]
    squared_radii = np.array([r**2 for r in radii])
    radii = np.array(radii)
    top_speeds = np.array(
        [0.0] * n_obstacles
        + [env.evader_speed] * n_evaders
        + [env.poison_speed] * n_poisons
        + [env.pursuer_speed] * n_pursuers
    )
    seen, own = _pairs(n_others, n_pursuers)
    for p in pursuers:
        p.center = p.body.position  # get_sensor_reading's side effect
    sensors = np.array([p._sensors for p in pursuers])  # (P, n_sensors, 2)
    reach = np.array([p.sensor_range for p in pursuers])[:, None, None]
    max_speed = np.array([p.max_speed for p in pursuers])

    offsets = positions[seen] - positions[own][:, None, :]  # (P, K, 2)
    relative = velocities[seen] - velocities[own][:, None, :]
    k = seen.shape[1]
    columns = (n_pursuers, k, 2, 1)
    projected = np.matmul(sensors[:, None], offsets.reshape(columns))[..., 0]  # (P, K, n)
    scale = top_speeds[seen] + max_speed[:, None]
    speeds = np.matmul(sensors[:, None], relative.reshape(columns))[..., 0] / scale[..., None]
    distance_squared = offsets[..., 0] ** 2 + offsets[..., 1] ** 2  # np.sum of a (2, 1) column
    not_sensed = (
        (projected < 0)
        | (projected - radii[seen][..., None] > reach)
        | (distance_squared[..., None] - projected**2 > squared_radii[seen][..., None])
    )
    distance = CLIP(projected / reach, 0, 1)
    distance[not_sensed] = 1.0
    speeds[not_sensed] = 0.0
    barrier = _barrier_readings(env, sensors, reach, positions[own])

    # each kind's nearest reading per sensor, every pursuer at once: a min / argmin over the
    # same values in the same order as PettingZoo's per-pursuer ones (exact, first on ties)
    bounds = [0, n_obstacles, n_obstacles + n_evaders, n_others, k]
    pursuer_rows, sensor_columns = np.arange(n_pursuers)[:, None], np.arange(n_sensors)[None, :]
    parts = [distance[:, : bounds[1]].min(axis=1), barrier]
    for g in (1, 2, 3):
        if g == 3 and n_pursuers == 1:
            parts += [np.zeros((1, n_sensors))] * (2 if env.speed_features else 1)
            continue
        group = distance[:, bounds[g] : bounds[g + 1]]  # (P, objects, n_sensors)
        parts.append(group.min(axis=1))
        if env.speed_features:
            nearest = group.argmin(axis=1)  # (P, n_sensors)
            group_speeds = speeds[:, bounds[g] : bounds[g + 1]]
            parts.append(group_speeds[pursuer_rows, nearest, sensor_columns])
    touched = [
        (
            1 if p.shape.food_touched_indicator >= 1 else 0,
            1 if p.shape.poison_indicator >= 1 else 0,
        )
        for p in pursuers
    ]
    parts.append(np.array(touched))
    return list(np.concatenate(parts, axis=1))


# the ufunc np.clip ends in (numpy 2's _methods._clip): its Python layers cost more than
# the clipping of these small arrays
CLIP = np._core.umath.clip


@functools.cache
def _pairs(n_others: int, n_pursuers: int) -> tuple[np.ndarray, np.ndarray]:
    """Pursuer i's objects (the others, then every pursuer but i, in PettingZoo's order) and
    each pursuer's own index among the bodies."""
    seen = np.array(
        [[*range(n_others), *(n_others + j for j in range(n_pursuers) if j != i)]
         for i in range(n_pursuers)]
    )  # fmt: skip
    own = n_others + np.arange(n_pursuers)
    seen.flags.writeable = own.flags.writeable = False
    return seen, own


def _kinematics(bodies: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    """The bodies' positions and velocities (each (n, 2), float64): Chipmunk's doubles read
    through pymunk's own C getters, without the ``Vec2d`` each property builds."""
    if _chipmunk is None:
        positions = np.array([tuple(b.position) for b in bodies])
        return positions, np.array([tuple(b.velocity) for b in bodies])
    get_position, get_velocity = _chipmunk.cpBodyGetPosition, _chipmunk.cpBodyGetVelocity
    values = []
    for b in bodies:
        position, velocity = get_position(b._body), get_velocity(b._body)
        values.append((position.x, position.y, velocity.x, velocity.y))
    both = np.array(values).reshape(len(bodies), 2, 2)
    return both[:, 0], both[:, 1]


try:  # pymunk 6's C bindings (pyproject pins pymunk < 7); otherwise the public properties
    from pymunk._chipmunk import lib as _chipmunk
except ImportError:  # pragma: no cover
    _chipmunk = None


def _barrier_readings(
    env: Any, sensors: np.ndarray, reach: np.ndarray, centres: np.ndarray
) -> np.ndarray:
    """``Pursuers.get_sensor_barrier_readings`` of every pursuer: (P, n_sensors)."""
    vectors = sensors * reach
    centres = centres[:, None, :]
    clipped = CLIP(centres + vectors, 0.0, env.pixel_scale) - centres
    ratios = np.divide(
        clipped, vectors, out=np.ones_like(clipped), where=np.abs(vectors) > 1e-8
    )  # fmt: skip
    values = ratios.min(axis=2)
    values[~(values < (1.0 - 1e-4))] = 1.0
    values[values == -0] = 0  # PettingZoo's: every zero becomes +0
    return values
