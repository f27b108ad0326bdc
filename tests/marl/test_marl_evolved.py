"""Evolved controllers on the PettingZoo envs, against a hand-written loop over ``env.step``.

The hand loop states the documented behaviour with plain numpy, one agent at a time: the
episode's Generator draws the reset seed, then every agent's U[-1, 1] weights (Hebbian) in
agent order; each layer is y = tanh(W x) with W[post, pre] taken row-major from the flat
vector, input layer first; the ABCD rule dW = mu (A y x^T + B x + C y + D) is applied to a
layer after its forward; rules are laid out [A | B | C | D].
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from hebbx.core.seeding import child  # noqa: E402
from hebbx.marl.envs import env_spec, make_env, run_episode  # noqa: E402
from hebbx.marl.evolved import (  # noqa: E402
    EvolvedPolicy,
    PopulationEvaluator,
    controller_for,
    episode_start,
    play_episode,
)

MU = 0.1


def layer_shapes(sizes):
    return [(post, pre) for pre, post in zip(sizes[:-1], sizes[1:], strict=True)]


def split(flat, sizes):
    mats, off = [], 0
    for post, pre in layer_shapes(sizes):
        mats.append(flat[off : off + post * pre].reshape(post, pre).copy())
        off += post * pre
    return mats


def hand_episode(env, kind, genome, seed, sizes, max_steps):
    """(return, steps, final per-agent weight matrices) written from the documentation."""
    agents = list(env.possible_agents)
    n_weights = sum(a * b for a, b in layer_shapes(sizes))
    rng = np.random.default_rng(seed)
    reset_seed = int(rng.integers(0, 2**31 - 1))
    if kind == "hebbian":
        flat = rng.uniform(-1.0, 1.0, size=(len(agents), n_weights))
        rules = [split(r, sizes) for r in genome.reshape(4, n_weights)]  # A, B, C, D
    else:
        flat = np.tile(genome, (len(agents), 1))
    weights = [split(flat[i], sizes) for i in range(len(agents))]
    obs, _ = env.reset(seed=reset_seed)
    totals = {a: 0.0 for a in agents}
    steps = 0
    while env.agents and steps < max_steps:
        actions = {}
        for i, agent in enumerate(agents):
            if agent not in env.agents:
                continue
            x = np.asarray(obs[agent], dtype=np.float64)
            for layer, w in enumerate(weights[i]):
                y = np.tanh(w @ x)
                if kind == "hebbian":
                    a, b, c, d = (r[layer] for r in rules)
                    w += MU * (a * np.outer(y, x) + b * x[None, :] + c * y[:, None] + d)
                x = y
            actions[agent] = np.clip(x, -1.0, 1.0).astype(np.float32)
        obs, rewards, _, _, _ = env.step(actions)
        for agent, r in rewards.items():
            totals[agent] += r
        steps += 1
    return sum(totals.values()) / len(agents), steps, weights


@pytest.fixture(scope="module")
def envs():
    made = {name: make_env(name) for name in ("multiwalker", "waterworld")}
    yield made
    for env in made.values():
        env.close()


@pytest.mark.parametrize("kind", ["hebbian", "baseline"])
def test_adapter_equals_hand_loop_on_multiwalker(envs, kind):
    env = envs["multiwalker"]
    spec = env_spec(env)
    controller = controller_for(kind, spec)
    sizes = (spec.obs_dim, 16, spec.act_dim)
    assert controller.sizes == sizes
    genome = np.random.default_rng(11).uniform(-0.5, 0.5, controller.genome_size)
    seed = np.random.SeedSequence(21)

    expected, expected_steps, hand_weights = hand_episode(env, kind, genome, seed, sizes, 150)

    policy = EvolvedPolicy(controller, genome, spec.n_agents)
    reset_seed, rng = episode_start(seed)
    policy.reset(rng)
    got, got_steps = run_episode(env, policy, reset_seed, 150)
    assert got_steps == expected_steps
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-9)
    for i in range(spec.n_agents):
        flat = np.concatenate([w.ravel() for w in hand_weights[i]])
        np.testing.assert_allclose(policy.weights[:, i], flat, rtol=1e-9, atol=1e-9)
    assert play_episode(env, controller, genome, seed, 150) == (got, got_steps)


class Recorder:
    """Passes calls to a parallel env and keeps what went in and came out."""

    def __init__(self, env):
        self.env, self.obs, self.actions, self.rewards = env, [], [], []

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.obs.append(obs)
        return obs, info

    def step(self, actions):
        self.actions.append({a: np.array(v) for a, v in actions.items()})
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        self.obs.append(obs)
        self.rewards.append(dict(rewards))
        return obs, rewards, terms, truncs, infos


@pytest.mark.parametrize("kind", ["hebbian", "baseline"])
def test_adapter_equals_hand_controller_on_waterworld(envs, kind):
    """Open loop on the recorded observations: waterworld's replays are not always exact
    (hebbx.marl.envs), so the hand controller reads the observations the adapter saw."""
    env = Recorder(envs["waterworld"])
    spec = env_spec(env)
    controller = controller_for(kind, spec)
    sizes = (spec.obs_dim, 16, spec.act_dim)
    genome = np.random.default_rng(12).uniform(-0.5, 0.5, controller.genome_size)
    seed = np.random.SeedSequence(22)
    got, steps = play_episode(env, controller, genome, seed, 40)
    assert steps == 40 == len(env.actions)

    agents = list(spec.agents)
    n_weights = controller.n_weights
    rng = np.random.default_rng(seed)
    rng.integers(0, 2**31 - 1)  # the reset seed comes first
    flat = (
        rng.uniform(-1.0, 1.0, size=(len(agents), n_weights))
        if kind == "hebbian"
        else np.tile(genome, (len(agents), 1))
    )
    weights = [split(flat[i], sizes) for i in range(len(agents))]
    rules = [split(r, sizes) for r in genome.reshape(4, -1)] if kind == "hebbian" else None
    for t in range(steps):
        for i, agent in enumerate(agents):
            x = np.asarray(env.obs[t][agent], dtype=np.float64)
            for layer, w in enumerate(weights[i]):
                y = np.tanh(w @ x)
                if rules is not None:
                    a, b, c, d = (r[layer] for r in rules)
                    w += MU * (a * np.outer(y, x) + b * x[None, :] + c * y[:, None] + d)
                x = y
            np.testing.assert_allclose(env.actions[t][agent], np.clip(x, -1, 1), atol=1e-6)
    totals = [sum(r[a] for r in env.rewards) for a in agents]
    assert got == pytest.approx(np.mean(totals), rel=1e-12)


def test_weights_are_per_agent_and_redrawn_every_episode(envs):
    spec = env_spec(envs["multiwalker"])
    hebbian = controller_for("hebbian", spec)
    policy = EvolvedPolicy(hebbian, np.zeros(hebbian.genome_size), spec.n_agents)
    rng = np.random.default_rng(0)
    policy.reset(rng)
    first = policy.weights.copy()
    assert first.shape == (560, 3)
    assert np.all(np.abs(first) <= 1.0)
    assert not np.allclose(first[:, 0], first[:, 1])  # every agent its own weights
    policy.reset(rng)
    assert not np.allclose(policy.weights, first)  # a new episode, new weights

    baseline = controller_for("baseline", spec)
    genome = np.arange(baseline.genome_size, dtype=float)
    policy = EvolvedPolicy(baseline, genome, spec.n_agents)
    policy.reset(rng)
    for i in range(spec.n_agents):  # one copy of the evolved weights for every agent
        np.testing.assert_array_equal(policy.weights[:, i], genome)


def test_a_plastic_policy_restarts_with_its_episode(envs):
    """One policy, two episodes from the same seed: the first episode changes its weights,
    and reset() puts back the weights the episode's seed draws, so the second episode is the
    first again (the hand loop's, which starts fresh)."""
    env = envs["multiwalker"]
    spec = env_spec(env)
    controller = controller_for("hebbian", spec)
    genome = np.random.default_rng(3).uniform(-1, 1, controller.genome_size)
    seed = np.random.SeedSequence(5)
    expected, expected_steps, _ = hand_episode(
        env, "hebbian", genome, seed, (spec.obs_dim, 16, spec.act_dim), 60
    )
    policy = EvolvedPolicy(controller, genome, spec.n_agents)
    reset_seed, rng = episode_start(seed)
    policy.reset(rng)
    start = policy.weights.copy()
    first = run_episode(env, policy, reset_seed, 60)
    assert not np.allclose(policy.weights, start)  # the episode changed the weights
    reset_seed, rng = episode_start(seed)
    policy.reset(rng)  # the same policy object: nothing may carry over
    np.testing.assert_array_equal(policy.weights, start)
    second = run_episode(env, policy, reset_seed, 60)
    assert second == first
    assert first[1] == expected_steps
    assert first[0] == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_population_fitness_is_mean_over_member_episodes_for_any_worker_count(envs):
    env = envs["multiwalker"]
    controller = controller_for("hebbian", env_spec(env))
    genomes = np.random.default_rng(7).uniform(-1, 1, (4, controller.genome_size))
    seed = np.random.SeedSequence(9, spawn_key=(1, 0))
    cap, episodes = 8, 2
    expected = np.zeros(4)
    expected_steps = 0
    for m in range(4):
        for r in range(episodes):
            ret, n = play_episode(env, controller, genomes[m], child(seed, m, r), cap)
            expected[m] += ret / episodes
            expected_steps += n
    for workers in (1, 2):
        with PopulationEvaluator("multiwalker", controller, workers, cap) as evaluator:
            fitness, steps = evaluator.fitness(genomes, seed, episodes)
        np.testing.assert_allclose(fitness, expected, rtol=1e-12)
        assert steps == expected_steps


def test_rejects_what_it_cannot_run(envs):
    spec = env_spec(envs["multiwalker"])
    with pytest.raises(ValueError, match="kind"):
        controller_for("recurrent", spec)
    with pytest.raises(ValueError, match="genome"):
        EvolvedPolicy(controller_for("baseline", spec), np.zeros(3), 3)
    with pytest.raises(ValueError, match="eval_workers"):
        PopulationEvaluator("multiwalker", controller_for("baseline", spec), workers=0)


@pytest.mark.parametrize("kind", ["hebbian", "baseline"])
def test_policy_steps_as_batch_forward_update_bit_for_bit(envs, kind):
    """EvolvedPolicy calls the kernel with buffers made once; the swarm's wrapper, which
    makes them on every call, must give the same actions and weights, every step."""
    from hebbx.control.network import batch_forward_update

    spec = env_spec(envs["multiwalker"])
    controller = controller_for(kind, spec)
    genome = np.random.default_rng(5).uniform(-0.5, 0.5, controller.genome_size)
    policy = EvolvedPolicy(controller, genome, spec.n_agents)
    policy.reset(np.random.default_rng(6))
    weights, initial = policy.weights.copy(), policy.weights.copy()
    inputs = np.random.default_rng(7).normal(0.0, 2.0, (60, spec.n_agents, spec.obs_dim))
    for obs in inputs.astype(np.float32):
        want = batch_forward_update(
            obs, weights, policy.rules, controller.sizes, controller.plastic, controller.mu
        )
        got = policy(obs)
        assert got.tobytes() == want.tobytes()
        assert policy.weights.tobytes() == weights.tobytes()
    assert np.array_equal(initial, policy.weights) == (kind == "baseline")  # plastic: moved
