"""MultiWalkerEnv's per-step Python (pettingzoo 1.25.0), the same arithmetic with less overhead.

Per step, multiwalker spends as much in Python as in Box2D: ``apply_action`` makes eight numpy
scalar calls per walker, ``get_observation`` recomputes the lidar's ray ends from sines, and
``scroll_subroutine`` draws its observation noise one scalar ``normal`` at a time. The functions
here do the same operations on the same values in the same order; only the calls are fewer:

- the motors: one float32 array product where ``apply_action`` makes one per joint (a Python
  number times a float32 scalar is float32 arithmetic, as the array product is);
- the lidar: ray ends from offsets computed once, with the expression's own rounding
  (``x + sin(a) * r`` is ``x + offset``);
- the contacts: ``ContactDetector``'s tests with each body read once and compared by its
  Box2D pointer (pybox2d's ``hash`` of a body, what its ``==`` compares);
- the noise: one ``Generator.normal`` call with the locations and scales of the draws that
  ``scroll_subroutine`` makes one by one, in their order (numpy draws an array element by
  element, each ``loc + scale * z``, as its scalar draw does).

``tests/marl/test_marl_direct.py`` holds hebbx's driver against PettingZoo's ``parallel_env``
step by step, bit for bit. A newer PettingZoo must pass it before its pin moves.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pettingzoo.sisl.multiwalker import multiwalker_base as base

_MOTOR_SPEED = np.array([base.SPEED_HIP, base.SPEED_KNEE] * 2, np.float32)
_MOTOR_TORQUE = np.float32(base.MOTORS_TORQUE)
WORLD_DT = 1.0 / base.FPS
_RAY_DX = [math.sin(1.5 * i / 10.0) * base.LIDAR_RANGE for i in range(10)]
_RAY_DY = [math.cos(1.5 * i / 10.0) * base.LIDAR_RANGE for i in range(10)]
# the scroll value, as scroll_subroutine subtracts it (left to right)
_SCROLL_A = base.VIEWPORT_W / base.SCALE / 5
_VEL_X = base.VIEWPORT_W / base.SCALE
_VEL_Y = base.VIEWPORT_H / base.SCALE


def set_motors(joints: Any, action: np.ndarray) -> None:
    """``BipedalWalker.apply_action`` for a float32 action of shape (4,)."""
    speeds = (_MOTOR_SPEED * np.sign(action)).tolist()
    # np.clip(|a|, 0, 1) is np.minimum(|a|, 1) for every float (NaN too), and cheaper
    torques = (_MOTOR_TORQUE * np.minimum(np.abs(action), 1)).tolist()
    for joint, speed, torque in zip(joints, speeds, torques, strict=True):
        joint.motorSpeed = speed
        joint.maxMotorTorque = torque


def walker_observation(walker: Any) -> list[float]:
    """``BipedalWalker.get_observation``: the 24 values of one walker's own sensors."""
    hull, joints, world = walker.hull, walker.joints, walker.world
    pos = hull.position
    vel = hull.linearVelocity
    px, py = pos[0], pos[1]
    for lidar, dx, dy in zip(walker.lidar, _RAY_DX, _RAY_DY, strict=True):
        lidar.fraction = 1.0
        lidar.p1 = pos
        lidar.p2 = (px + dx, py - dy)
        world.RayCast(lidar, pos, lidar.p2)
    j0, j1, j2, j3 = joints
    state = [
        hull.angle,
        2.0 * hull.angularVelocity / base.FPS,
        0.3 * vel.x * _VEL_X / base.FPS,
        0.3 * vel.y * _VEL_Y / base.FPS,
        j0.angle,
        j0.speed / base.SPEED_HIP,
        j1.angle + 1.0,
        j1.speed / base.SPEED_KNEE,
        1.0 if walker.legs[1].ground_contact else 0.0,
        j2.angle,
        j2.speed / base.SPEED_HIP,
        j3.angle + 1.0,
        j3.speed / base.SPEED_KNEE,
        1.0 if walker.legs[3].ground_contact else 0.0,
    ]
    state += [lidar.fraction for lidar in walker.lidar]
    return state


def scroll_subroutine(env: Any) -> tuple[np.ndarray, list[bool], list[np.ndarray]]:
    """``MultiWalkerEnv.scroll_subroutine``: rewards, dones and observations after a step."""
    n, walkers = env.n_walkers, env.walkers
    package, length = env.package, env.package_length
    pos_noise, angle_noise = env.position_noise, env.angle_noise
    xpos = np.zeros(n)
    rewards = np.zeros(n)
    own: list[list[float] | None] = []
    locs: list[float] = []
    scales: list[float] = []
    sizes: list[int] = []  # noise draws per walker (0 if its hull is gone)
    package_x, package_y = package.position.x, package.position.y
    package_angle = package.angle
    positions = [w.hull.position if w.hull is not None else None for w in walkers]
    for i, walker in enumerate(walkers):
        if walker.hull is None:
            own.append(None)
            sizes.append(0)
            continue
        x, y = positions[i].x, positions[i].y
        xpos[i] = x
        walker_obs = walker_observation(walker)
        own.append(walker_obs)
        drawn = len(locs)
        for j in (i - 1, i + 1):
            if j < 0 or j == n or walkers[j].hull is None:
                continue  # zeros, no draw
            locs += [(positions[j].x - x) / length, (positions[j].y - y) / length]
            scales += [pos_noise, pos_noise]
        locs += [(package_x - x) / length, (package_y - y) / length, package_angle]
        scales += [pos_noise, pos_noise, angle_noise]
        sizes.append(len(locs) - drawn)
        shaping = -5.0 * abs(walker_obs[0])
        rewards[i] = shaping - env.prev_shaping[i]
        env.prev_shaping[i] = shaping
    noise = env.np_random.normal(locs, scales).tolist() if locs else []
    obs: list[np.ndarray] = []
    taken = 0
    for i, walker_obs in enumerate(own):
        if walker_obs is None:
            obs.append(np.zeros_like(env.observation_space[i].low))
            continue
        drawn = noise[taken : taken + sizes[i]]
        taken += sizes[i]
        neighbours: list[float] = []
        for j in (i - 1, i + 1):
            if j < 0 or j == n or walkers[j].hull is None:
                neighbours += [0.0, 0.0]
            else:
                neighbours += drawn[:2]
                drawn = drawn[2:]
        obs.append(np.array(walker_obs + neighbours + drawn))
    package_shaping = env.forward_reward * 130 * package_x / base.SCALE
    rewards += package_shaping - env.prev_package_shaping
    env.prev_package_shaping = package_shaping
    env.scroll = xpos.mean() - _SCROLL_A - (n - 1) * base.WALKER_SEPERATION * base.TERRAIN_STEP
    done = [False] * n
    for i, (fallen, walker) in enumerate(zip(env.fallen_walkers, walkers, strict=True)):
        if fallen:
            rewards[i] += env.fall_reward
            if env.remove_on_fall:
                walker._destroy()
            if not env.terminate_on_fall:
                rewards[i] += env.terminate_reward
            done[i] = True
    if (
        (env.terminate_on_fall and np.sum(env.fallen_walkers) > 0)
        or env.game_over
        or package.position.x < 0
    ):
        rewards += env.terminate_reward
        done = [True] * n
    elif package.position.x > (env.terrain_length - base.TERRAIN_GRASS) * base.TERRAIN_STEP:
        done = [True] * n
    return rewards, done, obs


class ContactDetector(base.contactListener):
    """``multiwalker_base.ContactDetector``: which hulls fell, whether the package touched
    something other than a hull, which lower legs touch something."""

    def __init__(self, env: Any) -> None:
        base.contactListener.__init__(self)
        self.env = env

    def BeginContact(self, contact: Any) -> None:  # noqa: N802 (Box2D's name)
        env = self.env
        a, b = hash(contact.fixtureA.body), hash(contact.fixtureB.body)
        package = hash(env.package)
        hulls = []
        for i, walker in enumerate(env.walkers):
            if walker.hull is not None:
                hull = hash(walker.hull)
                hulls.append(hull)
                if (hull == a and package != b) or (hull == b and package != a):
                    env.fallen_walkers[i] = True
        if (package == a and b not in hulls) or (package == b and a not in hulls):
            env.game_over = True
        self._touch(a, b, True)

    def EndContact(self, contact: Any) -> None:  # noqa: N802 (Box2D's name)
        self._touch(hash(contact.fixtureA.body), hash(contact.fixtureB.body), False)

    def _touch(self, a: int, b: int, touching: bool) -> None:
        for walker in self.env.walkers:
            if walker.hull is not None:
                for leg in (walker.legs[1], walker.legs[3]):
                    if hash(leg) in (a, b):
                        leg.ground_contact = touching


def install_contact_detector(env: Any) -> None:
    """Replace the listener ``MultiWalkerEnv.reset`` installs (call after every reset); the
    world holds no reference to it, so the env keeps one, as reset does."""
    env.world.contactListener_bug_workaround = ContactDetector(env)
    env.world.contactListener = env.world.contactListener_bug_workaround
