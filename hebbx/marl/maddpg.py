"""MADDPG (Lowe et al. 2017): decentralised deterministic actors, centralised critics.

For agent i with actor mu_i, critic Q_i, targets mu'_i, Q'_i, and a batch of joint transitions
(S = all observations, A = all actions, r_i, S', d_i), one update does, agent by agent
(the order AgileRL uses):

    y_i         = r_i + gamma * (1 - d_i) * Q'_i(S', mu'_1(o'_1), ..., mu'_n(o'_n))
    critic loss = mean_b (Q_i(S, A) - y_i)^2                              (Adam step on Q_i)
    actor loss  = -mean_b Q_i(S, A with a_i replaced by mu_i(o_i))        (Adam step on mu_i,
                                                                           with the updated Q_i)

and then, for every agent, the Polyak update theta' <- tau theta + (1 - tau) theta' of both
targets. ``d_i`` is the environment's termination flag (AgileRL stores terminations, not
truncations, as ``done``). Actions live in [-1, 1] (tanh actors), as in both SISL benchmarks.

``MATD3`` (``matd3.py``) overrides the target actions, the critic target and the actor schedule.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from torch import nn

from hebbx.marl.acting import StackedActors
from hebbx.marl.common import MARLConfig, critic_input, init_seed, soft_update
from hebbx.marl.networks import make_actor, make_critic


class MADDPG:
    """Per-agent actors and centralised critics with target networks, on ``device``."""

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
        # Initial weights from the job's seed only: a private torch RNG stream, built on the
        # CPU so that every device starts from the same numbers.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(init_seed(seed_sequence))
            self.actors = [make_actor(obs_dim, act_dim, cfg) for _ in range(n_agents)]
            self.critics = [
                [make_critic(n_agents, obs_dim, act_dim, cfg) for _ in range(self.n_critics)]
                for _ in range(n_agents)
            ]
        for net in self._all_nets(self.actors, self.critics):
            net.to(self.device)
        self.actor_targets = [copy.deepcopy(a) for a in self.actors]
        self.critic_targets = [[copy.deepcopy(q) for q in qs] for qs in self.critics]
        for net in self._all_nets(self.actor_targets, self.critic_targets):
            net.requires_grad_(False)
        # fused: Adam's update in one vectorised pass per step instead of eight elementwise
        # torch calls per parameter (a third of the time; equal to float32 rounding)
        self.actor_optimizers = [
            torch.optim.Adam(a.parameters(), lr=cfg.lr_actor, fused=True) for a in self.actors
        ]
        self.critic_optimizers = [
            torch.optim.Adam([p for q in qs for p in q.parameters()], lr=cfg.lr_critic, fused=True)
            for qs in self.critics
        ]
        self.n_updates = 0
        self._acting = StackedActors(self.actors)

    # ----- acting -------------------------------------------------------------------------
    def act(self, obs: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
        """Actions ``(n_agents, act_dim)`` for stacked observations; noise added, then clipped.
        Computed by numpy copies of the actors (hebbx.marl.acting), refreshed whenever the
        actors change."""
        out = self._acting(obs).astype(np.float64)
        if noise is not None:
            out = np.clip(out + noise, -1.0, 1.0)
        return out

    # ----- learning -----------------------------------------------------------------------
    def update(self, batch: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, float]:
        """One learning step on a sampled batch; returns the losses by name."""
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
            self._soft_update_targets()
            self._acting.refresh(self.actors)
        return losses

    def target_actions(self, next_obs: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        """mu'_j(o'_j) for every agent j: ``(B, n_agents, act_dim)``."""
        del rng  # MADDPG's targets are deterministic
        return torch.stack([mu(next_obs[:, j]) for j, mu in enumerate(self.actor_targets)], 1)

    def target_q(self, i: int, next_input: torch.Tensor) -> torch.Tensor:
        """Q'_i(S', A') ``(B,)``."""
        return self.critic_targets[i][0](next_input).squeeze(-1)

    def actor_due(self) -> bool:
        """Whether this update (``self.n_updates``, counted from 1) also trains the actors."""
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
        # The actor's gradient flows through the critic's inputs only: the critic's weight
        # gradients would be computed and then dropped (its next step zeroes them), so they
        # are not computed. The actor's gradient is the same, op for op.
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

    def _soft_update_targets(self) -> None:
        tau = self.cfg.tau
        for i in range(self.n_agents):
            soft_update(self.actors[i], self.actor_targets[i], tau)
            for q, qt in zip(self.critics[i], self.critic_targets[i], strict=True):
                soft_update(q, qt, tau)

    # ----- persistence --------------------------------------------------------------------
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
        self._acting.refresh(self.actors)

    @staticmethod
    def _all_nets(actors: list[nn.Module], critics: list[list[nn.Module]]) -> list[nn.Module]:
        return [*actors, *(q for qs in critics for q in qs)]
