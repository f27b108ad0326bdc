"""hebbx.marl.waterworld_obs against PettingZoo's own observe_list, on the same states.

waterworld's stepping is not always bit for bit repeatable (pymunk's contact order,
hebbx.marl.envs), so the two are compared state by state: after each step of one env, both
compute the observations of the state it is in."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from hebbx.marl import direct, waterworld_obs  # noqa: E402
from hebbx.marl.envs import make_env, make_pettingzoo_env  # noqa: E402


def observe_both(overrides, episodes, steps, seed=0):
    env = make_pettingzoo_env("waterworld", **overrides)
    raw = env.unwrapped.env
    rng = np.random.default_rng(seed)
    compared = sensed = 0
    for episode in range(episodes):
        env.reset(seed=episode)
        for _ in range(steps):
            if not env.agents:
                break
            # strong thrusts for half the episodes: pursuers reach walls and each other
            scale = 1.0 if episode % 2 else 0.3
            env.step({a: scale * rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
            want, got = raw.observe_list(), waterworld_obs.observe_list(raw)
            assert len(want) == len(got)
            for w, g in zip(want, got, strict=True):
                assert w.dtype == g.dtype and w.shape == g.shape
                assert w.tobytes() == g.tobytes(), np.flatnonzero(w != g)
                sensed += int(np.count_nonzero(w[:-2] != 1.0))
            compared += 1
    env.close()
    return compared, sensed


@pytest.mark.parametrize(
    "overrides",
    [{}, {"speed_features": False}, {"n_pursuers": 1}, {"n_evaders": 1, "n_poisons": 2}],
    ids=["paper", "no-speed-features", "one-pursuer", "few-objects"],
)
def test_observations_are_pettingzoos_bit_for_bit(overrides):
    compared, sensed = observe_both(overrides, episodes=2, steps=120)
    assert compared == 240
    assert sensed > 1000  # objects and walls were seen, not only empty sensors


def base_env(env):
    """The WaterworldBase under hebbx's driver or PettingZoo's parallel_env."""
    return env.env if isinstance(env, direct.DirectWaterworld) else env.unwrapped.env


def test_make_env_uses_it_and_pettingzoos_env_does_not():
    ours, theirs = make_env("waterworld"), make_pettingzoo_env("waterworld")
    ours.reset(seed=3)
    theirs.reset(seed=3)
    assert base_env(ours).observe_list.__module__ == waterworld_obs.__name__
    assert theirs.unwrapped.env.observe_list.__func__.__module__.startswith("pettingzoo")
    # the first observations come from the same seeded reset: equal
    actions = {a: np.zeros(2, np.float32) for a in ours.agents}
    got, want = ours.step(actions)[0], theirs.step(actions)[0]
    assert all(got[a].tobytes() == want[a].tobytes() for a in want)


def test_falls_back_to_pettingzoos_where_it_cannot_stand_in():
    """No poisons: PettingZoo's observe_list fails (nothing to concatenate); hebbx's env must
    run PettingZoo's code there and fail alike, not make up readings."""
    for make in (make_pettingzoo_env, make_env):
        env = make("waterworld", n_poisons=0)
        with pytest.raises(ValueError, match="need at least one array"):
            env.reset(seed=1)
        assert not waterworld_obs.supports(base_env(env))
