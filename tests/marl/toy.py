"""A tiny two-agent cooperative continuous task with PettingZoo's parallel API, for tests.

Every step a target g ~ U[-1.5, 1.5] is drawn and both agents observe (g / 1.5, step / length).
Both agents then receive the shared reward -(a_0 + a_1 - g)^2 for their actions
a_0, a_1 in [-1, 1]: the target is reachable only together, and one agent alone cannot
cancel its partner's mistake. An episode lasts ``length`` steps and ends by truncation.
A policy that always outputs 0 has expected return -length * E[g^2] = -0.75 * length;
the optimum is 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces


class CooperativeTarget:
    metadata = {"name": "cooperative_target_v0", "render_modes": []}

    def __init__(self, length: int = 10) -> None:
        self.length = length
        self.possible_agents = ["agent_0", "agent_1"]
        self.agents: list[str] = []
        self._obs_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._rng = np.random.default_rng(0)
        self._t = 0
        self._goal = 0.0

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space

    def _observe(self, agents: list[str]) -> dict[str, np.ndarray]:
        o = np.array([self._goal / 1.5, self._t / self.length], dtype=np.float32)
        return {a: o.copy() for a in agents}

    def reset(self, seed: int | None = None, options: Any = None) -> tuple[dict, dict]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self._t = 0
        self._goal = float(self._rng.uniform(-1.5, 1.5))
        return self._observe(self.agents), {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        total = sum(float(np.clip(actions[a], -1, 1)[0]) for a in self.agents)
        reward = -((total - self._goal) ** 2)
        agents = list(self.agents)
        self._t += 1
        self._goal = float(self._rng.uniform(-1.5, 1.5))
        done = self._t >= self.length
        obs = self._observe(agents)  # PettingZoo: agents that just finished still get obs
        if done:
            self.agents = []
        return (
            obs,
            {a: reward for a in agents},
            {a: False for a in agents},
            {a: done for a in agents},
            {a: {} for a in agents},
        )

    def close(self) -> None:
        pass
