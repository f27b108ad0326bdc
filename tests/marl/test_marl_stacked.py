"""The stacked learner (all agents' networks in one, hebbx.marl.stacked) against the per-agent
code it replaced (tests/marl/per_agent.py: plain nn.Modules, a loop over agents, one
torch.optim.Adam per agent), bit for bit, at the sizes of hebbx's jobs (a batch of 32; the
multiwalker and waterworld networks of the paper). Checked: every loss, every parameter of
every network and target, every Adam moment and step count (through the checkpoint layout
both write), and the actions, after each of several updates; checkpoints written by either
load into the other and train on identically.
"""

from __future__ import annotations

import io

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hebbx.marl.config import MARLConfig  # noqa: E402
from hebbx.marl.networks import make_actor, make_critic  # noqa: E402
from hebbx.marl.stacked import StackedNetworks  # noqa: E402
from hebbx.marl.train import make_learner  # noqa: E402
from tests.marl.per_agent import make_per_agent_learner  # noqa: E402

MULTIWALKER, WATERWORLD = (3, 31, 4), (5, 242, 2)  # agents, observation and action sizes
PLAIN = dict(layer_norm=False, init="torch", output_scale=1.0, critic_actions="input")


def assert_same(a, b, path: str = "state") -> None:
    """Equal structure, keys in the same order, tensors of one dtype and shape, equal bits."""
    if isinstance(a, dict):
        assert list(a) == list(b), path
        for k in a:
            assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list | tuple):
        assert type(a) is type(b) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif torch.is_tensor(a):
        assert (a.dtype, a.shape) == (b.dtype, b.shape), path
        assert torch.equal(a, b), f"{path}: {int((a != b).sum())} elements differ"
    else:
        assert a == b, path


def bits(losses: dict[str, float]) -> list[tuple[str, int]]:
    return [(k, np.float64(v).view(np.int64).item()) for k, v in losses.items()]


def batches(n: int, obs: int, act: int, count: int, seed: int = 0):
    """``count`` batches of 32 joint transitions (some agents done), each with the seed of
    the numpy Generator its update draws from (MATD3's target smoothing)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (
            {
                "obs": rng.normal(size=(32, n, obs)).astype(np.float32),
                "actions": rng.uniform(-1, 1, (32, n, act)).astype(np.float32),
                "rewards": rng.normal(size=(32, n)).astype(np.float32),
                "next_obs": rng.normal(size=(32, n, obs)).astype(np.float32),
                "dones": (rng.random((32, n)) < 0.2).astype(np.float32),
            },
            int(rng.integers(2**31)),
        )


CASES = {
    "maddpg-multiwalker": ("maddpg", MULTIWALKER, {}),
    "matd3-multiwalker": ("matd3", MULTIWALKER, {}),  # actors and targets on updates 2, 4
    "matd3-smoothed": ("matd3", MULTIWALKER, {"target_noise": 0.2, "target_noise_clip": 0.3}),
    "maddpg-plain": ("maddpg", MULTIWALKER, PLAIN),  # the critic's first layer sees actions
    "maddpg-waterworld": ("maddpg", WATERWORLD, {}),
    "matd3-waterworld": ("matd3", WATERWORLD, {}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_stacked_update_is_the_per_agent_update_bit_for_bit(case):
    algorithm, (n, obs, act), extra = CASES[case]
    cfg = MARLConfig(algorithm=algorithm, **extra)
    updates = 2 if n == 5 else 4
    stacked = make_learner(cfg, n, obs, act, np.random.SeedSequence(7))
    reference = make_per_agent_learner(cfg, n, obs, act, np.random.SeedSequence(7))
    assert_same(stacked.state_dict(), reference.state_dict(), "initial")
    probe = np.random.default_rng(1).normal(size=(n, obs)).astype(np.float32)
    for k, (batch, seed) in enumerate(batches(n, obs, act, updates), start=1):
        got = stacked.update(batch, np.random.default_rng(seed))
        want = reference.update(batch, np.random.default_rng(seed))
        assert bits(got) == bits(want), f"losses of update {k}"
        assert_same(stacked.state_dict(), reference.state_dict(), f"after update {k}")
        np.testing.assert_array_equal(stacked.act(probe), reference.act(probe))
    if algorithm == "matd3":  # the delay was exercised: actors moved on the even updates only
        assert [f"actor_{i}" in got for i in range(n)] == [updates % 2 == 0] * n


def _through_file(state: dict) -> dict:
    """What train.py's checkpoint gives back: torch.save, then torch.load(weights_only)."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


@pytest.mark.parametrize("algorithm", ["maddpg", "matd3"])
@pytest.mark.parametrize("done", [1, 3], ids=["one-update", "three-updates"])
def test_checkpoints_of_either_layout_load_into_the_other_and_train_on_identically(algorithm, done):
    """The per-agent code's checkpoint (runs in flight wrote it) loads into the stacked
    learner and the stacked learner's into the per-agent code: each then writes the same
    checkpoint and trains on as the original. After one MATD3 update the actors' optimisers
    have not stepped (an empty Adam state)."""
    n, obs, act = MULTIWALKER
    cfg = MARLConfig(algorithm=algorithm)
    stream = list(batches(n, obs, act, done + 2, seed=3))
    reference = make_per_agent_learner(cfg, n, obs, act, np.random.SeedSequence(5))
    for batch, seed in stream[:done]:
        reference.update(batch, np.random.default_rng(seed))
    written = reference.state_dict()
    if algorithm == "matd3" and done == 1:
        assert all(sd["state"] == {} for sd in written["actor_optimizers"])
    stacked = make_learner(cfg, n, obs, act, np.random.SeedSequence(99))  # other weights
    stacked.load_state_dict(_through_file(written))
    assert_same(stacked.state_dict(), written, "loaded")
    back = make_per_agent_learner(cfg, n, obs, act, np.random.SeedSequence(98))
    back.load_state_dict(_through_file(stacked.state_dict()))
    for batch, seed in stream[done:]:
        losses = [x.update(batch, np.random.default_rng(seed)) for x in (stacked, reference, back)]
        assert bits(losses[0]) == bits(losses[1]) == bits(losses[2])
    assert_same(stacked.state_dict(), reference.state_dict(), "stacked, trained on")
    assert_same(back.state_dict(), reference.state_dict(), "per-agent again, trained on")


def test_a_checkpoint_for_other_hyper_parameters_is_refused():
    n, obs, act = MULTIWALKER
    learner = make_learner(MARLConfig(), n, obs, act, np.random.SeedSequence(1))
    state = learner.state_dict()
    state["critic_optimizers"][1]["param_groups"][0]["lr"] = 0.5
    with pytest.raises(ValueError, match="lr"):
        learner.load_state_dict(state)


@pytest.mark.parametrize("build", ["actor", "latent critic", "plain critic"])
def test_stacked_networks_compute_each_member_as_its_own_module(build):
    """Forward and gradients, member i through network i, from per-member or shared inputs
    (a critic's joint observation), at multiwalker's sizes; ``count`` computes the first
    members only, ``frozen`` no parameter gradients."""
    n, obs, act = MULTIWALKER
    cfg = MARLConfig(**(PLAIN if build == "plain critic" else {}))
    torch.manual_seed(0)
    nets = [
        make_actor(obs, act, cfg) if build == "actor" else make_critic(n, obs, act, cfg)
        for _ in range(4)
    ]
    with torch.no_grad():  # LayerNorm affine parameters away from 1 / 0, so they count
        for norm in (m for net in nets for m in net.modules() if isinstance(m, torch.nn.LayerNorm)):
            norm.weight.uniform_(0.5, 1.5)
            norm.bias.uniform_(-0.5, 0.5)
    stacked = StackedNetworks(nets).requires_grad_(True)
    g = torch.Generator().manual_seed(1)
    if build == "actor":
        inputs = (torch.randn(4, 32, obs, generator=g),)
        per_member = [(inputs[0][i],) for i in range(4)]
    else:  # one joint observation for all, each member its own joint action
        inputs = (torch.randn(32, n * obs, generator=g), torch.rand(4, 32, n * act, generator=g))
        per_member = [(torch.cat([inputs[0], inputs[1][i]], 1),) for i in range(4)]
    out = stacked(*inputs)
    out.sum().backward()
    for i, net in enumerate(nets):
        want = net(*per_member[i])
        want.sum().backward()
        assert torch.equal(out[i], want)
        for name, p in net.named_parameters():
            assert torch.equal(stacked.params[name].grad[i], p.grad), name
    assert torch.equal(stacked(*inputs[:-1], inputs[-1][:2], count=2), out[:2])
    frozen = stacked.clone().requires_grad_(True)
    x = inputs[-1].clone().requires_grad_(True)
    frozen(*inputs[:-1], x, frozen=True).sum().backward()
    assert x.grad is not None and all(p.grad is None for p in frozen.parameters())
