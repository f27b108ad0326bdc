"""Task "marl": every method end to end in a tiny budget, the documented tables, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
pytest.importorskip("torch")

from hebbx.core.seeding import child  # noqa: E402
from hebbx.marl.envs import env_spec, make_env  # noqa: E402
from hebbx.marl.evolved import controller_for, play_episode  # noqa: E402
from hebbx.tasks import JobContext  # noqa: E402
from hebbx.tasks.marl_task import marl_task, validate_config  # noqa: E402

CURVE_COLUMNS = [
    "method",
    "env",
    "eval_at",
    "step",
    "episode_return",
    "train_return",
    "train_best",
    "generation",
    "n_updates",
    "wall_s",
]
BUDGET, EVERY, CAP, POP = 300, 100, 20, 4


def tiny(method: str, env: str = "multiwalker", **over) -> dict:
    config = {
        "env": env,
        "method": method,
        "budget_steps": BUDGET,
        "eval_every_steps": EVERY,
        "eval_episodes": 2,
        "episode_steps": CAP,
    }
    if method in ("hebbian", "baseline"):
        config["evolved"] = {"population": POP}
    else:
        config[method] = {
            "batch_size": 8,
            "learn_step": 10,
            "actor_hidden": [16],
            "critic_hidden": [16],
            "checkpoint_every_steps": 40,
        }
    config.update(over)
    return config


def without_wall(table) -> list[dict]:
    """Rows for comparison: wall-clock time dropped, NaN made comparable."""

    def same(v):
        return "nan" if isinstance(v, float) and np.isnan(v) else v

    return [{k: same(v) for k, v in row.items() if k != "wall_s"} for row in table.to_pylist()]


@pytest.mark.parametrize("method", ["hebbian", "baseline", "maddpg", "matd3"])
def test_each_method_end_to_end(method, tmp_path):
    seed = np.random.SeedSequence(12)
    out = marl_task(tiny(method), seed, JobContext(checkpoint_dir=tmp_path))
    curve, final = out["curve"], out["final"]
    assert curve.column_names == CURVE_COLUMNS
    rows = curve.to_pylist()
    assert {r["method"] for r in rows} == {method} and {r["env"] for r in rows} == {"multiwalker"}
    assert all(np.isfinite(r["episode_return"]) for r in rows)
    last = final.to_pylist()[0]
    assert {k: last[k] for k in CURVE_COLUMNS} == rows[-1]
    assert (last["env_version"], last["pettingzoo_version"], last["n_agents"]) == (
        "multiwalker_v9",
        "1.25.0",
        3,
    )
    meta = json.loads(curve.schema.metadata[b"hebbx.marl"])
    assert meta["env"]["env_version"] == "multiwalker_v9" and meta["method"] == method

    if method in ("maddpg", "matd3"):
        assert [r["eval_at"] for r in rows] == [0, 100, 200, 300]
        assert [r["step"] for r in rows] == [0, 100, 200, 300]  # stops exactly at the budget
        assert "generations" not in out
        return

    # evolved: one row per grid point, from the first generation at or past it
    gens = out["generations"].to_pylist()
    steps = [g["step"] for g in gens]
    increments = np.diff([0, *steps])
    assert np.all((POP <= increments) & (increments <= POP * CAP))  # POP episodes of <= CAP
    assert steps[-1] >= BUDGET > steps[-2]  # CMA-ES stops at the first generation past it
    assert [r["eval_at"] for r in rows] == [100, 200, 300]
    for r in rows:
        g = r["generation"]
        assert r["step"] == steps[g] >= r["eval_at"] and (g == 0 or steps[g - 1] < r["eval_at"])
        assert r["train_best"] == gens[g]["best"] and r["train_return"] == gens[g]["mean"]
    assert last["optimizer"].startswith("sep-CMA-ES")
    assert last["best_fitness"] == max(g["best"] for g in gens)

    # the final return: the evaluated genome on the run's fixed evaluation episodes
    env = make_env("multiwalker")
    try:
        controller = controller_for(method, env_spec(env))
        genome = np.asarray(last["genome"])
        expected = np.mean(
            [play_episode(env, controller, genome, child(seed, 3, e), CAP)[0] for e in range(2)]
        )
    finally:
        env.close()
    assert last["episode_return"] == pytest.approx(expected, rel=1e-12)


class Interrupted(Exception):
    pass


def interrupt_after(n: int):
    seen = []

    def report(message: dict) -> None:
        seen.append(message)
        if len(seen) == n:
            raise Interrupted

    return report


@pytest.mark.parametrize("method,interrupt", [("hebbian", 2), ("matd3", 2)])
def test_resumed_run_equals_uninterrupted(method, interrupt, tmp_path):
    """Killed after a few generations / evaluations, then resumed from its checkpoints.

    On multiwalker: waterworld's episodes are not always bit-reproducible (hebbx.marl.envs).
    """
    config, seed = tiny(method), np.random.SeedSequence(4)
    whole = marl_task(config, seed, JobContext(checkpoint_dir=tmp_path / "whole"))
    resumed_dir = tmp_path / "resumed"
    with pytest.raises(Interrupted):
        marl_task(config, seed, JobContext(resumed_dir, interrupt_after(interrupt)))
    assert any(resumed_dir.iterdir())
    seen: list[dict] = []
    resumed = marl_task(config, seed, JobContext(resumed_dir, seen.append))
    assert seen and seen[0]["step"] > 0  # continued, not restarted
    for name, table in whole.items():
        assert without_wall(resumed[name]) == without_wall(table), name


def test_config_canonical_form():
    canon = validate_config(
        {
            "env": "waterworld",
            "method": "baseline",
            "evolved": {"population": 8, "sigma0": 1},
            "maddpg": {"lr_actor": 0.5},
        }
    )
    assert "maddpg" not in canon and "matd3" not in canon
    assert canon["evolved"]["population"] == 8 and canon["evolved"]["sigma0"] == 1.0
    assert "mu" not in canon["evolved"]  # Hebbian-only settings leave a Baseline job alone
    assert canon["episode_steps"] is None and canon["budget_steps"] == 5_400_000
    rl = validate_config({"env": "multiwalker", "method": "matd3"})
    assert rl["matd3"]["policy_freq"] == 2 and "evolved" not in rl
    for bad, key in [
        ({"env": "pong", "method": "hebbian"}, "env"),
        ({"env": "multiwalker", "method": "ppo"}, "method"),
        ({"env": "multiwalker", "method": "hebbian", "budget_steps": 0}, "budget_steps"),
        ({"env": "multiwalker", "method": "hebbian", "evolved": {"popsize": 3}}, "evolved.popsize"),
        ({"env": "multiwalker", "method": "maddpg", "maddpg": {"tau": 2.0}}, "maddpg.tau"),
        ({"env": "multiwalker", "method": "maddpg", "maddpg": {"gamma": "x"}}, "maddpg.gamma"),
    ]:
        with pytest.raises(ValueError, match=f"^{key}: "):
            validate_config(bad)
