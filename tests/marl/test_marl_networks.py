"""The MADDPG / MATD3 networks against AgileRL 2.2.8's construction as its source states it
(hebbx.marl.networks' docstring cites the lines), and the plain construction against the
paper's parameter counts."""

import math

import pytest
import torch
from torch import nn

from hebbx.marl.config import MARLConfig
from hebbx.marl.networks import make_actor, make_critic, parameter_count

PLAIN = dict(layer_norm=False, init="torch", output_scale=1.0, critic_actions="input")


def test_actor_is_linear_layernorm_relu_blocks_then_tanh():
    actor = make_actor(31, 4, MARLConfig())
    kinds = [type(m) for m in actor]
    assert kinds == [nn.Linear, nn.LayerNorm, nn.ReLU] * 2 + [nn.Linear, nn.Tanh]
    assert [m.out_features for m in actor if isinstance(m, nn.Linear)] == [400, 300, 4]


@pytest.mark.parametrize("build", ["actor", "critic"])
def test_every_linear_is_orthogonal_gain_root_two_and_the_output_a_tenth_of_that(build):
    torch.manual_seed(0)
    net = (
        make_actor(31, 4, MARLConfig()) if build == "actor" else make_critic(3, 31, 4, MARLConfig())
    )
    linears = [m for m in net.modules() if isinstance(m, nn.Linear)]
    for k, m in enumerate(linears):
        w = m.weight.detach().double()
        gain = math.sqrt(2.0) * (0.1 if k == len(linears) - 1 else 1.0)
        small = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w  # the orthonormal side
        eye = torch.eye(small.shape[0], dtype=w.dtype)
        torch.testing.assert_close(small, gain**2 * eye, atol=1e-5 * gain**2, rtol=0)
        assert torch.count_nonzero(m.bias) == 0


def test_latent_critic_is_the_agilerl_formula_written_out():
    torch.manual_seed(1)
    critic = make_critic(2, 3, 2, MARLConfig(critic_hidden=(5, 4)))
    with torch.no_grad():  # affine LayerNorm parameters away from 1 / 0, so they count
        for m in critic.modules():
            if isinstance(m, nn.LayerNorm):
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.5, 0.5)
    p = {k: v.detach() for k, v in critic.state_dict().items()}
    x = torch.randn(7, 2 * 3 + 2 * 2)
    obs, act = x[:, :6], x[:, 6:]

    def norm(v, g=None, b=None):
        out = (v - v.mean(1, keepdim=True)) / torch.sqrt(
            v.var(1, unbiased=False, keepdim=True) + 1e-5
        )
        return out if g is None else out * g + b

    h = torch.relu(
        norm(
            obs @ p["encoder.0.weight"].T + p["encoder.0.bias"],
            p["encoder.1.weight"],
            p["encoder.1.bias"],
        )
    )
    z = torch.cat([h, norm(act)], 1)
    h2 = torch.relu(
        norm(z @ p["head.0.weight"].T + p["head.0.bias"], p["head.1.weight"], p["head.1.bias"])
    )
    want = h2 @ p["head.3.weight"].T + p["head.3.bias"]
    torch.testing.assert_close(critic(x), want)


def test_the_action_norm_discards_the_joint_actions_scale_and_mean():
    """AgileRL's normalised joint action: Q(s, c a + d) = Q(s, a) for c > 0; without the
    norm the critic sees the difference."""
    torch.manual_seed(2)
    x = torch.randn(16, 3 * 31 + 3 * 4)
    scaled = x.clone()
    scaled[:, 93:] = 3.0 * x[:, 93:] + 0.5
    normed = make_critic(3, 31, 4, MARLConfig())
    torch.testing.assert_close(normed(scaled), normed(x), rtol=1e-4, atol=1e-5)
    torch.manual_seed(2)
    raw = make_critic(3, 31, 4, MARLConfig(critic_action_norm=False))
    assert not torch.allclose(raw(scaled), raw(x), rtol=1e-3, atol=1e-4)


@pytest.mark.parametrize(
    ("algorithm", "n", "obs", "act", "paper"),
    [
        ("maddpg", 3, 31, 4, 891_915),  # the paper's Table: multiwalker
        ("matd3", 3, 31, 4, 1_380_918),
        ("maddpg", 5, 242, 2, 4_135_515),  # waterworld, 5 pursuers
    ],
)
def test_parameter_counts(algorithm, n, obs, act, paper):
    plain = MARLConfig(algorithm=algorithm, **PLAIN)
    assert parameter_count(plain, n, obs, act) == paper
    # AgileRL's: LayerNorm scale and shift on each hidden layer (2 x (400 + 300) per net);
    # the critic's joint action moves from the first layer (400 weights per input) to the
    # second (300 per input)
    critics = 2 if algorithm == "matd3" else 1
    per_actor = 2 * (400 + 300)
    per_critic = 2 * (400 + 300) - n * act * 400 + n * act * 300
    got = parameter_count(MARLConfig(algorithm=algorithm), n, obs, act)
    assert got == paper + n * (per_actor + critics * per_critic)
