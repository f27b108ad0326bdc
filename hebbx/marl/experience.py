"""What MADDPG and MATD3 train from: the replay buffer of joint transitions and the
exploration noise added to the actors' actions."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from hebbx.marl.config import MARLConfig


@dataclass
class ReplayBuffer:
    """A numpy ring buffer of joint transitions (all agents of one parallel step together)."""

    capacity: int
    n_agents: int
    obs_dim: int
    act_dim: int
    size: int = 0
    cursor: int = 0
    arrays: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.arrays:
            n, c = self.n_agents, self.capacity
            self.arrays = {
                "obs": np.zeros((c, n, self.obs_dim), np.float32),
                "actions": np.zeros((c, n, self.act_dim), np.float32),
                "rewards": np.zeros((c, n), np.float32),
                "next_obs": np.zeros((c, n, self.obs_dim), np.float32),
                "dones": np.zeros((c, n), np.float32),
            }

    def __len__(self) -> int:
        return self.size

    def add(self, **transition: np.ndarray) -> None:
        """Store one joint transition: obs, actions, rewards, next_obs, dones (per agent)."""
        if set(transition) != set(self.arrays):
            raise ValueError(f"ReplayBuffer.add: expected fields {sorted(self.arrays)}")
        for key, value in transition.items():
            self.arrays[key][self.cursor] = value
        self.cursor = (self.cursor + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Uniform with replacement (as AgileRL's buffer) over the stored transitions."""
        if self.size == 0:
            raise ValueError("ReplayBuffer.sample: the buffer is empty")
        idx = rng.integers(0, self.size, size=batch_size)
        return {k: v[idx] for k, v in self.arrays.items()}

    def state_dict(self) -> dict[str, Any]:
        """Only the filled part travels (as torch tensors, loadable with weights_only)."""
        return {
            "capacity": self.capacity,
            "size": self.size,
            "cursor": self.cursor,
            "arrays": {k: torch.from_numpy(v[: self.size].copy()) for k, v in self.arrays.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(
                f"checkpoint buffer capacity {state['capacity']} != config {self.capacity}"
            )
        self.size, self.cursor = int(state["size"]), int(state["cursor"])
        for k, v in state["arrays"].items():
            self.arrays[k][: self.size] = v.numpy()


class ActionNoise:
    """Exploration noise per agent and action dimension, drawn from a numpy Generator.

    ``ou``: AgileRL's Ornstein-Uhlenbeck process x <- x + theta (mu - x) dt + scale sqrt(dt) N(0,1),
    reset to 0 at every episode start. ``gaussian``: N(mu, scale) independently every step.
    """

    def __init__(self, cfg: MARLConfig, n_agents: int, act_dim: int) -> None:
        self.cfg = cfg
        self.state = np.zeros((n_agents, act_dim), dtype=np.float64)

    def reset(self) -> None:
        self.state[:] = 0.0

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        c = self.cfg
        z = rng.standard_normal(self.state.shape)
        if c.noise == "gaussian":
            return c.mean_noise + c.expl_noise * z
        self.state = (
            self.state
            + c.theta * (c.mean_noise - self.state) * c.dt
            + c.expl_noise * np.sqrt(c.dt) * z
        )
        return self.state.copy()
