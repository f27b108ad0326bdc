"""multiwalker_v9 stepped without PettingZoo's wrappers, with ``parallel_env``'s exact results.

``parallel_env`` steps the AEC env one agent at a time through two wrappers and the
AEC-to-parallel conversion; on this machine that bookkeeping (attribute forwarding, action-space
checks, ``last()`` calls, dict rebuilding) costs about a fifth of a multiwalker step, against
Box2D and the lidar that do the work. ``DirectMultiwalker`` drives the same environment object
(``MultiWalkerEnv``, built with the same arguments) in the same order with the same action arrays,
and returns what the conversion returns: observations of every agent on the step, rewards as
``0 + reward`` (the conversion's sum over the cycle, whose earlier terms are integer zeros),
the 500-step limit as a termination (multiwalker's own convention), and no agents left once any
is done. ``tests/marl/test_marl_direct.py`` compares both step by step.

It stands in only where the episode ends for every walker at once (``terminate_on_fall=True``,
the default and the paper's setting); ``supports`` says when. Otherwise ``make_env`` returns
PettingZoo's ``parallel_env``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np


def supports(name: str, kwargs: Mapping[str, Any]) -> bool:
    """Whether ``DirectMultiwalker(**kwargs)`` gives ``parallel_env(**kwargs)``'s results."""
    return (
        name == "multiwalker"
        and kwargs.get("terminate_on_fall", True) is True
        and kwargs.get("render_mode") is None
    )


class DirectMultiwalker:
    """The ``ParallelEnv`` surface hebbx uses: ``possible_agents``, ``agents``, ``reset``,
    ``step``, ``observation_space``, ``action_space``, ``close``."""

    metadata = {"name": "multiwalker_v9", "is_parallelizable": True}
    render_mode = None  # rendering is never on (envs.env_kwargs)

    def __init__(self, **kwargs: Any) -> None:
        from pettingzoo.sisl.multiwalker.multiwalker_base import MultiWalkerEnv

        if not supports("multiwalker", kwargs):
            raise ValueError(f"DirectMultiwalker cannot stand in for parallel_env({kwargs})")
        self.env = MultiWalkerEnv(**kwargs)
        self.possible_agents = [f"walker_{i}" for i in range(self.env.n_walkers)]
        self.agents: list[str] = []
        self._action_spaces = dict(zip(self.possible_agents, self.env.action_space, strict=True))
        self._observation_spaces = dict(
            zip(self.possible_agents, self.env.observation_space, strict=True)
        )

    def observation_space(self, agent: str) -> Any:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> Any:
        return self._action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: Any = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None:
            self.env._seed(seed=seed)
        self.env.reset()
        self.agents = self.possible_agents[:]
        observations = {a: self.env.observe(i) for i, a in enumerate(self.agents)}
        return observations, {a: {} for a in self.agents}

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("DirectMultiwalker.step after the episode ended: reset first")
        env, agents = self.env, self.agents
        last = len(agents) - 1
        for i, agent in enumerate(agents):
            env.step(self._checked(agent, actions[agent]), i, i == last)
        over = env.frames >= env.max_cycles
        observations = {a: env.observe(i) for i, a in enumerate(agents)}
        rewards = {a: 0 + np.float64(env.last_rewards[i]) for i, a in enumerate(agents)}
        terminations = {a: True if over else env.last_dones[i] for i, a in enumerate(agents)}
        truncations = {a: False for a in agents}
        infos: dict[str, dict] = {a: {} for a in agents}
        if any(terminations.values()):
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _checked(self, agent: str, action: Any) -> np.ndarray:
        """The action as the wrappers pass it on: clipped to the space if outside it (the
        ClipOutOfBoundsWrapper), then a float32 copy (the AEC env's ``step``)."""
        space = self._action_spaces[agent]
        fast_ok = (
            isinstance(action, np.ndarray)
            and action.dtype == np.float32
            and action.shape == space.shape
            and bool(np.all(action >= space.low))
            and bool(np.all(action <= space.high))
        )
        if not fast_ok and not space.contains(action):
            action = np.asarray(action)
            if action.shape != space.shape:
                raise ValueError(f"action should have shape {space.shape}, has {action.shape}")
            action = np.clip(action, space.low, space.high)
        return np.array(action, dtype=np.float32)

    def close(self) -> None:
        self.env.close()
