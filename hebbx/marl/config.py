"""``MARLConfig``: hyper-parameters of MADDPG / MATD3 (torch-free, so specs validate without
torch). Sources for every default (checked 2025-06-24, the paper's "default settings as of
24-06-2025"; AgileRL commit 03307c7, ``tutorials/PettingZoo/agilerl_maddpg.py`` and
``agilerl_matd3.py``, whose ``INIT_HP`` blocks are identical except ``POLICY_FREQ``) are in
the comments; network sizes come from the paper's parameter counts (see ``hebbx.marl.networks``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

Algorithm = Literal["maddpg", "matd3"]
NoiseKind = Literal["ou", "gaussian"]
InitKind = Literal["orthogonal", "torch"]
CriticActions = Literal["latent", "input"]


@dataclass(frozen=True)
class MARLConfig:
    """Hyper-parameters of MADDPG / MATD3 training (defaults: AgileRL PettingZoo tutorials)."""

    algorithm: Algorithm = "maddpg"
    # Paper Table (parameter counts), see hebbx.marl.networks. AgileRL tutorials: [32] (MATD3) or a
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
    # Target policy smoothing, MATD3 only: AgileRL's MATD3 at 03307c7 has none (target actions
    # are the target actors' outputs, agilerl/algorithms/matd3.py L603-606), so 0. TD3 /
    # Ackermann et al. 2019 smooth with sigma = 0.2, clip c = 0.5 (action range 1).
    target_noise: float = 0.0
    target_noise_clip: float = 0.5
    # How the networks are built (hebbx.marl.networks), AgileRL 2.2.8 = commit 03307c7:
    # LayerNorm after every hidden Linear, before ReLU (EvolvableMLP layer_norm=True,
    # agilerl/utils/evolvable_networks.py L559-567);
    layer_norm: bool = True
    # every Linear orthogonal with gain sqrt(2), bias 0 (evolvable_networks.py L296-326);
    # "torch": PyTorch's default (kaiming-uniform) initialisation;
    init: InitKind = "orthogonal"
    # the output layer's weights then times 0.1 (output_vanish, evolvable_networks.py
    # L554-588);
    output_scale: float = 0.1
    # the joint action joins the critic after its observation encoder, through a
    # parameter-free layer norm (agilerl/networks/q_networks.py L355-409); "input": with the
    # observations at the first layer. hebbx's earlier networks: layer_norm = false,
    # init = "torch", output_scale = 1.0, critic_actions = "input".
    critic_actions: CriticActions = "latent"
    # ... normalised first by a parameter-free layer norm over all agents' action dimensions
    # whenever the encoder has LayerNorm (q_networks.py L362-367, L404-406: added 2025-03-24
    # for AgileRL issue #337, removed 2026-02 for issue #468 because it discards the actions'
    # scale and made learning unstable; in force on the paper's date). Latent critics only.
    critic_action_norm: bool = True

    # How pydantic.TypeAdapter(MARLConfig) reads a spec's [maddpg] / [matd3] table
    # (hebbx.tasks.marl_task): no unknown keys, finite numbers only.
    __pydantic_config__ = {"extra": "forbid", "allow_inf_nan": False}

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
            "init": self.init in ("orthogonal", "torch"),
            "output_scale": self.output_scale > 0,
            "critic_actions": self.critic_actions in ("latent", "input"),
            "actor_hidden": all(h >= 1 for h in self.actor_hidden),
            "critic_hidden": all(h >= 1 for h in self.critic_hidden),
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"{bad[0]}: invalid value {getattr(self, bad[0])!r}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["actor_hidden"] = list(self.actor_hidden)
        d["critic_hidden"] = list(self.critic_hidden)
        return d
