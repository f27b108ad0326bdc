"""experiments/marl.toml: the paper's matrix, canonical job configs, the ci profile into a store."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

pytest.importorskip("pettingzoo")
pytest.importorskip("torch")

from hebbx.runner import RunOptions, run_plan  # noqa: E402
from hebbx.spec import build_plan, load_spec  # noqa: E402
from hebbx.store import Store  # noqa: E402

SPEC = Path(__file__).resolve().parents[2] / "experiments" / "marl.toml"


@pytest.fixture(scope="module")
def spec():
    return load_spec(SPEC)


def test_the_papers_matrix(spec):
    plan = build_plan(spec, "default")
    assert len(plan.jobs) == 2 * 4 * 30
    points = {(j.labels["env"], j.labels["method"]) for j in plan.jobs}
    assert points == {
        (e, m)
        for e in ("multiwalker", "waterworld")
        for m in ("hebbian", "baseline", "maddpg", "matd3")
    }
    for job in plan.jobs:
        c = job.config
        assert c["budget_steps"] == 5_400_000 and c["episode_steps"] is None
        method = c["method"]
        # only the method's own settings stay in its config (and so in its job id)
        own = "evolved" if method in ("hebbian", "baseline") else method
        assert {"evolved", "maddpg", "matd3"} & set(c) == {own}
        if own == "evolved":
            assert (c["evolved"]["population"], c["evolved"]["sigma0"]) == (30, 1.0)
        else:
            assert c[own]["actor_hidden"] == [400, 300] and c[own]["learn_step"] == 100
    assert len({j.id for j in plan.jobs}) == len(plan.jobs)


def test_ci_profile_is_tiny(spec):
    plan = build_plan(spec, "ci")
    assert len(plan.jobs) == 2 * 4 * 2
    assert all(j.config["budget_steps"] <= 1000 for j in plan.jobs)


def test_ci_jobs_run_into_the_store(spec, tmp_path):
    """One run of every method on multiwalker, through the runner, into a store."""
    plan = build_plan(spec, "ci")
    picked = tuple(
        j for j in plan.jobs if j.labels["env"] == "multiwalker" and j.labels["run"] == "0"
    )
    summary = run_plan(
        dataclasses.replace(plan, jobs=picked), Store(tmp_path), RunOptions(workers=0)
    )
    assert summary.completed == 4 and summary.ok
    final = Store(tmp_path).read_table("marl", "ci", "final")
    assert sorted(final.column("method").to_pylist()) == ["baseline", "hebbian", "maddpg", "matd3"]
    assert set(final.column("step").to_pylist()) >= {400}
    curve = Store(tmp_path).read_table("marl", "ci", "curve")
    assert {"run", "method", "env", "step", "episode_return"} <= set(curve.column_names)


def test_plan_prints_the_paper_budget_in_core_hours_at_the_benchmarked_rates(tmp_path):
    """Before any MARL job is stored, `hebbx plan` prices each job at its env's and method's
    benchmarked seconds per step: 30 runs x 5.4M steps of each (env, method)."""
    from typer.testing import CliRunner

    from hebbx.cli import app
    from hebbx.tasks.marl_task import STEP_SECONDS

    res = CliRunner().invoke(
        app,
        ["plan", str(SPEC), "--profile", "paper", "--results", str(tmp_path)],
        env={"COLUMNS": "200"},
    )
    assert res.exit_code == 0, res.output
    hours = sum(30 * 5_400_000 * s for s in STEP_SECONDS.values()) / 3600
    assert f"{hours:.3g} core-hours" in " ".join(res.output.split())


def test_plan_where_prices_only_the_chosen_jobs(tmp_path):
    """`hebbx plan --where` counts and prices what `hebbx run --where` would run: here the
    first two runs of each of the 4 methods on multiwalker, at the benchmarked seconds per step."""
    from typer.testing import CliRunner

    from hebbx.cli import app
    from hebbx.tasks.marl_task import STEP_SECONDS

    args = ["plan", str(SPEC), "--profile", "paper", "--results", str(tmp_path)]
    res = CliRunner().invoke(
        app, [*args, "--where", "env=multiwalker", "--where", "run=0,1"], env={"COLUMNS": "200"}
    )
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    assert "8 jobs (--where) of 240: 8 pending" in text
    multiwalker = [s for (env, _), s in STEP_SECONDS.items() if env == "multiwalker"]
    hours = sum(2 * 5_400_000 * s for s in multiwalker) / 3600
    assert f"{hours:.3g} core-hours" in text
    bad = CliRunner().invoke(app, [*args, "--where", "env=mars"])
    assert bad.exit_code == 2 and "env: no label 'mars'" in bad.output


def test_a_waterworld_setting_changes_only_waterworld_job_ids(tmp_path):
    from hebbx.marl.envs import WATERWORLD_SETTINGS

    text = SPEC.read_text()
    chosen = 'waterworld_setting = "documented"\n'
    assert text.index(chosen) < text.index("[profiles.")  # the settings' own, first
    code = tmp_path / "marl.toml"
    code.write_text(text.replace(chosen, 'waterworld_setting = "code"\n', 1))
    documented = build_plan(load_spec(SPEC), "paper")
    before = build_plan(load_spec(code), "paper")
    old = {tuple(sorted(j.labels.items())): j for j in before.jobs}
    new = {tuple(sorted(j.labels.items())): j for j in documented.jobs}
    assert old.keys() == new.keys()
    assert {dict(p)["env"] for p in old} == {"multiwalker", "waterworld"}
    for point, job in old.items():
        assert "waterworld_setting" not in new[point].config
        if dict(point)["env"] == "multiwalker":
            assert new[point].id == job.id and new[point].config == job.config
        else:
            assert job.config["env_overrides"] == {}  # "code": the setting before the key
            assert new[point].id != job.id
            assert new[point].config["env_overrides"] == WATERWORLD_SETTINGS["documented"]


def test_the_published_marl_jobs_keep_their_ids():
    published = Store(SPEC.parents[1] / "results" / "published")
    spec = load_spec(SPEC)
    for profile in ("paper", "ww-setting-coop2"):
        stored = set(published.metadata("marl", profile).column("job_id").to_pylist())
        planned = {j.id for j in build_plan(spec, profile).jobs}
        assert stored and stored <= planned, profile
