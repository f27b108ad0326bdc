"""MADDPG / MATD3 as hebbx computed them before the stacked networks: one nn.Module per actor
and critic, a Python loop over agents, one torch.optim.Adam (fused) per agent's actor and
critics. The independent statement the stacked learner (hebbx.marl.maddpg) is checked
against bit for bit (test_marl_stacked.py), and the "before" of
``python -m hebbx.marl.bench --per-agent``. Not library code: hebbx computes one way.

Taken from hebbx/marl/maddpg.py and matd3.py at 833b5f3 (the code of the stored multiwalker
jobs), CPU only; acting is the library's (numpy copies of the actors, hebbx.marl.acting),
which reads the actors' parameters only.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from torch import nn

from hebbx.marl.acting import StackedActors
from hebbx.marl.config import MARLConfig
from hebbx.marl.maddpg import init_seed
from hebbx.marl.networks import critic_input, make_actor, make_critic
from hebbx.marl.stacked import StackedNetworks


@torch.no_grad()
def module_soft_update(net: nn.Module, target: nn.Module, tau: float) -> None:
    targets, params = list(target.parameters()), list(net.parameters())
    torch._foreach_mul_(targets, 1.0 - tau)
    torch._foreach_add_(targets, params, alpha=tau)


class PerAgentMADDPG:
    n_critics = 1

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        act_dim: int,
        cfg: MARLConfig,
        seed_sequence: np.random.SeedSequence,
        device: str | torch.device = "cpu",
    ) -> None:
        self.n_agents, self.obs_dim, self.act_dim = n_agents, obs_dim, act_dim
        self.cfg = cfg
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(init_seed(seed_sequence))
            self.actors = [make_actor(obs_dim, act_dim, cfg) for _ in range(n_agents)]
            self.critics = [
                [make_critic(n_agents, obs_dim, act_dim, cfg) for _ in range(self.n_critics)]
                for _ in range(n_agents)
            ]
        self.actor_targets = [copy.deepcopy(a) for a in self.actors]
        self.critic_targets = [[copy.deepcopy(q) for q in qs] for qs in self.critics]
        for net in [*self.actor_targets, *(q for qs in self.critic_targets for q in qs)]:
            net.requires_grad_(False)
        self.actor_optimizers = [
            torch.optim.Adam(a.parameters(), lr=cfg.lr_actor, fused=True) for a in self.actors
        ]
        self.critic_optimizers = [
            torch.optim.Adam([p for q in qs for p in q.parameters()], lr=cfg.lr_critic, fused=True)
            for qs in self.critics
        ]
        self.n_updates = 0
        self._acting = StackedActors(StackedNetworks(self.actors))

    def act(self, obs: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
        out = self._acting(obs).astype(np.float64)
        if noise is not None:
            out = np.clip(out + noise, -1.0, 1.0)
        return out

    def update(self, batch: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, float]:
        t = {
            k: torch.as_tensor(v, dtype=torch.float32, device=self.device) for k, v in batch.items()
        }
        self.n_updates += 1
        with torch.no_grad():
            next_actions = self.target_actions(t["next_obs"], rng)
        update_actor = self.actor_due()
        losses: dict[str, float] = {}
        for i in range(self.n_agents):
            losses[f"critic_{i}"] = self._critic_step(i, t, next_actions)
            if update_actor:
                losses[f"actor_{i}"] = self._actor_step(i, t)
        if update_actor:
            tau = self.cfg.tau
            for i in range(self.n_agents):
                module_soft_update(self.actors[i], self.actor_targets[i], tau)
                for q, qt in zip(self.critics[i], self.critic_targets[i], strict=True):
                    module_soft_update(q, qt, tau)
            self._acting.refresh(StackedNetworks(self.actors))
        return losses

    def target_actions(self, next_obs: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        return torch.stack([mu(next_obs[:, j]) for j, mu in enumerate(self.actor_targets)], 1)

    def target_q(self, i: int, next_input: torch.Tensor) -> torch.Tensor:
        return self.critic_targets[i][0](next_input).squeeze(-1)

    def actor_due(self) -> bool:
        return True

    def _critic_step(self, i: int, t: dict[str, torch.Tensor], next_actions: torch.Tensor) -> float:
        with torch.no_grad():
            q_next = self.target_q(i, critic_input(t["next_obs"], next_actions))
            y = t["rewards"][:, i] + self.cfg.gamma * (1.0 - t["dones"][:, i]) * q_next
        x = critic_input(t["obs"], t["actions"])
        loss = sum(torch.mean((q(x).squeeze(-1) - y) ** 2) for q in self.critics[i])
        opt = self.critic_optimizers[i]
        opt.zero_grad()
        loss.backward()
        opt.step()
        return float(loss.item())

    def _actor_step(self, i: int, t: dict[str, torch.Tensor]) -> float:
        a_i = self.actors[i](t["obs"][:, i])
        actions = torch.cat(
            [t["actions"][:, :i], a_i.unsqueeze(1), t["actions"][:, i + 1 :]], dim=1
        )
        critic = self.critics[i][0]
        critic.requires_grad_(False)
        try:
            loss = -critic(critic_input(t["obs"], actions)).mean()
            opt = self.actor_optimizers[i]
            opt.zero_grad()
            loss.backward()
        finally:
            critic.requires_grad_(True)
        opt.step()
        return float(loss.item())

    def state_dict(self) -> dict[str, Any]:
        return {
            "actors": [a.state_dict() for a in self.actors],
            "actor_targets": [a.state_dict() for a in self.actor_targets],
            "critics": [[q.state_dict() for q in qs] for qs in self.critics],
            "critic_targets": [[q.state_dict() for q in qs] for qs in self.critic_targets],
            "actor_optimizers": [o.state_dict() for o in self.actor_optimizers],
            "critic_optimizers": [o.state_dict() for o in self.critic_optimizers],
            "n_updates": self.n_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for nets, key in ((self.actors, "actors"), (self.actor_targets, "actor_targets")):
            for net, sd in zip(nets, state[key], strict=True):
                net.load_state_dict(sd)
        for groups, key in ((self.critics, "critics"), (self.critic_targets, "critic_targets")):
            for qs, sds in zip(groups, state[key], strict=True):
                for q, sd in zip(qs, sds, strict=True):
                    q.load_state_dict(sd)
        for opts, key in (
            (self.actor_optimizers, "actor_optimizers"),
            (self.critic_optimizers, "critic_optimizers"),
        ):
            for opt, sd in zip(opts, state[key], strict=True):
                opt.load_state_dict(sd)
        self.n_updates = int(state["n_updates"])
        self._acting.refresh(StackedNetworks(self.actors))


class PerAgentMATD3(PerAgentMADDPG):
    n_critics = 2

    def target_actions(self, next_obs: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        actions = super().target_actions(next_obs, rng)
        c = self.cfg
        if c.target_noise == 0:
            return actions
        eps = rng.standard_normal(tuple(actions.shape)) * c.target_noise
        eps = np.clip(eps, -c.target_noise_clip, c.target_noise_clip)
        noise = torch.as_tensor(eps, dtype=actions.dtype, device=actions.device)
        return torch.clamp(actions + noise, -1.0, 1.0)

    def target_q(self, i: int, next_input: torch.Tensor) -> torch.Tensor:
        q1, q2 = (qt(next_input).squeeze(-1) for qt in self.critic_targets[i])
        return torch.minimum(q1, q2)

    def actor_due(self) -> bool:
        return self.n_updates % self.cfg.policy_freq == 0


def make_per_agent_learner(
    cfg: MARLConfig, n_agents, obs_dim, act_dim, seed_sequence, device="cpu"
):
    """As hebbx.marl.train.make_learner, the per-agent way."""
    cls = {"maddpg": PerAgentMADDPG, "matd3": PerAgentMATD3}[cfg.algorithm]
    return cls(n_agents, obs_dim, act_dim, cfg, seed_sequence, device=device)
