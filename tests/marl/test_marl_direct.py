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
    from hebbx.marl.common import MARLConfig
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
