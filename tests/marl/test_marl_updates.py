"""MADDPG / MATD3 update steps against a hand computation on a tiny batch.

The expected values are computed here with explicit matrix formulas on the networks' weights
(read from their state dicts), autograd on those formulas, and Adam's first step written out:
with zero moments and bias correction, the first Adam step is p - lr * g / (|g| + eps).
"""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hebbx.marl.config import MARLConfig  # noqa: E402
from hebbx.marl.experience import ActionNoise, ReplayBuffer  # noqa: E402
from hebbx.marl.maddpg import MADDPG  # noqa: E402
from hebbx.marl.matd3 import MATD3  # noqa: E402
from hebbx.marl.optim import soft_update  # noqa: E402

N, OBS, ACT, B = 2, 3, 2, 5
LR_A, LR_C, GAMMA, TAU, EPS = 0.01, 0.02, 0.9, 0.1, 1e-8


def actor_params(learner, i: int, target: bool = False) -> dict[str, torch.Tensor]:
    """Agent i's actor (or target actor) as its module's state dict."""
    return (learner.actor_targets if target else learner.actors).state_dicts()[i]


def critic_params(learner, i: int, twin: int = 0, target: bool = False):
    """Agent i's critic ``twin`` (or its target) as its module's state dict."""
    nets = learner.critic_targets if target else learner.critics
    return nets.state_dicts()[learner.critic_member(i, twin)]


def forward(p: dict[str, torch.Tensor], x: torch.Tensor, tanh: bool) -> torch.Tensor:
    """One hidden ReLU layer: layers '0' and '2' of the Sequential."""
    h = torch.clamp(x @ p["0.weight"].T + p["0.bias"], min=0.0)
    y = h @ p["2.weight"].T + p["2.bias"]
    return torch.tanh(y) if tanh else y


def adam_first_step(p: dict[str, torch.Tensor], grads: dict[str, torch.Tensor], lr: float):
    return {k: p[k] - lr * grads[k] / (grads[k].abs() + EPS) for k in p}


def grads_of(loss_fn, p: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    leaves = {k: v.clone().requires_grad_(True) for k, v in p.items()}
    loss = loss_fn(leaves)
    names = list(leaves)
    gs = torch.autograd.grad(loss, [leaves[k] for k in names])
    return dict(zip(names, gs, strict=True))


def make_batch(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "obs": rng.normal(size=(B, N, OBS)).astype(np.float32),
        "actions": rng.uniform(-1, 1, size=(B, N, ACT)).astype(np.float32),
        "rewards": rng.normal(size=(B, N)).astype(np.float32),
        "next_obs": rng.normal(size=(B, N, OBS)).astype(np.float32),
        "dones": np.array([[0, 0], [1, 0], [0, 1], [0, 0], [1, 1]], np.float32),
    }


def cfg(algorithm: str, **kw) -> MARLConfig:
    base = dict(
        algorithm=algorithm,
        actor_hidden=(4,),
        critic_hidden=(6,),
        lr_actor=LR_A,
        lr_critic=LR_C,
        gamma=GAMMA,
        tau=TAU,
        batch_size=B,
        buffer_size=10,
        # the plain construction, whose forward the formulas below write out (AgileRL's is
        # tested in test_marl_networks.py)
        layer_norm=False,
        init="torch",
        output_scale=1.0,
        critic_actions="input",
    )
    base.update(kw)
    return MARLConfig(**base)


def perturb_targets(learner, seed: int = 1, actor_scale: float = 0.3) -> None:
    """Make targets differ from the online nets, so that a mix-up would show."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for scale, nets in ((actor_scale, learner.actor_targets), (0.3, learner.critic_targets)):
            for p in nets.parameters():
                p.add_(scale * torch.randn(p.shape, generator=g))


def flat(obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    return torch.cat([obs.reshape(B, -1), actions.reshape(B, -1)], dim=1)


def test_maddpg_update_matches_hand_computation():
    learner = MADDPG(N, OBS, ACT, cfg("maddpg"), np.random.SeedSequence(3))
    perturb_targets(learner)
    batch = make_batch()
    t = {k: torch.tensor(v) for k, v in batch.items()}
    actor = [actor_params(learner, i) for i in range(N)]
    actor_t = [actor_params(learner, i, target=True) for i in range(N)]
    critic = [critic_params(learner, i) for i in range(N)]
    critic_t = [critic_params(learner, i, target=True) for i in range(N)]

    losses = learner.update(batch, np.random.default_rng(0))

    # next actions from the *target* actors, each on its own next observation
    next_a = torch.stack([forward(actor_t[j], t["next_obs"][:, j], tanh=True) for j in range(N)], 1)
    for i in range(N):
        q_next = forward(critic_t[i], flat(t["next_obs"], next_a), tanh=False)[:, 0]
        y = t["rewards"][:, i] + GAMMA * (1 - t["dones"][:, i]) * q_next

        def critic_loss(p, y=y):
            return torch.mean((forward(p, flat(t["obs"], t["actions"]), tanh=False)[:, 0] - y) ** 2)

        assert losses[f"critic_{i}"] == pytest.approx(float(critic_loss(critic[i])), rel=1e-5)
        new_critic = adam_first_step(critic[i], grads_of(critic_loss, critic[i]), LR_C)

        def actor_loss(p, i=i, q=new_critic):
            a_i = forward(p, t["obs"][:, i], tanh=True)
            acts = [t["actions"][:, j] if j != i else a_i for j in range(N)]
            return -forward(q, flat(t["obs"], torch.stack(acts, 1)), tanh=False).mean()

        assert losses[f"actor_{i}"] == pytest.approx(float(actor_loss(actor[i])), rel=1e-5)
        new_actor = adam_first_step(actor[i], grads_of(actor_loss, actor[i]), LR_A)

        got_critic, got_actor = critic_params(learner, i), actor_params(learner, i)
        got_critic_t = critic_params(learner, i, target=True)
        got_actor_t = actor_params(learner, i, target=True)
        for k in critic[i]:
            torch.testing.assert_close(got_critic[k], new_critic[k], atol=1e-6, rtol=1e-5)
            expected_t = TAU * new_critic[k] + (1 - TAU) * critic_t[i][k]
            torch.testing.assert_close(got_critic_t[k], expected_t, atol=1e-6, rtol=1e-5)
        for k in actor[i]:
            torch.testing.assert_close(got_actor[k], new_actor[k], atol=1e-6, rtol=1e-5)
            expected_t = TAU * new_actor[k] + (1 - TAU) * actor_t[i][k]
            torch.testing.assert_close(got_actor_t[k], expected_t, atol=1e-6, rtol=1e-5)


def test_matd3_twin_min_smoothing_and_clipping():
    sigma, clip = 0.8, 0.3
    c = cfg("matd3", target_noise=sigma, target_noise_clip=clip, policy_freq=2)
    learner = MATD3(N, OBS, ACT, c, np.random.SeedSequence(4))
    perturb_targets(learner, seed=2, actor_scale=2.0)  # saturated tanh: the [-1, 1] clamp acts
    batch = make_batch(1)
    t = {k: torch.tensor(v) for k, v in batch.items()}
    actor_t = [actor_params(learner, i, target=True) for i in range(N)]
    eps = np.random.default_rng(11).standard_normal((B, N, ACT)) * sigma
    assert np.abs(eps).max() > clip  # the clip is exercised
    eps = torch.tensor(np.minimum(np.maximum(eps, -clip), clip), dtype=torch.float32)
    raw = torch.stack([forward(actor_t[j], t["next_obs"][:, j], tanh=True) for j in range(N)], 1)
    assert (raw + eps).abs().max() > 1.0  # the action clamp is exercised
    next_a = torch.minimum(torch.maximum(raw + eps, torch.tensor(-1.0)), torch.tensor(1.0))
    for i in range(N):  # shift Q'_i2 so that each twin is the smaller one on some samples
        x_next = flat(t["next_obs"], next_a)
        p1, p2 = (critic_params(learner, i, twin, target=True) for twin in (0, 1))
        gap = forward(p1, x_next, tanh=False) - forward(p2, x_next, tanh=False)
        with torch.no_grad():  # the output bias of agent i's second target critic
            learner.critic_targets.params["2.bias"][learner.critic_member(i, 1)].add_(gap.median())
    critics = [[critic_params(learner, i, twin) for twin in (0, 1)] for i in range(N)]
    critic_t = [[critic_params(learner, i, twin, target=True) for twin in (0, 1)] for i in range(N)]

    losses = learner.update(batch, np.random.default_rng(11))

    for i in range(N):
        x_next = flat(t["next_obs"], next_a)
        q1 = forward(critic_t[i][0], x_next, tanh=False)[:, 0]
        q2 = forward(critic_t[i][1], x_next, tanh=False)[:, 0]
        assert not torch.equal(torch.minimum(q1, q2), q1)  # both critics win somewhere
        assert not torch.equal(torch.minimum(q1, q2), q2)
        y = t["rewards"][:, i] + GAMMA * (1 - t["dones"][:, i]) * torch.minimum(q1, q2)
        x = flat(t["obs"], t["actions"])
        expected = sum(
            torch.mean((forward(critics[i][k], x, tanh=False)[:, 0] - y) ** 2) for k in range(2)
        )
        assert losses[f"critic_{i}"] == pytest.approx(float(expected), rel=1e-5)
        assert f"actor_{i}" not in losses  # first call: no actor update with policy_freq 2


def test_matd3_actor_and_targets_only_every_policy_freq():
    c = cfg("matd3", policy_freq=2)
    learner = MATD3(N, OBS, ACT, c, np.random.SeedSequence(5))
    rng = np.random.default_rng(0)
    for call in range(1, 5):
        batch = make_batch(call)
        t = {k: torch.tensor(v) for k, v in batch.items()}
        before_actor = [actor_params(learner, i) for i in range(N)]
        before_critic = [critic_params(learner, i) for i in range(N)]

        def targets():
            return learner.actor_targets.state_dicts() + learner.critic_targets.state_dicts()

        before_targets = targets()
        losses = learner.update(batch, rng)
        after_targets = targets()
        actor_changed = any(
            not torch.equal(before_actor[i][k], actor_params(learner, i)[k])
            for i in range(N)
            for k in before_actor[i]
        )
        critic_changed = all(
            not torch.equal(before_critic[i]["0.weight"], critic_params(learner, i)["0.weight"])
            for i in range(N)
        )
        targets_changed = any(
            not torch.equal(b[k], a[k])
            for b, a in zip(before_targets, after_targets, strict=True)
            for k in b
        )
        assert critic_changed
        assert actor_changed == (call % 2 == 0)
        assert targets_changed == (call % 2 == 0)
        if call % 2 == 0:
            # actor loss on the first twin critic, as updated in this call
            for i in range(N):
                q1 = critic_params(learner, i)
                a_i = forward(before_actor[i], t["obs"][:, i], tanh=True)
                acts = [t["actions"][:, j] if j != i else a_i for j in range(N)]
                expected = -forward(q1, flat(t["obs"], torch.stack(acts, 1)), tanh=False).mean()
                assert losses[f"actor_{i}"] == pytest.approx(float(expected), rel=1e-5)


def test_soft_update_formula():
    g = torch.Generator().manual_seed(0)
    net, target = [torch.randn(3, 2, generator=g)], [torch.randn(3, 2, generator=g)]
    w, wt = net[0].clone(), target[0].clone()
    soft_update(net, target, 0.25)
    torch.testing.assert_close(target[0], 0.25 * w + 0.75 * wt)
    torch.testing.assert_close(net[0], w)  # the online net is untouched


def test_replay_buffer_ring_and_roundtrip():
    buf = ReplayBuffer(capacity=3, n_agents=2, obs_dim=1, act_dim=1)
    for k in range(5):
        buf.add(
            obs=np.full((2, 1), k),
            actions=np.full((2, 1), -k),
            rewards=np.full(2, 10 * k),
            next_obs=np.full((2, 1), k + 1),
            dones=np.zeros(2),
        )
    assert len(buf) == 3
    assert sorted(buf.arrays["obs"][:, 0, 0].tolist()) == [2.0, 3.0, 4.0]  # 0 and 1 overwritten
    sample = buf.sample(50, np.random.default_rng(0))
    assert set(sample["obs"][:, 0, 0].tolist()) == {2.0, 3.0, 4.0}
    np.testing.assert_array_equal(sample["next_obs"], sample["obs"] + 1)  # rows stay joint
    np.testing.assert_array_equal(sample["rewards"][:, 0], 10 * sample["obs"][:, 0, 0])
    copy = ReplayBuffer(capacity=3, n_agents=2, obs_dim=1, act_dim=1)
    copy.load_state_dict(buf.state_dict())
    assert (copy.size, copy.cursor) == (buf.size, buf.cursor)
    for k in buf.arrays:
        np.testing.assert_array_equal(copy.arrays[k], buf.arrays[k])


def test_ou_noise_recurrence_and_reset():
    c = MARLConfig(noise="ou", expl_noise=0.3, theta=0.5, dt=0.1, mean_noise=0.2)
    noise = ActionNoise(c, 2, 3)
    rng, ref = np.random.default_rng(4), np.random.default_rng(4)
    x = np.zeros((2, 3))
    for _ in range(5):
        got = noise.sample(rng)
        x = x + 0.5 * (0.2 - x) * 0.1 + 0.3 * np.sqrt(0.1) * ref.standard_normal((2, 3))
        np.testing.assert_allclose(got, x, rtol=1e-12)
    noise.reset()
    np.testing.assert_array_equal(noise.state, 0.0)
    gauss = ActionNoise(MARLConfig(noise="gaussian", expl_noise=0.3), 2, 3)
    np.testing.assert_allclose(
        gauss.sample(np.random.default_rng(1)),
        0.3 * np.random.default_rng(1).standard_normal((2, 3)),
    )


def test_act_adds_noise_and_clips():
    learner = MADDPG(N, OBS, ACT, cfg("maddpg"), np.random.SeedSequence(3))
    obs = np.random.default_rng(0).normal(size=(N, OBS)).astype(np.float32)
    clean = learner.act(obs)
    p = actor_params(learner, 1)
    manual = forward(p, torch.tensor(obs[1]), tanh=True).numpy()
    np.testing.assert_allclose(clean[1], manual, rtol=1e-6)
    noisy = learner.act(obs, noise=np.full((N, ACT), 5.0))
    np.testing.assert_array_equal(noisy, 1.0)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="tau"):
        MARLConfig(tau=0.0)
    with pytest.raises(ValueError, match="algorithm"):
        MARLConfig(algorithm="ppo")  # type: ignore[arg-type]


def test_same_seed_same_initial_weights_and_global_rng_untouched():
    torch.manual_seed(123)
    before = torch.rand(3)
    torch.manual_seed(123)
    a = MADDPG(N, OBS, ACT, cfg("maddpg"), np.random.SeedSequence(8))
    after = torch.rand(3)
    torch.testing.assert_close(before, after)  # the global torch stream was not consumed
    b = MADDPG(N, OBS, ACT, cfg("maddpg"), np.random.SeedSequence(8))
    c = MADDPG(N, OBS, ACT, cfg("maddpg"), np.random.SeedSequence(9))
    wa, wb, wc = (actor_params(x, 0)["0.weight"] for x in (a, b, c))
    assert torch.equal(wa, wb) and not torch.equal(wa, wc)


class _NoActing:
    """Stands in for the actors' numpy copies (hebbx.marl.acting), which read the weights'
    values: a meta tensor has none."""

    def __init__(self, actors) -> None:
        pass

    def refresh(self, actors) -> None:
        pass


@pytest.mark.parametrize("device", ["meta", torch.device("meta")], ids=["str", "torch.device"])
def test_device_argument_puts_every_tensor_on_that_device(monkeypatch, device):
    """Runs in every torch build: on the meta device (shapes without data), not the CPU
    default, are every parameter of the actors, critics and their targets, the parameters
    the optimizers step (the networks' own), and the optimizers' state once a checkpoint
    written on the CPU is loaded."""
    import hebbx.marl.maddpg as maddpg

    monkeypatch.setattr(maddpg, "StackedActors", _NoActing)
    cpu = MATD3(N, OBS, ACT, cfg("matd3", policy_freq=2), np.random.SeedSequence(3))
    for _ in range(2):  # the second update also steps the actors: every optimizer has state
        cpu.update(make_batch(), np.random.default_rng(0))
    learner = MATD3(N, OBS, ACT, cfg("matd3", policy_freq=2), np.random.SeedSequence(3), device)
    learner.load_state_dict(cpu.state_dict())
    meta = torch.device("meta")
    assert learner.device == meta
    assert learner.actors.n == N and learner.critics.n == learner.critic_targets.n == 2 * N
    nets = (learner.actors, learner.critics, learner.actor_targets, learner.critic_targets)
    tensors = [t for net in nets for t in net.parameters()]
    assert tensors and {t.device for t in tensors} == {meta}
    for opt, net in (
        (learner.actor_optimizer, learner.actors),
        (learner.critic_optimizer, learner.critics),
    ):
        assert [id(p) for p in opt.params] == [id(p) for p in net.parameters()]
        state = [*opt.exp_avg, *opt.exp_avg_sq, opt.step_count]
        assert {v.device for v in state} == {meta}
