"""MARL null levels (issue 33): each null plays what its name says, on the episodes a run
with its seed evaluates on, checked against PettingZoo's own env and explicit draws."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from hebbx.marl.envs import draw_reset_seed, env_spec, make_pettingzoo_env, run_episode  # noqa: E402
from hebbx.marl.evolved import Acting, controller_for, play_episode  # noqa: E402
from hebbx.tasks import JobContext  # noqa: E402
from hebbx.tasks.marl_task import marl_task, validate_config  # noqa: E402

STEPS, EPISODES = 25, 3


def null_final(method: str, seed: int, **evolved) -> dict:
    config = {
        "env": "multiwalker",
        "method": method,
        "eval_episodes": EPISODES,
        "episode_steps": STEPS,
        **({"evolved": evolved} if evolved else {}),
    }
    tables = marl_task(validate_config(config), np.random.SeedSequence(seed), JobContext())
    curve, final = tables["curve"].to_pylist(), tables["final"].to_pylist()
    assert len(curve) == 1 and curve[0]["eval_at"] == 0 and len(final) == 1
    return final[0]


def episode_seed(seed: int, e: int) -> np.random.SeedSequence:
    return np.random.SeedSequence(seed, spawn_key=(3, e))  # a run's evaluation episodes


def test_doing_nothing_and_random_actions_on_pettingzoo_s_own_env():
    env = make_pettingzoo_env("multiwalker")
    spec = env_spec(env)
    zeros = np.zeros((spec.n_agents, spec.act_dim))
    nothing, random = [], []
    for e in range(EPISODES):
        rng = np.random.default_rng(episode_seed(4, e))
        reset = draw_reset_seed(rng)
        nothing.append(run_episode(env, lambda _o: zeros, reset, STEPS)[0])
        rng = np.random.default_rng(episode_seed(4, e))
        reset = draw_reset_seed(rng)
        act = lambda _o, g=rng, s=zeros.shape: g.uniform(-1.0, 1.0, s)  # noqa: E731
        random.append(run_episode(env, act, reset, STEPS)[0])
    env.close()
    assert null_final("nothing", 4)["episode_return"] == pytest.approx(np.mean(nothing), abs=0)
    got = null_final("random_actions", 4)["episode_return"]
    assert got == pytest.approx(np.mean(random), abs=0)
    assert got != pytest.approx(np.mean(nothing))


@pytest.mark.parametrize(
    ("method", "kind"), [("random_static", "baseline"), ("x0_hebbian", "hebbian")]
)
def test_a_network_null_plays_the_genome_a_run_with_its_seed_starts_from(method, kind):
    final = null_final(method, 6)
    env = make_pettingzoo_env("multiwalker")
    controller = controller_for(kind, env_spec(env))
    start = np.random.default_rng(np.random.SeedSequence(6, spawn_key=(2,)))
    genome = start.uniform(-1.0, 1.0, controller.genome_size)  # CMA-ES's x0 of that run
    assert final["genome"] == genome.tolist() and final["n_params"] == controller.genome_size
    returns = [
        play_episode(env, controller, genome, episode_seed(6, e), STEPS)[0] for e in range(EPISODES)
    ]
    env.close()
    assert final["episode_return"] == pytest.approx(np.mean(returns), abs=0)


def test_random_redrawn_never_lets_a_genome_act():
    final = null_final("random_redrawn", 8, weight_init="normal_0.01")
    env = make_pettingzoo_env("multiwalker")
    controller = controller_for("baseline", env_spec(env), weight_init="normal_0.01")
    other = np.full(controller.genome_size, 3.0)  # any genome: the weights are redrawn
    acting = Acting(redraw_weights=True)
    returns = [
        play_episode(env, controller, other, episode_seed(8, e), STEPS, acting)[0]
        for e in range(EPISODES)
    ]
    env.close()
    assert final["episode_return"] == pytest.approx(np.mean(returns), abs=0)


def test_a_null_s_config_holds_only_what_acts():
    plain = validate_config({"env": "waterworld", "method": "nothing", "budget_steps": 99})
    assert "budget_steps" not in plain and "evolved" not in plain
    net = validate_config(
        {"env": "multiwalker", "method": "random_static", "evolved": {"population": 7}}
    )
    assert set(net["evolved"]) == {"hidden", "x0_low", "x0_high", "weight_init"}
    with pytest.raises(ValueError, match="method"):
        validate_config({"env": "multiwalker", "method": "random"})
