"""Acting through numpy copies of the actors against the actors' own torch forward."""

import numpy as np
import pytest
import torch
from torch import nn

from hebbx.marl.acting import StackedActors
from hebbx.marl.config import MARLConfig
from hebbx.marl.networks import make_actor
from hebbx.marl.stacked import StackedNetworks
from hebbx.marl.train import make_learner


def _modules(learner, cfg: MARLConfig) -> list[nn.Module]:
    """The learner's actors as separate torch modules."""
    out = []
    for sd in learner.actors.state_dicts():
        actor = make_actor(learner.obs_dim, learner.act_dim, cfg)
        actor.load_state_dict(sd)
        out.append(actor)
    return out


def _torch_actions(actors, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        x = torch.as_tensor(obs)
        return np.stack([a(x[i]).numpy() for i, a in enumerate(actors)])


def _batch(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A batch of 8 transitions of 3 agents with 5 observations and 2 actions."""
    return {
        "obs": rng.normal(size=(8, 3, 5)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (8, 3, 2)).astype(np.float32),
        "rewards": rng.normal(size=(8, 3)).astype(np.float32),
        "next_obs": rng.normal(size=(8, 3, 5)).astype(np.float32),
        "dones": np.zeros((8, 3), np.float32),
    }


def _actors(n: int, layer_norm: bool, seed: int) -> list[nn.Module]:
    torch.manual_seed(seed)
    out = []
    for _ in range(n):
        layers: list[nn.Module] = [nn.Linear(7, 16)]
        if layer_norm:
            layers.append(nn.LayerNorm(16))
        layers += [nn.ReLU(), nn.Linear(16, 12), nn.ReLU(), nn.Linear(12, 3), nn.Tanh()]
        out.append(nn.Sequential(*layers))
    return out


@pytest.mark.parametrize("layer_norm", [False, True])
def test_stacked_actors_compute_each_agents_own_network(layer_norm):
    actors = _actors(3, layer_norm, seed=1)
    if layer_norm:  # non-trivial affine parameters, so they are used
        for a in actors:
            a[1].weight.data.uniform_(0.5, 1.5)
            a[1].bias.data.uniform_(-0.2, 0.2)
    obs = np.random.default_rng(0).normal(size=(3, 7)).astype(np.float32)
    got = StackedActors(StackedNetworks(actors))(obs)
    assert got.dtype == np.float32 and got.shape == (3, 3)
    # float32 arithmetic in another summation order: equal to float32 rounding
    np.testing.assert_allclose(got, _torch_actions(actors, obs), rtol=1e-5, atol=1e-6)
    swapped = StackedActors(StackedNetworks(actors[::-1]))(obs)  # agent i through actor i
    assert not np.allclose(swapped, got)


def test_stacked_networks_refuse_a_layer_they_cannot_compute():
    actors = [nn.Sequential(nn.Linear(4, 4), nn.GELU(), nn.Linear(4, 2))]
    with pytest.raises(ValueError, match="no stacked form for layer GELU"):
        StackedNetworks(actors)


@pytest.mark.parametrize("algorithm", ["maddpg", "matd3"])
def test_learner_acts_with_its_current_actors_after_updates_and_loads(algorithm):
    cfg = MARLConfig(algorithm=algorithm, actor_hidden=(16, 8), critic_hidden=(16, 8), batch_size=8)
    learner = make_learner(cfg, 3, 5, 2, np.random.SeedSequence(4))
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(3, 5)).astype(np.float32)
    before = learner.act(obs)
    batch = _batch(rng)
    for _ in range(2):  # MATD3 updates its actors on the second call
        learner.update(batch, rng)
    after = learner.act(obs)
    want = _torch_actions(_modules(learner, cfg), obs).astype(np.float64)
    np.testing.assert_allclose(after, want, rtol=1e-5, atol=1e-6)
    assert not np.allclose(after, before)
    fresh = make_learner(cfg, 3, 5, 2, np.random.SeedSequence(9))
    fresh.load_state_dict(learner.state_dict())
    np.testing.assert_array_equal(fresh.act(obs), after)


def test_soft_update_is_the_per_parameter_arithmetic_bit_for_bit():
    from hebbx.marl.optim import soft_update

    torch.manual_seed(3)
    net, target = _actors(1, True, 3)[0], _actors(1, True, 4)[0]
    want = [
        tp.detach().clone().mul_(1 - 0.01).add_(p.detach(), alpha=0.01)
        for p, tp in zip(net.parameters(), target.parameters(), strict=True)
    ]
    soft_update(list(net.parameters()), list(target.parameters()), 0.01)
    assert all(torch.equal(w, tp) for w, tp in zip(want, target.parameters(), strict=True))


def test_actor_step_without_critic_weight_gradients_learns_the_same_bit_for_bit(monkeypatch):
    """The actor step leaves the critic's weight gradients uncomputed (``frozen``); with them
    computed (``frozen`` ignored) the actors and critics end bit for bit the same."""
    cfg = MARLConfig(actor_hidden=(16, 8), critic_hidden=(16, 8), batch_size=8)
    call = StackedNetworks.__call__

    def trained(keep_critic_grads: bool):
        if keep_critic_grads:
            monkeypatch.setattr(
                StackedNetworks,
                "__call__",
                lambda self, *x, count=None, frozen=False: call(self, *x, count=count),
            )
        learner = make_learner(cfg, 3, 5, 2, np.random.SeedSequence(4))
        rng = np.random.default_rng(0)
        for _ in range(3):
            learner.update(_batch(rng), rng)
        monkeypatch.undo()
        nets = (learner.actors, learner.critics)
        return [p.detach().clone() for n in nets for p in n.parameters()]

    leaner, before = trained(False), trained(True)
    assert all(torch.equal(a, b) for a, b in zip(leaner, before, strict=True))
