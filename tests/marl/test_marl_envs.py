"""PettingZoo adapters: seeding honoured, the episode metric, stacking, metadata."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from hebbx.marl.envs import (  # noqa: E402
    draw_reset_seed,
    env_metadata,
    env_spec,
    make_env,
    run_episode,
    stack_obs,
)

ENVS = {"multiwalker": (3, 31, 4), "waterworld": (5, 242, 2)}


def fixed_policy(obs_dim: int, act_dim: int, seed: int = 0):
    """A deterministic nonlinear policy: tanh of a fixed random linear map."""
    w = np.random.default_rng(seed).normal(0.0, 0.3, size=(obs_dim, act_dim))
    return lambda obs: np.tanh(obs @ w)


@pytest.fixture(scope="module", params=sorted(ENVS))
def named_env(request):
    env = make_env(request.param)
    yield request.param, env
    env.close()


def test_spec_and_metadata(named_env):
    name, env = named_env
    n_agents, obs_dim, act_dim = ENVS[name]
    meta = env_metadata(name, env)
    assert (meta["n_agents"], meta["obs_dim"], meta["act_dim"]) == (n_agents, obs_dim, act_dim)
    assert meta["pettingzoo_version"] == "1.25.0"
    assert (
        meta["env_version"]
        == {"multiwalker": "multiwalker_v9", "waterworld": "waterworld_v4"}[name]
    )
    assert meta["agents"] == list(env.possible_agents)
    assert (meta["act_low"], meta["act_high"]) == (-1.0, 1.0)
    if name == "waterworld":
        assert meta["env_kwargs"] == {"n_pursuers": 5}
    assert env.render_mode is None


def test_overrides_reach_the_env():
    env = make_env("waterworld", n_pursuers=3)
    try:
        assert len(env.possible_agents) == 3
        assert env_metadata("waterworld", env, n_pursuers=3)["overrides"] == {"n_pursuers": 3}
    finally:
        env.close()
    with pytest.raises(ValueError, match="unknown MARL env"):
        make_env("pong")


def test_same_seed_same_first_obs_and_return(named_env):
    name, env = named_env
    _, obs_dim, act_dim = ENVS[name]
    policy = fixed_policy(obs_dim, act_dim)
    first_a, _ = env.reset(seed=123)
    first_a = {k: v.copy() for k, v in first_a.items()}
    ret_a = run_episode(env, policy, seed=123, max_steps=30)
    # a different seed in between must not leak into the next episode with seed 123
    ret_other = run_episode(env, policy, seed=456, max_steps=30)
    fresh = make_env(name)
    try:
        first_b, _ = fresh.reset(seed=123)
        ret_b = run_episode(fresh, policy, seed=123, max_steps=30)
    finally:
        fresh.close()
    ret_c = run_episode(env, policy, seed=123, max_steps=30)
    for agent in env.possible_agents:
        np.testing.assert_array_equal(first_a[agent], first_b[agent])
    assert ret_a == ret_b == ret_c
    assert ret_other != ret_a


def test_different_seed_different_first_obs(named_env):
    name, env = named_env
    obs_1, _ = env.reset(seed=1)
    obs_1 = {k: v.copy() for k, v in obs_1.items()}
    obs_2, _ = env.reset(seed=2)
    assert any(not np.array_equal(obs_1[a], obs_2[a]) for a in env.possible_agents)


def test_run_episode_matches_a_plain_loop(named_env):
    """The metric stated with PettingZoo's API directly: sum rewards per agent, mean over agents."""
    name, env = named_env
    _, obs_dim, act_dim = ENVS[name]
    policy = fixed_policy(obs_dim, act_dim, seed=5)
    obs, _ = env.reset(seed=77)
    totals = {a: 0.0 for a in env.possible_agents}
    steps = 0
    while env.agents and steps < 60:
        actions = {}
        for i, agent in enumerate(env.possible_agents):
            if agent in env.agents:
                row = np.asarray(obs[agent], dtype=np.float32)[None, :]
                full = np.zeros((len(env.possible_agents), obs_dim), np.float32)
                full[i] = row
                actions[agent] = np.clip(policy(full)[i], -1, 1).astype(np.float32)
        obs, rewards, _, _, _ = env.step(actions)
        for agent, r in rewards.items():
            totals[agent] += r
        steps += 1
    expected = sum(totals.values()) / len(totals)
    got, got_steps = run_episode(env, policy, seed=77, max_steps=60)
    assert got_steps == steps
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_multiwalker_episode_ends_when_a_walker_falls():
    """With zero torques the walkers collapse long before the 500-step limit."""
    env = make_env("multiwalker")
    try:
        ret, steps = run_episode(env, lambda o: np.zeros((3, 4)), seed=3)
        assert steps < 500
        assert env.agents == []
        # the fall penalty (-100 to every agent, PettingZoo's terminate_reward) dominates
        assert ret < -50
    finally:
        env.close()


class ScriptedEnv:
    """Two agents: agent_1 leaves after 2 steps, agent_0 after 4; rewards known in advance."""

    possible_agents = ["agent_0", "agent_1"]

    def __init__(self) -> None:
        from gymnasium import spaces

        self._obs = spaces.Box(-10, 10, (2,), np.float32)
        self._act = spaces.Box(-1, 1, (1,), np.float32)
        self.agents: list[str] = []
        self.seen_obs: list[np.ndarray] = []
        self.seen_actions: list[dict] = []

    def observation_space(self, agent):
        return self._obs

    def action_space(self, agent):
        return self._act

    def reset(self, seed=None, options=None):
        self.t = 0
        self.agents = list(self.possible_agents)
        return {a: np.full(2, i + 1.0, np.float32) for i, a in enumerate(self.agents)}, {}

    def step(self, actions):
        self.seen_actions.append(dict(actions))
        self.t += 1
        rewards = {"agent_0": float(self.t)}  # 1 + 2 + 3 + 4 = 10
        if "agent_1" in self.agents:
            rewards["agent_1"] = 3.0  # 3 + 3 = 6
        terms = {a: (a == "agent_1" and self.t == 2) or self.t == 4 for a in self.agents}
        obs = {a: np.full(2, 5.0, np.float32) for a in self.agents}
        self.agents = [a for a in self.agents if not terms[a]]
        return obs, rewards, terms, {a: False for a in terms}, {}


def test_early_terminating_agent():
    env = ScriptedEnv()
    seen = []

    def policy(obs):
        seen.append(obs.copy())
        return np.full((2, 1), 2.0)  # out of bounds on purpose: must be clipped to 1

    ret, steps = run_episode(env, policy, seed=0)
    assert steps == 4
    assert ret == pytest.approx((10.0 + 6.0) / 2)
    assert [sorted(a) for a in env.seen_actions] == [["agent_0", "agent_1"]] * 2 + [["agent_0"]] * 2
    assert all(float(a["agent_0"][0]) == 1.0 for a in env.seen_actions)
    np.testing.assert_array_equal(seen[0], [[1.0, 1.0], [2.0, 2.0]])
    np.testing.assert_array_equal(seen[2], [[5.0, 5.0], [0.0, 0.0]])  # agent_1 done: zeros


def test_stack_obs_order_and_zero_rows():
    obs = {"b": [3.0, 4.0], "a": [1.0, 2.0]}
    out = stack_obs(obs, ["a", "b", "c"], 2, dtype=np.float64)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, [[1, 2], [3, 4], [0, 0]])


def test_reset_seeds_come_from_the_generator():
    a = [draw_reset_seed(np.random.default_rng(9)) for _ in range(2)]
    assert a[0] == a[1]
    rng = np.random.default_rng(9)
    assert draw_reset_seed(rng) != draw_reset_seed(rng)


def test_env_spec_rejects_heterogeneous_agents():
    env = ScriptedEnv()
    from gymnasium import spaces

    env.action_space = lambda agent: spaces.Box(-1, 1, (1 if agent == "agent_0" else 2,))
    with pytest.raises(ValueError, match="different"):
        env_spec(env)
