"""The actor and critic of MADDPG / MATD3: as AgileRL built them on 2025-06-24, or plain.

The paper trained "AgileRL's implementations with their default settings as of 24-06-2025":
AgileRL 2.2.8 (PyPI, 2025-05-12; its files are those of commit 03307c7 of 2025-06-24, the
last before the defaults changed on 2025-06-25). Its networks (agilerl/networks/actors.py,
q_networks.py, base.py, agilerl/utils/evolvable_networks.py at 03307c7):

- an encoder (the observation to a latent vector) and a head (the latent to the output);
- every hidden Linear followed by LayerNorm, then ReLU (``layer_norm=True``; the encoder's
  last layer too; evolvable_networks.py L559-567);
- every Linear initialised orthogonal with gain sqrt(2), bias 0, and the head's output layer
  then scaled by 0.1 (evolvable_networks.py L296-326, L554-588);
- the actor's output through tanh (its rescaling to the action bounds is the identity on
  [-1, 1], the bounds of both SISL envs);
- the critic's encoder sees all agents' observations only; the joint action, through a
  parameter-free layer norm over its dimensions, is concatenated to the latent at the
  head's input (q_networks.py L355-409). That norm removes the joint action's mean and scale
  (Q(s, c a + d) = Q(s, a) for c > 0): AgileRL dropped it in 2026 for unstable learning;
- one actor and critic (two for MATD3) per agent, nothing shared.

The sizes are the paper's (its parameter counts give obs -> 400 -> 300 -> out; below),
not AgileRL's defaults (encoder [16, 16] -> 32, head [64]): hebbx reads the first hidden layer
as the encoder (latent 400) and the rest as the head. AgileRL always builds at least two
layers in each part, so no layout of its builder gives the paper's counts exactly.

``MARLConfig`` selects the construction field by field; hebbx's earlier plain networks are
``layer_norm = false, init = "torch", output_scale = 1.0, critic_actions = "input"``
(``critic_action_norm`` then has no effect).

Network sizes come from the paper, not AgileRL: the paper's Table "Parameters of simulated
environment" gives MADDPG 891,915 / 4,135,515 and MATD3 1,380,918 / 7,180,250 parameters
(multiwalker / waterworld). Per agent, an actor obs->400->300->act and critic(s) (all obs +
all actions)->400->300->1, with biases, give exactly 3 x (134,304 + 163,001) = 891,915 and
3 x (134,304 + 2 x 163,001) = 1,380,918 for multiwalker, and 5 x (218,102 + 609,001) =
4,135,515 for waterworld; the paper's 7,180,250 for MATD3 on waterworld is 7,180,520 with two
digits swapped. Target networks are not counted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

from hebbx.marl.config import MARLConfig


def critic_input(obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """(B, n, obs_dim), (B, n, act_dim) -> (B, n*obs_dim + n*act_dim), agent-major."""
    return torch.cat([obs.flatten(1), actions.flatten(1)], dim=1)


def _hidden_block(n_in: int, n_out: int, layer_norm: bool) -> list[nn.Module]:
    block: list[nn.Module] = [nn.Linear(n_in, n_out)]
    if layer_norm:
        block.append(nn.LayerNorm(n_out))
    block.append(nn.ReLU())
    return block


def mlp(sizes: Sequence[int], output_tanh: bool, layer_norm: bool = False) -> nn.Sequential:
    """Linear layers, each hidden one followed by LayerNorm (if asked) and ReLU; tanh at the
    end if asked."""
    layers: list[nn.Module] = []
    for n_in, n_out in zip(sizes[:-2], sizes[1:-1], strict=True):
        layers += _hidden_block(n_in, n_out, layer_norm)
    layers.append(nn.Linear(sizes[-2], sizes[-1]))
    if output_tanh:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class LatentActionCritic(nn.Module):
    """Q(o_1..o_n, a_1..a_n) with the joint action joining after the encoder (AgileRL's
    critic). Takes the flat input of ``critic_input`` (all obs, then all actions)."""

    def __init__(
        self,
        obs_in: int,
        act_in: int,
        hidden: Sequence[int],
        layer_norm: bool,
        action_norm: bool,
    ) -> None:
        super().__init__()
        if len(hidden) < 1:
            raise ValueError("critic_actions = 'latent' needs at least one hidden layer")
        self.obs_in, self.act_in = obs_in, act_in
        self.action_norm = action_norm and layer_norm
        self.encoder = nn.Sequential(*_hidden_block(obs_in, hidden[0], layer_norm))
        self.head = mlp(
            [hidden[0] + act_in, *hidden[1:], 1], output_tanh=False, layer_norm=layer_norm
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        obs, actions = x[:, : self.obs_in], x[:, self.obs_in :]
        if self.action_norm:  # AgileRL normalises the actions when its encoder does
            actions = F.layer_norm(actions, (self.act_in,))
        return self.head(torch.cat([self.encoder(obs), actions], dim=1))


def initialise(net: nn.Module, output: nn.Linear, cfg: MARLConfig) -> None:
    """AgileRL's initialisation (cfg.init = "orthogonal": every Linear orthogonal, gain
    sqrt(2), bias 0) or PyTorch's default ("torch", left as built); then the output layer's
    weights and bias times cfg.output_scale."""
    with torch.no_grad():
        if cfg.init == "orthogonal":
            for m in net.modules():
                if isinstance(m, nn.Linear):
                    nn.init.orthogonal_(m.weight, gain=math.sqrt(2.0))
                    nn.init.zeros_(m.bias)
        if cfg.output_scale != 1.0:
            output.weight.mul_(cfg.output_scale)
            output.bias.mul_(cfg.output_scale)


def make_actor(obs_dim: int, act_dim: int, cfg: MARLConfig) -> nn.Sequential:
    """Deterministic actor mu_i(o_i) in [-1, 1]^act_dim."""
    net = mlp([obs_dim, *cfg.actor_hidden, act_dim], output_tanh=True, layer_norm=cfg.layer_norm)
    initialise(net, net[-2], cfg)
    return net


def make_critic(n_agents: int, obs_dim: int, act_dim: int, cfg: MARLConfig) -> nn.Module:
    """Centralised critic Q_i(o_1..o_n, a_1..a_n) on the flat input of critic_input."""
    obs_in, act_in = n_agents * obs_dim, n_agents * act_dim
    if cfg.critic_actions == "latent":
        net = LatentActionCritic(
            obs_in, act_in, cfg.critic_hidden, cfg.layer_norm, cfg.critic_action_norm
        )
        output = net.head[-1]
    else:
        net = mlp([obs_in + act_in, *cfg.critic_hidden, 1], False, cfg.layer_norm)
        output = net[-1]
    initialise(net, output, cfg)
    return net


def parameter_count(cfg: MARLConfig, n_agents: int, obs_dim: int, act_dim: int) -> int:
    """Actor and critic parameters of all agents, targets not counted (the paper's count)."""
    actor = sum(p.numel() for p in make_actor(obs_dim, act_dim, cfg).parameters())
    critic = sum(p.numel() for p in make_critic(n_agents, obs_dim, act_dim, cfg).parameters())
    return n_agents * (actor + (2 if cfg.algorithm == "matd3" else 1) * critic)
