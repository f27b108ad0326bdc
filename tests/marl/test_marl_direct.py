"""hebbx.marl.direct against PettingZoo's own parallel_env, step by step and job by job."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
# loaded at collection, so that conftest puts torch on one thread for every test here
torch = pytest.importorskip("torch")

from hebbx.marl import direct  # noqa: E402
from hebbx.marl.envs import make_env, make_pettingzoo_env  # noqa: E402


def same_value(a, b) -> bool:
    """Equal in value, type and (for arrays) dtype; -0.0 and 0.0 count as different."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            type(a) is type(b)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and a.tobytes() == b.tobytes()
        )
    if isinstance(a, dict):
        return type(b) is dict and a.keys() == b.keys() and all(same_value(a[k], b[k]) for k in a)
    return type(a) is type(b) and (a == b) and np.signbit(a) == np.signbit(b)


def same_or_both_nan(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def step_both(reference, candidate, rng, episodes, action):
    """Drive both envs with the same actions; every returned value must agree."""
    for _ in range(episodes):
        seed = int(rng.integers(1 << 30))
        want, got = reference.reset(seed=seed), candidate.reset(seed=seed)
        assert same_value(want[0], got[0]) and want[1] == got[1]
        steps = 0
        while reference.agents:
            assert list(candidate.agents) == list(reference.agents)
            actions = {a: action(rng) for a in reference.agents}
            want = reference.step({a: np.array(v) for a, v in actions.items()})
            got = candidate.step({a: np.array(v) for a, v in actions.items()})
            for w, g in zip(want, got, strict=True):
                assert same_value(dict(w), dict(g)), (steps, w, g)
            steps += 1
        assert candidate.agents == []
    return steps


@pytest.mark.parametrize(
    "action",
    [
        lambda rng: rng.uniform(-1, 1, 4).astype(np.float32),  # what hebbx sends
        lambda rng: rng.uniform(-1.5, 1.5, 4),  # float64, partly out of bounds: clipped
        lambda rng: np.zeros(4, np.float32),  # the walkers collapse
    ],
    ids=["float32", "float64-out-of-bounds", "zeros"],
)
def test_steps_like_parallel_env(action):
    rng = np.random.default_rng(11)
    step_both(make_pettingzoo_env("multiwalker"), make_env("multiwalker"), rng, 4, action)


@pytest.mark.parametrize(
    "overrides",
    [
        {"n_walkers": 2},
        {"n_walkers": 5},
        {"shared_reward": False},
        {"position_noise": 3e-3, "angle_noise": 2e-2},  # distinct: swapping them shows
        {"forward_reward": 2.0, "fall_reward": -3.0, "terminate_reward": -50.0},
    ],
    ids=["2-walkers", "5-walkers", "unshared", "distinct-noises", "other-rewards"],
)
def test_steps_like_parallel_env_under_other_settings(overrides):
    """Every setting supports() accepts is stepped alike, not only the defaults."""
    assert direct.supports("multiwalker", overrides)
    rng = np.random.default_rng(12)
    step_both(
        make_pettingzoo_env("multiwalker", **overrides),
        make_env("multiwalker", **overrides),
        rng,
        2,
        lambda r: r.uniform(-1, 1, 4).astype(np.float32),
    )


def test_the_step_limit_is_a_termination_as_in_parallel_env():
    """Small torques keep the walkers up past a 40-step limit; both end the episode there."""
    rng = np.random.default_rng(3)
    ref = make_pettingzoo_env("multiwalker", max_cycles=40)
    cand = make_env("multiwalker", max_cycles=40)
    last = step_both(ref, cand, rng, 3, lambda r: r.uniform(-0.05, 0.05, 4).astype(np.float32))
    assert last == 40


def test_follows_the_pinned_pettingzoo_and_no_other(monkeypatch):
    import tomllib

    import pettingzoo

    pyproject = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    pins = [d for d in pyproject["project"]["optional-dependencies"]["marl"] if "pettingzoo" in d]
    assert pins == [f"pettingzoo=={direct.PETTINGZOO_VERSION}"]
    assert direct.supports("multiwalker", {})
    monkeypatch.setattr(pettingzoo, "__version__", "1.26.0")
    assert not direct.supports("multiwalker", {})
    assert not isinstance(make_env("multiwalker"), direct.DirectMultiwalker)


def test_a_dropped_package_ends_the_episode_as_in_parallel_env():
    """Walkers that stay up but drop the package: the contact listener's other ending.

    Each episode's walkers push with their own constant bias plus noise; in a few of these
    episodes the package touches the ground while no hull has (PettingZoo's own state says
    which), the case random actions never reach."""
    reference, candidate = make_pettingzoo_env("multiwalker"), make_env("multiwalker")
    raw = reference.unwrapped.env
    dropped = 0
    for seed in range(60):
        rng = np.random.default_rng(seed)
        bias, amplitude = rng.uniform(-1, 1, (3, 4)), rng.uniform(0, 1)
        want, got = reference.reset(seed=seed), candidate.reset(seed=seed)
        assert same_value(want[0], got[0])
        while reference.agents:
            actions = {
                a: np.clip(bias[i] + amplitude * rng.uniform(-1, 1, 4), -1, 1).astype(np.float32)
                for i, a in enumerate(reference.agents)
            }
            want = reference.step({a: v.copy() for a, v in actions.items()})
            got = candidate.step({a: v.copy() for a, v in actions.items()})
            for w, g in zip(want, got, strict=True):
                assert same_value(dict(w), dict(g)), (seed, w, g)
        assert candidate.agents == []
        dropped += bool(raw.game_over and not raw.fallen_walkers.any())
        if dropped == 2:
            break
    assert dropped == 2


def test_stands_in_only_where_it_is_exact():
    assert isinstance(make_env("multiwalker"), direct.DirectMultiwalker)
    assert not isinstance(
        make_env("multiwalker", terminate_on_fall=False), direct.DirectMultiwalker
    )
    assert not isinstance(make_env("waterworld"), direct.DirectMultiwalker)
    with pytest.raises(ValueError, match="cannot stand in"):
        direct.DirectMultiwalker(terminate_on_fall=False)
    env = make_env("multiwalker")
    with pytest.raises(RuntimeError, match="reset first"):
        env.step({})


def test_training_is_the_same_with_either_env(monkeypatch):
    """MADDPG on multiwalker (tiny networks, many updates), once through each env."""
    from hebbx.marl.config import MARLConfig
    from hebbx.marl.train import train

    cfg = MARLConfig(
        algorithm="maddpg", actor_hidden=(8,), critic_hidden=(8,), batch_size=8, learn_step=4
    )
    runs = []
    for use_direct in (True, False):
        if not use_direct:
            monkeypatch.setattr(direct, "supports", lambda name, kwargs: False)
        runs.append(train("multiwalker", cfg, np.random.SeedSequence(4), 300, 100, 2))
    assert runs[0]["n_updates"][-1] > 50
    for column in runs[0]:
        if column != "wall_time":
            assert np.array_equal(runs[0][column], runs[1][column], equal_nan=True), column


def test_an_evolved_job_is_the_same_with_either_env(tmp_path, monkeypatch):
    """The ci profile's multiwalker Hebbian job, once through each env: the same tables."""
    method = "hebbian"
    from hebbx.runner import RunOptions, run_plan
    from hebbx.spec import build_plan, load_spec
    from hebbx.store import Store

    plan = build_plan(
        load_spec(Path(__file__).resolve().parents[2] / "experiments/marl.toml"), "ci"
    )
    picked = tuple(
        j
        for j in plan.jobs
        if j.labels["env"] == "multiwalker"
        and j.labels["method"] == method
        and j.labels["run"] == "0"
    )
    assert len(picked) == 1
    tables = []
    for use_direct in (True, False):
        if not use_direct:
            monkeypatch.setattr(direct, "supports", lambda name, kwargs: False)
        store = Store(tmp_path / f"direct-{use_direct}")
        summary = run_plan(dataclasses.replace(plan, jobs=picked), store, RunOptions(workers=0))
        assert summary.completed == 1 and summary.ok
        tables.append({t: store.read_table("marl", "ci", t) for t in ("curve", "final")})
    for name, table in tables[0].items():
        other = tables[1][name]
        assert table.num_rows > 0
        assert table.column_names == other.column_names
        for column in table.column_names:
            if column != "wall_s":  # the only column that may differ: seconds taken
                want, got = table.column(column).to_pylist(), other.column(column).to_pylist()
                assert all(same_or_both_nan(w, g) for w, g in zip(want, got, strict=True)), column


# --- waterworld -------------------------------------------------------------------------
# waterworld's stepping is not always repeatable across env instances (pymunk's contact order,
# hebbx.marl.envs), so the driver is checked in two parts that are: push against PettingZoo's
# step on the same states, and the driver's bookkeeping against parallel_env's with the
# environment's answers recorded from PettingZoo's run and replayed to the driver.

WATERWORLD_SETTINGS = [
    {},
    {"n_coop": 2, "pursuer_max_accel": 0.01, "evader_speed": 0.01, "poison_speed": 0.01},
    {"local_ratio": 0.3, "thrust_penalty": -2.5, "n_pursuers": 3},
]


def waterworld_actions(rng, kind):
    if kind == "float32":  # what hebbx sends
        return rng.uniform(-1, 1, 2).astype(np.float32)
    if kind == "float64-out-of-bounds":  # clipped by the wrapper, stays float64
        return rng.uniform(-1.5, 1.5, 2)
    if kind == "corners":  # the thrust cap: |a| = sqrt(2) before scaling
        return rng.choice(np.array([-1.0, 1.0], np.float32), 2)
    return np.zeros(2, np.float32)


ACTION_KINDS = ["float32", "float64-out-of-bounds", "corners", "zeros"]


@pytest.mark.parametrize("overrides", WATERWORLD_SETTINGS, ids=["code", "documented", "other"])
def test_push_is_pettingzoos_step_of_a_pursuer_before_the_last(overrides):
    from pettingzoo.sisl.waterworld.waterworld_base import WaterworldBase

    from hebbx.marl import waterworld_step

    reference, candidate = WaterworldBase(**overrides), WaterworldBase(**overrides)
    for env in (reference, candidate):
        env._seed(5)
        env.reset()
    rng = np.random.default_rng(8)
    n, speed = reference.n_pursuers, reference.pursuer_speed
    capped = 0
    for trial in range(400):
        i = trial % n
        velocity = tuple(float(v) for v in rng.uniform(-1.5 * speed, 1.5 * speed, 2))
        for env in (reference, candidate):
            env.pursuers[i].body.velocity = velocity
        action = waterworld_actions(rng, ACTION_KINDS[trial % 4])
        scaled = np.asarray(action, np.float64) * reference.pursuer_max_accel
        capped += bool(np.hypot(*scaled) > reference.pursuer_max_accel * (1 + 1e-6))
        reference.step(action.copy(), i, False)
        others, own = waterworld_step.push(candidate, i, action.copy())
        want_v, got_v = reference.pursuers[i].body.velocity, candidate.pursuers[i].body.velocity
        assert np.array(want_v).tobytes() == np.array(got_v).tobytes(), (trial, want_v, got_v)
        expected = np.full(n, others)
        expected[i] = own
        assert reference.control_rewards.tobytes() == expected.tobytes(), trial
    assert capped > 50


class Replay:
    """WaterworldBase's answers to a driver, as PettingZoo's own run recorded them."""

    def __init__(self, raw):
        self.calls: list[dict] = []
        step = raw.step

        def recording(action, agent_id, is_last):
            sent = np.array(action, copy=True)
            out = step(action, agent_id, is_last)
            self.calls.append(
                {
                    "action": sent,
                    "agent_id": agent_id,
                    "is_last": is_last,
                    "control_rewards": raw.control_rewards.copy(),
                    "last_rewards": np.array(raw.last_rewards, copy=True),
                    "frames": raw.frames,
                    "last_obs": [o.copy() for o in raw.last_obs],
                }
            )
            return out

        raw.step = recording

    def next_call(self, action, agent_id, is_last):
        call = self.calls.pop(0)
        assert type(action) is np.ndarray and action.dtype == call["action"].dtype
        assert action.tobytes() == call["action"].tobytes()
        assert (agent_id, is_last) == (call["agent_id"], call["is_last"])
        return call

    def install(self, driver):
        env = driver.env

        def push(env_, agent_id, action):
            assert env_ is env
            control = self.next_call(action, agent_id, False)["control_rewards"]
            others = [c for j, c in enumerate(control) if j != agent_id]
            assert len(set(others)) <= 1  # one share for every other agent
            return (others[0] if others else None), control[agent_id]

        def step(action, agent_id, is_last):
            call = self.next_call(action, agent_id, is_last)
            env.control_rewards, env.last_rewards = call["control_rewards"], call["last_rewards"]
            env.frames, env.last_obs = call["frames"], call["last_obs"]
            return env.observe(agent_id)

        env.step = step
        driver._internals = type("Replayed", (), {"push": staticmethod(push)})


@pytest.mark.parametrize("kind", ACTION_KINDS)
@pytest.mark.parametrize("overrides", WATERWORLD_SETTINGS, ids=["code", "documented", "other"])
def test_waterworld_driver_returns_what_parallel_env_returns(overrides, kind):
    overrides = {**overrides, "max_cycles": 25}  # episodes end by truncation within the test
    reference, candidate = (
        make_pettingzoo_env("waterworld", **overrides),
        make_env("waterworld", **overrides),
    )
    assert isinstance(candidate, direct.DirectWaterworld)
    replay = Replay(reference.unwrapped.env)
    rng = np.random.default_rng(21)
    for _ in range(3):
        seed = int(rng.integers(1 << 30))
        want, got = reference.reset(seed=seed), candidate.reset(seed=seed)
        assert same_value(want[0], got[0]) and want[1] == got[1]
        replay.install(candidate)
        steps = 0
        while reference.agents:
            assert list(candidate.agents) == list(reference.agents)
            actions = {a: waterworld_actions(rng, kind) for a in reference.agents}
            want = reference.step({a: v.copy() for a, v in actions.items()})
            got = candidate.step({a: v.copy() for a, v in actions.items()})
            for w, g in zip(want, got, strict=True):
                assert same_value(dict(w), dict(g)), (steps, w, g)
            assert replay.calls == []
            steps += 1
        assert steps == 25 and candidate.agents == []
        del candidate.env.step  # the real step again for the next reset's episode
        with pytest.raises(RuntimeError, match="reset first"):
            candidate.step({})
