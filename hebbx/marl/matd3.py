"""MATD3 (Ackermann et al. 2019): MADDPG with TD3's three changes (Fujimoto et al. 2018).

1. Twin centralised critics Q_i1, Q_i2 per agent; the target takes their minimum:
       y_i = r_i + gamma * (1 - d_i) * min(Q'_i1(S', A~'), Q'_i2(S', A~'))
   and the critic loss is mean (Q_i1 - y_i)^2 + mean (Q_i2 - y_i)^2.
2. Target policy smoothing: A~' = clip(mu'_j(o'_j) + clip(eps, -c, c), -1, 1) with
   eps ~ N(0, target_noise^2), drawn as one standard-normal array of shape
   ``(B, n_agents, act_dim)`` from the numpy Generator passed to ``update`` and scaled.
3. Delayed updates: the actors (on Q_i1) and all targets are updated only on every
   ``policy_freq``-th call of ``update`` (calls counted from 1: with policy_freq = 2, calls
   2, 4, ...), as AgileRL counts them. The critics learn on every call.
"""

from __future__ import annotations

import numpy as np
import torch

from hebbx.marl.maddpg import MADDPG


class MATD3(MADDPG):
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

    def target_q(self, next_obs: torch.Tensor, next_actions: torch.Tensor) -> torch.Tensor:
        q1, q2 = self._by_twin(self.critic_targets(next_obs, next_actions))
        return torch.minimum(q1, q2)

    def actor_due(self) -> bool:
        return self.n_updates % self.cfg.policy_freq == 0
