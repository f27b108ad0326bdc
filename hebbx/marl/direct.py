"""multiwalker_v9 and waterworld_v4 stepped without PettingZoo's wrappers, with
``parallel_env``'s exact results.

``parallel_env`` steps the AEC env one agent at a time through two wrappers and the
AEC-to-parallel conversion; that bookkeeping (attribute forwarding, action-space checks,
``last()`` calls, dict rebuilding) costs about a fifth of a multiwalker step and a third of a
waterworld one. The drivers here step the same environment object (``MultiWalkerEnv``,
``WaterworldBase``, built with the same arguments) in the same order with the same action
arrays, and return what the conversion returns.

- ``DirectMultiwalker``: observations of every agent on the step, rewards as ``0 + reward``
  (the conversion's sum over the cycle, whose earlier terms are integer zeros), the 500-step
  limit as a termination (multiwalker's own convention), and no agents left once any is
  done. The env's own per-step Python (motors, sensors, noise, contacts, rewards) runs as
  ``hebbx.marl.multiwalker_step`` writes it: the same arithmetic in fewer calls. It stands in
  only where the episode ends for every walker at once (``terminate_on_fall=True``, the
  default and the paper's setting).
- ``DirectWaterworld``: each pursuer's step in turn, ``hebbx.marl.waterworld_step.push`` for
  all but the last and ``WaterworldBase.step`` itself for the last (it moves the world); the
  rewards summed over the cycle in the conversion's order (each pursuer's step leaves every
  agent a control reward, the last one's also the behaviour reward), the step limit as a
  truncation, observations from ``hebbx.marl.waterworld_obs`` as ``make_env`` installs them.

``tests/marl/test_marl_direct.py`` compares both with ``parallel_env`` step by step.
``supports`` says where a driver stands in; elsewhere ``make_env`` returns PettingZoo's
``parallel_env``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

PETTINGZOO_VERSION = "1.25.0"  # the pin of the marl extra (pyproject.toml)


def supports(name: str, kwargs: Mapping[str, Any]) -> bool:
    """Whether ``driver(name)(**kwargs)`` gives ``parallel_env(**kwargs)``'s results: no
    rendering, the PettingZoo whose code the drivers follow (another version gets its own
    env), and for multiwalker a fall ending the episode."""
    if kwargs.get("render_mode") is not None or not pinned_pettingzoo():
        return False
    if name == "multiwalker":
        return kwargs.get("terminate_on_fall", True) is True
    return name == "waterworld"


def driver(name: str) -> type:
    """The driver class of ``name`` (where ``supports`` says it stands in)."""
    return {"multiwalker": DirectMultiwalker, "waterworld": DirectWaterworld}[name]


def pinned_pettingzoo() -> bool:
    """Whether the installed PettingZoo is the one hebbx's env code follows."""
    import pettingzoo

    return pettingzoo.__version__ == PETTINGZOO_VERSION


class _Driver:
    """The ``ParallelEnv`` surface hebbx uses: ``possible_agents``, ``agents``, ``reset``,
    ``step``, ``observation_space``, ``action_space``, ``close``, over ``self.env``."""

    render_mode = None  # rendering is never on (envs.env_kwargs)

    def __init__(self, env: Any, agent_prefix: str) -> None:
        self.env = env
        self.possible_agents = [f"{agent_prefix}_{i}" for i in range(len(env.action_space))]
        self.agents: list[str] = []
        self._action_spaces = dict(zip(self.possible_agents, env.action_space, strict=True))
        for space in env.action_space:  # what the drivers' action checks assume
            if not (np.all(space.low == -1) and np.all(space.high == 1)):
                raise ValueError(f"{type(self).__name__}: unexpected action space {space}")
        self._observation_spaces = dict(
            zip(self.possible_agents, env.observation_space, strict=True)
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
        self._after_reset()
        self.agents = self.possible_agents[:]
        observations = {a: self.env.observe(i) for i, a in enumerate(self.agents)}
        return observations, {a: {} for a in self.agents}

    def _after_reset(self) -> None:
        pass

    def _ended(self) -> None:
        if not self.agents:
            raise RuntimeError(f"{type(self).__name__}.step after the episode ended: reset first")

    def close(self) -> None:
        self.env.close()


class DirectMultiwalker(_Driver):
    metadata = {"name": "multiwalker_v9", "is_parallelizable": True}

    def __init__(self, **kwargs: Any) -> None:
        from pettingzoo.sisl.multiwalker.multiwalker_base import MultiWalkerEnv

        from hebbx.marl import multiwalker_step  # imports PettingZoo: only when one is built

        if not supports("multiwalker", kwargs):
            raise ValueError(f"DirectMultiwalker cannot stand in for parallel_env({kwargs})")
        super().__init__(MultiWalkerEnv(**kwargs), "walker")
        self._internals = multiwalker_step
        for space in self.env.action_space:  # what _checked and set_motors assume
            if space.shape != (4,):
                raise ValueError(f"DirectMultiwalker: unexpected action space {space}")

    def _after_reset(self) -> None:
        self._internals.install_contact_detector(self.env)

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        self._ended()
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


class DirectWaterworld(_Driver):
    metadata = {"name": "waterworld_v4", "is_parallelizable": True}

    def __init__(self, **kwargs: Any) -> None:
        from pettingzoo.sisl.waterworld.waterworld_base import WaterworldBase

        from hebbx.marl import waterworld_obs, waterworld_step

        if not supports("waterworld", kwargs):
            raise ValueError(f"DirectWaterworld cannot stand in for parallel_env({kwargs})")
        super().__init__(WaterworldBase(**kwargs), "pursuer")
        self._internals = waterworld_step
        waterworld_obs.install(self.env)
        for space in self.env.action_space:  # what _checked's shortcut assumes
            if space.dtype != np.float32 or space.shape != (2,):
                raise ValueError(f"DirectWaterworld: unexpected action space {space}")

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        self._ended()
        env, agents = self.env, self.agents
        last = len(agents) - 1
        # the conversion's sums start from integer zeros; each pursuer's step then leaves
        # every agent its control reward (the AEC env's rewards), the last step also the
        # behaviour reward, added to the control one before it joins the sum
        rewards: dict[str, Any] = dict.fromkeys(agents, 0)
        for i, agent in enumerate(agents):
            action = self._checked(agent, actions[agent])
            if i < last:
                others, own = self._internals.push(env, i, action)
                for j, other in enumerate(agents):
                    rewards[other] += own if j == i else others
            else:
                env.step(action, i, True)
                control, behaviour = env.control_rewards, env.last_rewards
                for j, other in enumerate(agents):
                    rewards[other] += control[j] + behaviour[j]
        truncated = env.frames >= env.max_cycles
        # waterworld never sets last_dones (all False from reset): the AEC env's terminations
        terminations = dict(zip(agents, env.last_dones, strict=True))
        truncations = dict.fromkeys(agents, truncated)
        observations = {a: env.observe(i) for i, a in enumerate(agents)}
        infos: dict[str, dict] = {a: {} for a in agents}
        if truncated or any(terminations.values()):
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _checked(self, agent: str, action: Any) -> Any:
        """The action as the env sees it: as given where the space contains it, else clipped
        to the space (the ClipOutOfBoundsWrapper); no cast (the AEC env passes it on)."""
        if (
            isinstance(action, np.ndarray)
            and action.dtype == np.float32
            and action.shape == (2,)
            and all(-1.0 <= x <= 1.0 for x in action.tolist())  # False for NaN
        ):
            return action
        space = self._action_spaces[agent]
        if not space.contains(action):
            action = np.asarray(action)
            if np.isnan(action).any():
                raise ValueError(f"action of {agent} is NaN")
            if action.shape != space.shape:
                raise ValueError(f"action should have shape {space.shape}, has {action.shape}")
            action = np.clip(action, space.low, space.high)
        return action
