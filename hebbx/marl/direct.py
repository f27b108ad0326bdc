"""multiwalker_v9 stepped without PettingZoo's wrappers, with ``parallel_env``'s exact results.

``parallel_env`` steps the AEC env one agent at a time through two wrappers and the
AEC-to-parallel conversion; that bookkeeping (attribute forwarding, action-space checks,
``last()`` calls, dict rebuilding) costs about a fifth of a multiwalker step. ``DirectMultiwalker``
drives the same environment object (``MultiWalkerEnv``, built with the same arguments) in the
same order with the same action arrays, and returns what the conversion returns: observations
of every agent on the step, rewards as ``0 + reward`` (the conversion's sum over the cycle,
whose earlier terms are integer zeros), the 500-step limit as a termination (multiwalker's own
convention), and no agents left once any is done. The env's own per-step Python (motors,
sensors, noise, contacts, rewards) runs as ``hebbx.marl.multiwalker_step`` writes it: the same
arithmetic in fewer calls. ``tests/marl/test_marl_direct.py`` compares both step by step.

It stands in only where the episode ends for every walker at once (``terminate_on_fall=True``,
the default and the paper's setting); ``supports`` says when. Otherwise ``make_env`` returns
PettingZoo's ``parallel_env``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

PETTINGZOO_VERSION = "1.25.0"  # the pin of the marl extra (pyproject.toml)


def supports(name: str, kwargs: Mapping[str, Any]) -> bool:
    """Whether ``DirectMultiwalker(**kwargs)`` gives ``parallel_env(**kwargs)``'s results:
    multiwalker, a fall ending the episode, no rendering, and the PettingZoo whose code
    ``hebbx.marl.multiwalker_step`` follows (another version gets its own env)."""
    return (
        name == "multiwalker"
        and pinned_pettingzoo()
        and kwargs.get("terminate_on_fall", True) is True
        and kwargs.get("render_mode") is None
    )


def pinned_pettingzoo() -> bool:
    """Whether the installed PettingZoo is the one hebbx's env code follows."""
    import pettingzoo

    return pettingzoo.__version__ == PETTINGZOO_VERSION


class DirectMultiwalker:
    """The ``ParallelEnv`` surface hebbx uses: ``possible_agents``, ``agents``, ``reset``,
    ``step``, ``observation_space``, ``action_space``, ``close``."""

    metadata = {"name": "multiwalker_v9", "is_parallelizable": True}
    render_mode = None  # rendering is never on (envs.env_kwargs)

    def __init__(self, **kwargs: Any) -> None:
        from pettingzoo.sisl.multiwalker.multiwalker_base import MultiWalkerEnv

        from hebbx.marl import multiwalker_step  # imports PettingZoo: only when one is built

        if not supports("multiwalker", kwargs):
            raise ValueError(f"DirectMultiwalker cannot stand in for parallel_env({kwargs})")
        self.env = MultiWalkerEnv(**kwargs)
        self._internals = multiwalker_step
        self.possible_agents = [f"walker_{i}" for i in range(self.env.n_walkers)]
        self.agents: list[str] = []
        self._action_spaces = dict(zip(self.possible_agents, self.env.action_space, strict=True))
        for space in self.env.action_space:  # what _checked and set_motors assume
            if space.shape != (4,) or not (np.all(space.low == -1) and np.all(space.high == 1)):
                raise ValueError(f"DirectMultiwalker: unexpected action space {space}")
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
        self._internals.install_contact_detector(self.env)
        self.agents = self.possible_agents[:]
        observations = {a: self.env.observe(i) for i, a in enumerate(self.agents)}
        return observations, {a: {} for a in self.agents}

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("DirectMultiwalker.step after the episode ended: reset first")
        env, agents, internals = self.env, self.agents, self._internals
        # MultiWalkerEnv.step for each agent in turn, the last one stepping the world
        # (pettingzoo 1.25.0), its Python parts as hebbx.marl.multiwalker_step does them
        for i, agent in enumerate(agents):
            walker = env.walkers[i]
            assert walker.hull is not None, i
            internals.set_motors(walker.joints, self._checked(agent, actions[agent]))
        env.world.Step(internals.WORLD_DT, 6 * 30, 2 * 30)
        step_rewards, env.last_dones, env.last_obs = internals.scroll_subroutine(env)
        global_reward = step_rewards.mean()
        local_reward = step_rewards * env.local_ratio
        env.last_rewards = global_reward * (1.0 - env.local_ratio) + local_reward * env.local_ratio
        env.frames = env.frames + 1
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
        """The action as the env sees it: clipped to the space if outside it (the
        ClipOutOfBoundsWrapper), then as float32 (the AEC env's ``step``)."""
        space = self._action_spaces[agent]
        if (
            isinstance(action, np.ndarray)
            and action.dtype == np.float32
            and action.shape == space.shape
            and all(-1.0 <= x <= 1.0 for x in action.tolist())  # False for NaN
        ):
            return action
        if not space.contains(action):
            action = np.asarray(action)
            if action.shape != space.shape:
                raise ValueError(f"action should have shape {space.shape}, has {action.shape}")
            action = np.clip(action, space.low, space.high)
        return np.array(action, dtype=np.float32)

    def close(self) -> None:
        self.env.close()
