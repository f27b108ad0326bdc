"""Shared parts of MADDPG and MATD3: replay buffer, exploration noise, target updates.

``MARLConfig`` (the hyper-parameters, with their sources) lives in ``hebbx.marl.config`` and
is re-exported here. Network sizes come from the paper, not AgileRL:
the paper's Table "Parameters of simulated environment" gives MADDPG 891,915 / 4,135,515 and
MATD3 1,380,918 / 7,180,250 parameters (multiwalker / waterworld). Per agent, an actor
obs->400->300->act and critic(s) (all obs + all actions)->400->300->1, with biases, give
exactly 3 x (134,304 + 163,001) = 891,915 and 3 x (134,304 + 2 x 163,001) = 1,380,918 for
multiwalker, and 5 x (218,102 + 609,001) = 4,135,515 for waterworld; the paper's 7,180,250
for MATD3 on waterworld is 7,180,520 with two digits swapped. Target networks are not counted.
The networks themselves (AgileRL's construction at the paper's date, or plain) are built in
``hebbx.marl.networks``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from hebbx.marl.config import Algorithm, MARLConfig, NoiseKind

__all__ = [
    "Algorithm",
    "MARLConfig",
    "NoiseKind",
    "ReplayBuffer",
    "ActionNoise",
    "critic_input",
    "soft_update",
    "init_seed",
]


def critic_input(obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """(B, n, obs_dim), (B, n, act_dim) -> (B, n*obs_dim + n*act_dim), agent-major."""
    return torch.cat([obs.flatten(1), actions.flatten(1)], dim=1)


@torch.no_grad()
def soft_update(params: list[torch.Tensor], targets: list[torch.Tensor], tau: float) -> None:
    """Polyak averaging of each target tensor in place: theta' <- tau * theta + (1 - tau) *
    theta'. One multi-tensor call per operation instead of two per tensor: the same
    elementwise arithmetic, bit for bit."""
    if len(params) != len(targets):
        raise ValueError("soft_update: the networks differ in their parameters")
    torch._foreach_mul_(targets, 1.0 - tau)
    torch._foreach_add_(targets, params, alpha=tau)


def init_seed(seed_sequence: np.random.SeedSequence) -> int:
    """A torch seed derived from a SeedSequence (64 bits, non-negative)."""
    return int(seed_sequence.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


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
