"""The evolved methods' variants (issue 32: why the paper's Baseline never learned): each one
does what its name says, and none touches the jobs made before them."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from hebbx.marl.envs import env_spec, make_env  # noqa: E402
from hebbx.marl.evolved import Acting, EvolvedPolicy, controller_for  # noqa: E402
from hebbx.tasks.marl_task import VARIANT_DEFAULTS, validate_config  # noqa: E402

BASE = {"env": "multiwalker", "budget_steps": 1000}


@pytest.fixture(scope="module")
def spec():
    env = make_env("multiwalker")
    try:
        yield env_spec(env)
    finally:
        env.close()


def hand_forward(genome, sizes, x, output):
    """The bias-free network written out: tanh hidden layers, then ``output``."""
    off = 0
    layers = list(zip(sizes[:-1], sizes[1:], strict=True))
    for n, (pre, post) in enumerate(layers):
        w = genome[off : off + pre * post].reshape(post, pre)
        off += pre * post
        z = w @ x
        x = output(z) if n == len(layers) - 1 else np.tanh(z)
    return x


def test_variants_at_their_defaults_leave_the_config_as_before():
    for method in ("hebbian", "baseline"):
        plain = validate_config({**BASE, "method": method})
        assert not set(VARIANT_DEFAULTS) & set(plain["evolved"])
        spelled = validate_config({**BASE, "method": method, "evolved": dict(VARIANT_DEFAULTS)})
        assert spelled == plain


def test_a_variant_is_part_of_the_job_config():
    config = validate_config(
        {**BASE, "method": "baseline", "evolved": {"acting_weights": "redrawn", "sigma0": 0.3}}
    )
    assert config["evolved"]["acting_weights"] == "redrawn"
    assert "covariance" not in config["evolved"]


@pytest.mark.parametrize(
    ("evolved", "message"),
    [
        ({"acting_weights": "redrawn"}, "evolved.acting_weights: applies to the baseline only"),
        ({"covariance": "block"}, "covariance: unknown 'block'"),
        ({"output_activation": "relu"}, "output_activation: unknown 'relu'"),
        ({"genome_bound": 0.0}, "genome_bound: must be > 0"),
        ({"weight_init": "zeros"}, "weight_init: unknown 'zeros'"),
        ({"genome_bound": 0.5}, "genome_bound: the start"),
    ],
)
def test_bad_variants_are_refused(evolved, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        validate_config({**BASE, "method": "hebbian", "evolved": evolved})


def test_redrawn_weights_never_let_the_genome_act(spec):
    controller = controller_for("baseline", spec)
    genomes = np.random.default_rng(1).uniform(-1, 1, (2, controller.genome_size))
    obs = np.random.default_rng(2).uniform(-1, 1, (spec.n_agents, spec.obs_dim))
    actions = {}
    for redraw in (False, True):
        for g, genome in enumerate(genomes):
            policy = EvolvedPolicy(controller, genome, spec.n_agents, Acting(redraw_weights=redraw))
            policy.reset(np.random.default_rng(3))
            actions[redraw, g] = policy(obs)
    assert not np.array_equal(actions[False, 0], actions[False, 1])
    assert np.array_equal(actions[True, 0], actions[True, 1])
    # the redrawn weights: U[-1, 1] from the episode's generator, every agent its own
    drawn = np.random.default_rng(3).uniform(-1, 1, (spec.n_agents, controller.n_weights))
    sizes = (spec.obs_dim, 16, spec.act_dim)
    for agent in range(spec.n_agents):
        want = hand_forward(drawn[agent], sizes, obs[agent], np.tanh)
        np.testing.assert_allclose(actions[True, 0][agent], want, rtol=1e-12, atol=1e-12)


def test_sigmoid_outputs_and_the_2a_minus_1_map(spec):
    genome = np.random.default_rng(4).uniform(-1, 1, 560)
    obs = np.random.default_rng(5).uniform(-1, 1, (spec.n_agents, spec.obs_dim))
    sizes = (spec.obs_dim, 16, spec.act_dim)
    sigmoid = controller_for("baseline", spec, activations=("tanh", "sigmoid"))
    tanh = controller_for("baseline", spec)
    cases = [
        (sigmoid, Acting(), lambda z: 1.0 / (1.0 + np.exp(-z))),
        (tanh, Acting(action_map="2a-1"), lambda z: 2.0 * np.tanh(z) - 1.0),
    ]
    for controller, acting, output in cases:
        policy = EvolvedPolicy(controller, genome, spec.n_agents, acting)
        policy.reset(np.random.default_rng(0))
        got = policy(obs)
        for agent in range(spec.n_agents):
            want = hand_forward(genome, sizes, obs[agent], output)
            np.testing.assert_allclose(got[agent], want, rtol=1e-9, atol=1e-9)
    assert (EvolvedPolicy(sigmoid, genome, spec.n_agents)(obs) > 0).all()


def test_the_copys_hebbian_weights_start_small(spec):
    controller = controller_for("hebbian", spec, weight_init="normal_0.01")
    policy = EvolvedPolicy(controller, np.zeros(controller.genome_size), spec.n_agents)
    policy.reset(np.random.default_rng(6))
    want = np.random.default_rng(6).normal(0.0, 0.01, (spec.n_agents, controller.n_weights))
    assert np.array_equal(policy.weights, want.T)


def test_variant_jobs_run_through_the_task(tmp_path):
    """A full-covariance, bounded Baseline whose evaluation plays fresh networks: every
    evaluation return is the same (the genome never acts there), the genomes stay in the box,
    and the optimizer is recorded."""
    from hebbx.tasks import JobContext
    from hebbx.tasks.marl_task import marl_task

    config = validate_config(
        {
            "env": "multiwalker",
            "method": "baseline",
            "budget_steps": 600,
            "eval_every_steps": 200,
            "eval_episodes": 2,
            "episode_steps": 20,
            "evolved": {
                "population": 6,
                "covariance": "full",
                "genome_bound": 0.5,
                "x0_low": -0.5,
                "x0_high": 0.5,
                "acting_weights": "redrawn_in_evaluation",
            },
        }
    )
    tables = marl_task(config, np.random.SeedSequence(9), JobContext(checkpoint_dir=None))
    curve, final = tables["curve"].to_pylist(), tables["final"].to_pylist()[0]
    assert len({row["episode_return"] for row in curve}) == 1
    assert len({row["train_best"] for row in curve}) > 1  # training played the genomes
    assert final["optimizer"] == "CMA-ES (pycma)"
    assert max(abs(v) for v in final["genome"]) <= 0.5
