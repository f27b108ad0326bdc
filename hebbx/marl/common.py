"""Shared parts of MADDPG and MATD3: configuration, networks, replay buffer, exploration noise.

Sources for ``MARLConfig`` (checked 2025-06-24, the paper's "default settings as of
24-06-2025"; AgileRL commit 03307c7, ``tutorials/PettingZoo/agilerl_maddpg.py`` and
``agilerl_matd3.py``, whose ``INIT_HP`` blocks are identical except ``POLICY_FREQ``):
every value below says where it comes from. Network sizes come from the paper, not AgileRL:
the paper's Table "Parameters of simulated environment" gives MADDPG 891,915 / 4,135,515 and
MATD3 1,380,918 / 7,180,250 parameters (multiwalker / waterworld). Per agent, an actor
obs->400->300->act and critic(s) (all obs + all actions)->400->300->1, with biases, give
exactly 3 x (134,304 + 163,001) = 891,915 and 3 x (134,304 + 2 x 163,001) = 1,380,918 for
multiwalker, and 5 x (218,102 + 609,001) = 4,135,515 for waterworld; the paper's 7,180,250
for MATD3 on waterworld is 7,180,520 with two digits swapped. Target networks are not counted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
import torch
from torch import nn

Algorithm = Literal["maddpg", "matd3"]
NoiseKind = Literal["ou", "gaussian"]


@dataclass(frozen=True)
class MARLConfig:
    """Hyper-parameters of MADDPG / MATD3 training (defaults: AgileRL PettingZoo tutorials)."""

    algorithm: Algorithm = "maddpg"
    # Paper Table (parameter counts), see module docstring. AgileRL tutorials: [32] (MATD3) or a
    # CNN (MADDPG on Atari); AgileRL class default: MLP encoder [16, 16] + head [64].
    actor_hidden: tuple[int, ...] = (400, 300)
    critic_hidden: tuple[int, ...] = (400, 300)
    batch_size: int = 32  # tutorials BATCH_SIZE (configs/training/multi_agent/*.yaml: 64)
    lr_actor: float = 1e-3  # tutorials LR_ACTOR (yaml: 1e-4)
    lr_critic: float = 1e-3  # tutorials LR_CRITIC (yaml: 1e-3; class default 1e-2)
    gamma: float = 0.95  # tutorials GAMMA (yaml and class default agree)
    tau: float = 0.01  # tutorials TAU (yaml: 1e-3; class default 1e-2)
    buffer_size: int = 100_000  # tutorials MEMORY_SIZE (yaml agrees)
    # tutorials LEARN_STEP: one gradient update per 100 environment steps (yaml: 16).
    learn_step: int = 100
    # Steps before the first update: MATD3 tutorial 0 (and the trainer's default); the MADDPG
    # tutorial uses 500. Updates also wait until the buffer holds one batch.
    learning_delay: int = 0
    noise: NoiseKind = "ou"  # tutorials O_U_NOISE=True (matd3.yaml: False, i.e. Gaussian)
    expl_noise: float = 0.1  # tutorials EXPL_NOISE: OU scale, or the Gaussian std
    mean_noise: float = 0.0  # tutorials MEAN_NOISE
    theta: float = 0.15  # tutorials THETA (OU mean reversion)
    dt: float = 0.01  # tutorials DT (OU time step)
    policy_freq: int = 2  # MATD3 tutorial POLICY_FREQ (TD3's d = 2); MADDPG ignores it
    # Target policy smoothing, MATD3 only. Ackermann et al. 2019 / Fujimoto et al. 2018 (TD3):
    # sigma = 0.2, clip c = 0.5 (action range 1). AgileRL's MATD3 (2025-06) omits smoothing;
    # set target_noise = 0 to reproduce that.
    target_noise: float = 0.2
    target_noise_clip: float = 0.5

    def __post_init__(self) -> None:
        checks = {
            "algorithm": self.algorithm in ("maddpg", "matd3"),
            "noise": self.noise in ("ou", "gaussian"),
            "batch_size": self.batch_size >= 1,
            "buffer_size": self.buffer_size >= self.batch_size,
            "learn_step": self.learn_step >= 1,
            "learning_delay": self.learning_delay >= 0,
            "policy_freq": self.policy_freq >= 1,
            "lr_actor": self.lr_actor > 0,
            "lr_critic": self.lr_critic > 0,
            "gamma": 0 <= self.gamma <= 1,
            "tau": 0 < self.tau <= 1,
            "expl_noise": self.expl_noise >= 0,
            "target_noise": self.target_noise >= 0,
            "target_noise_clip": self.target_noise_clip >= 0,
            "actor_hidden": all(h >= 1 for h in self.actor_hidden),
            "critic_hidden": all(h >= 1 for h in self.critic_hidden),
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"MARLConfig: invalid value for {bad[0]!r}: {getattr(self, bad[0])!r}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["actor_hidden"] = list(self.actor_hidden)
        d["critic_hidden"] = list(self.critic_hidden)
        return d


def mlp(sizes: Sequence[int], output_tanh: bool) -> nn.Sequential:
    """Linear layers with ReLU between them (AgileRL's default activation), tanh at the end."""
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(n_in, n_out))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    if output_tanh:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def make_actor(obs_dim: int, act_dim: int, hidden: Sequence[int]) -> nn.Sequential:
    """Deterministic actor mu_i(o_i) in [-1, 1]^act_dim."""
    return mlp([obs_dim, *hidden, act_dim], output_tanh=True)


def make_critic(n_agents: int, obs_dim: int, act_dim: int, hidden: Sequence[int]) -> nn.Sequential:
    """Centralised critic Q_i(o_1..o_n, a_1..a_n): input is all obs then all actions, flat."""
    return mlp([n_agents * (obs_dim + act_dim), *hidden, 1], output_tanh=False)


def critic_input(obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """(B, n, obs_dim), (B, n, act_dim) -> (B, n*obs_dim + n*act_dim), agent-major."""
    return torch.cat([obs.flatten(1), actions.flatten(1)], dim=1)


@torch.no_grad()
def soft_update(net: nn.Module, target: nn.Module, tau: float) -> None:
    """Polyak averaging: theta' <- tau * theta + (1 - tau) * theta'."""
    for p, tp in zip(net.parameters(), target.parameters(), strict=True):
        tp.mul_(1.0 - tau).add_(p, alpha=tau)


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
