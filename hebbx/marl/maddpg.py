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

All agents are computed together: their actors, critics and targets are stacked networks
(``hebbx.marl.stacked``; MATD3's twin critics stacked twin-major: member k * n_agents + i is
agent i's k-th critic) and each of the two steps is one batched pass and one Adam step for all
agents, with the per-agent arithmetic bit for bit. No agent's step reads another's update (the
critic steps use the stored actions, each actor step its own updated critic), so the per-agent
order of AgileRL is the same computation.

``MATD3`` (``matd3.py``) overrides the target actions, the critic target and the actor schedule.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from hebbx.marl.acting import StackedActors
from hebbx.marl.config import MARLConfig
from hebbx.marl.networks import make_actor, make_critic
from hebbx.marl.optim import StackedAdam, soft_update
from hebbx.marl.stacked import StackedNetworks


def init_seed(seed_sequence: np.random.SeedSequence) -> int:
    """A torch seed derived from a SeedSequence (64 bits, non-negative)."""
    return int(seed_sequence.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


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
        # CPU so that every device starts from the same numbers (drawn agent by agent, actors
        # first, then each agent's critics, as ever).
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(init_seed(seed_sequence))
            actors = [make_actor(obs_dim, act_dim, cfg) for _ in range(n_agents)]
            critics = [
                [make_critic(n_agents, obs_dim, act_dim, cfg) for _ in range(self.n_critics)]
                for _ in range(n_agents)
            ]
        self.actors = StackedNetworks(actors).to(self.device).requires_grad_(True)
        self.critics = StackedNetworks([qs[k] for k in range(self.n_critics) for qs in critics])
        self.critics.to(self.device).requires_grad_(True)
        self.actor_targets, self.critic_targets = self.actors.clone(), self.critics.clone()
        # fused: Adam's update in one vectorised pass per step (hebbx.marl.optim)
        self.actor_optimizer = StackedAdam(self.actors.parameters(), cfg.lr_actor)
        self.critic_optimizer = StackedAdam(self.critics.parameters(), cfg.lr_critic)
        self.n_updates = 0
        self._acting = StackedActors(self.actors)

    def critic_member(self, agent: int, twin: int = 0) -> int:
        """Which member of the stacked critics is agent ``agent``'s critic ``twin``."""
        return twin * self.n_agents + agent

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
        critic_losses = self._critic_step(t, next_actions)
        actor_losses = self._actor_step(t) if update_actor else None
        if update_actor:
            self._soft_update_targets()
            self._acting.refresh(self.actors)
        losses: dict[str, float] = {}
        for i, value in enumerate(critic_losses):  # by agent, as AgileRL steps them
            losses[f"critic_{i}"] = value
            if actor_losses is not None:
                losses[f"actor_{i}"] = actor_losses[i]
        return losses

    def target_actions(self, next_obs: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        """mu'_j(o'_j) for every agent j: ``(B, n_agents, act_dim)``."""
        del rng  # MADDPG's targets are deterministic
        return self.actor_targets(next_obs.transpose(0, 1)).transpose(0, 1)

    def target_q(self, next_obs: torch.Tensor, next_actions: torch.Tensor) -> torch.Tensor:
        """Q'_i(S', A') for every agent i: ``(n_agents, B)``, from the flat joint observation
        ``(B, n_agents * obs_dim)`` and action ``(B, n_agents * act_dim)``."""
        return self._by_twin(self.critic_targets(next_obs, next_actions))[0]

    def actor_due(self) -> bool:
        """Whether this update (``self.n_updates``, counted from 1) also trains the actors."""
        return True

    def _by_twin(self, q: torch.Tensor) -> torch.Tensor:
        """Stacked critic outputs ``(n_critics * n_agents, B, 1)`` as ``(n_critics, n, B)``."""
        return q.squeeze(-1).view(self.n_critics, self.n_agents, -1)

    def _critic_step(self, t: dict[str, torch.Tensor], next_actions: torch.Tensor) -> list[float]:
        with torch.no_grad():
            q_next = self.target_q(t["next_obs"].flatten(1), next_actions.flatten(1))
            y = t["rewards"].T + self.cfg.gamma * (1.0 - t["dones"].T) * q_next
        q = self._by_twin(self.critics(t["obs"].flatten(1), t["actions"].flatten(1)))
        per_critic = torch.mean((q - y) ** 2, dim=-1)  # (n_critics, n_agents)
        loss = per_critic[0]
        for twin in per_critic[1:]:  # an agent's loss: its critics' losses summed in order
            loss = loss + twin
        self.critic_optimizer.zero_grad()
        loss.sum().backward()  # each agent's loss reaches its own critics only
        self.critic_optimizer.step()
        return loss.tolist()

    def _actor_step(self, t: dict[str, torch.Tensor]) -> list[float]:
        n, b = self.n_agents, t["obs"].shape[0]
        own = self.actors(t["obs"].transpose(0, 1))  # (n, B, act_dim): mu_i(o_i)
        # agent i's critic sees the stored joint action with a_i replaced by mu_i(o_i)
        joint = t["actions"].expand(n, *t["actions"].shape).clone()
        agents = torch.arange(n, device=self.device)
        joint[agents, :, agents] = own
        # The actor's gradient flows through the critic's inputs only: the critic's weight
        # gradients would be computed and then dropped, so they are not computed (frozen).
        q = self.critics(t["obs"].flatten(1), joint.view(n, b, -1), count=n, frozen=True)
        loss = -q.squeeze(-1).mean(dim=-1)  # agent i's loss on its first critic
        self.actor_optimizer.zero_grad()
        loss.sum().backward()
        self.actor_optimizer.step()
        return loss.tolist()

    def _soft_update_targets(self) -> None:
        # whole stacks: the elementwise arithmetic of each member's own tensors (measured)
        for net, target in ((self.actors, self.actor_targets), (self.critics, self.critic_targets)):
            soft_update(net.parameters(), target.parameters(), self.cfg.tau)

    # ----- persistence --------------------------------------------------------------------
    # The per-agent layout of the modules and optimisers hebbx had before its networks were
    # stacked (checkpoints of runs in flight name it): per agent a module state dict, twin
    # critics in a list per agent, one torch.optim.Adam state dict per agent's actor and
    # critics (the twins' parameters in order).
    def _agent_critics(self, state_dicts: list) -> list[list]:
        return [
            [state_dicts[self.critic_member(i, k)] for k in range(self.n_critics)]
            for i in range(self.n_agents)
        ]

    def _critic_groups(self) -> list[list[int]]:
        return [
            [self.critic_member(i, k) for k in range(self.n_critics)] for i in range(self.n_agents)
        ]

    def state_dict(self) -> dict[str, Any]:
        actor_groups = [[i] for i in range(self.n_agents)]
        return {
            "actors": self.actors.state_dicts(),
            "actor_targets": self.actor_targets.state_dicts(),
            "critics": self._agent_critics(self.critics.state_dicts()),
            "critic_targets": self._agent_critics(self.critic_targets.state_dicts()),
            "actor_optimizers": self.actor_optimizer.state_dicts(actor_groups),
            "critic_optimizers": self.critic_optimizer.state_dicts(self._critic_groups()),
            "n_updates": self.n_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actors.load_state_dicts(state["actors"])
        self.actor_targets.load_state_dicts(state["actor_targets"])
        for nets, key in ((self.critics, "critics"), (self.critic_targets, "critic_targets")):
            per_agent = state[key]
            if len(per_agent) != self.n_agents:
                raise ValueError(f"{key}: {len(per_agent)} agents, expected {self.n_agents}")
            nets.load_state_dicts(
                [per_agent[i][k] for k in range(self.n_critics) for i in range(self.n_agents)]
            )
        self.actor_optimizer.load_state_dicts(
            state["actor_optimizers"], [[i] for i in range(self.n_agents)]
        )
        self.critic_optimizer.load_state_dicts(state["critic_optimizers"], self._critic_groups())
        self.n_updates = int(state["n_updates"])
        self._acting.refresh(self.actors)
