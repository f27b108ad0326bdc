"""``WaterworldBase.step`` for a pursuer that is not the cycle's last (pettingzoo 1.25.0), the
same arithmetic with less overhead.

Every pursuer's step scales its action, caps the thrust, adds it to the pursuer's velocity,
clips the speed and leaves each agent a control reward (the thrust penalty, split by
``local_ratio``); only the last pursuer's step also moves the world. ``push`` does the first
part with the same operations on the same values, minus the calls that cost more than their
arithmetic:

- the thrust as ``np.linalg.norm`` computes a vector's (``sqrt(x.dot(x))``, the same BLAS dot);
- the velocity as pymunk's ``Vec2d`` adds the array (a Python float plus a float32 element is
  float32 arithmetic), clipped by the ufunc ``np.clip`` ends in;
- the control rewards as two Python floats, not an array: every agent but the pusher gets
  ``(penalty / n) * 1.0 * (1 - local_ratio)`` (``np.ones`` multiplies by one, exactly), the
  pusher that plus ``penalty * local_ratio``; float64 arithmetic either way.

``tests/marl/test_marl_direct.py`` compares ``push`` with PettingZoo's step on the same states.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hebbx.marl.waterworld_obs import CLIP


def push(env: Any, agent_id: int, action: Any) -> tuple[float, float]:
    """Pursuer ``agent_id``'s thrust applied to its velocity; returns the control rewards it
    leaves (every other agent's, its own)."""
    max_accel = env.pursuer_max_accel
    action = (np.asarray(action) * max_accel).reshape(2)
    thrust = np.sqrt(action.dot(action))
    if thrust > max_accel:
        action = action * (max_accel / thrust)
    body = env.pursuers[agent_id].body
    speed = env.pursuer_speed
    vx, vy = CLIP(np.asarray(body.velocity + action * env.pixel_scale), -speed, speed)
    body.velocity = vx, vy  # Pursuers.reset_velocity
    penalty = env.thrust_penalty * math.sqrt((action**2).sum())
    others = (penalty / env.n_pursuers) * (1 - env.local_ratio)
    return others, others + penalty * env.local_ratio
