"""Every spec in experiments/ parses and plans, in the paper, ci and quick profiles, with the
paper's design (job counts from the paper's text, not from the specs)."""

from pathlib import Path

import pytest
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.spec import build_plan, load_spec

EXPERIMENTS = Path(__file__).parents[1] / "experiments"
SPECS = sorted(EXPERIMENTS.glob("*.toml"))

# (jobs in the paper profile): methods x conditions (x runs) as the paper describes them
PAPER_JOBS = {
    # Hebbian, Baseline, Baseline-A (the text's 180-weight networks and the authors' code's
    # reservoir networks), Recurrent x 10 runs
    "evolution": 6 * 10,
    "evolution_single": 10,  # Hebbian-1 x 10 runs
    "architecture": (3 * 3 - 1) * 10,  # depth 1/2/3 x width 3/9/36 without 3 x 36, 10 runs
    # 7 methods (the paper's 5 and the two reservoir ones) x swarm sizes 10, 20, 50, 100 x
    # sighted and blind
    "scalability": 7 * 4 * 2,
    "flexibility": 7 * 4,  # 7 methods x linear, bi-modal, Rosenbrock, circular
    "ratios": 5 * 5,  # ratios 4:0..0:4 x r_dist 0..1
    "ratios_reservoir": 5 * 5,  # the same for the reservoir pair
    "dynamics": 2,  # static, dynamic
    "reality_gap": 7,
    "marl": 2 * 4 * 30,  # 2 envs x 4 methods x 30 runs
    # issue 32 (not the paper's): the Baseline's candidate failures, 9 variants x 3 runs
    "baseline-variants": 9 * 3,
    # issue 10's study (not the paper's): 9 readings x 3 runs; each run's best retested at
    # 10 / 20 / 50 / 100 robots, sighted and blind
    "reproduction": 9 * 3,
    "reproduction_retest": 9 * 3 * 4 * 2,
    # its confirmation: text, quant, code without quantisation x 6 runs, retested the same way
    "reproduction_confirm": 3 * 6,
    "reproduction_confirm_retest": 3 * 6 * 4 * 2,
    # the leave-one-out: 4 arms x 4 runs; retested with the confirmation's 6 codenq runs
    "reproduction_loo": 4 * 4,
    "reproduction_loo_retest": (4 * 4 + 6) * 4 * 2,
    # every Hebbian and Baseline run of evolution.toml retested as the study retests
    "evolution_runs": 2 * 10 * 4 * 2,
    # issue 19: the Scalability retest and every evolution run under 3 grown start rules
    "scalability_start": 3 * 7 * 4 * 2,
    "evolution_runs_start": 3 * 2 * 10 * 4 * 2,
    # issue 33 (not the paper's): null controllers in the paper's cells, 7 methods x
    # still / random genome / generation 0's mean / light-blind
    "nulls_scalability": 7 * 4 * 4,  # x 10, 20, 50, 100 robots
    "nulls_flexibility": 7 * 4 * 4,  # x 4 maps
    "nulls_reality_gap": 7 * 4,
    "nulls_architecture": 8 * 2,  # 8 architectures x random genome / generation 0's mean
    "architecture_retest": 8,  # the best of each architecture, 60 trials at 20 robots
    "nulls_marl": 2 * 5 * 30,  # 2 envs x 5 null methods x 30 runs
    "nulls_ratios": 5 * 5 * 4,  # ratio table: 5 ratios x 5 starts x the 4 nulls
    # the best Recurrent at 10-100 robots x 5 feedback modes
    "recurrent_probes": 4 * 5,
}


def test_every_paper_experiment_has_a_spec():
    assert {load_spec(p).name for p in SPECS} == set(PAPER_JOBS)


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
@pytest.mark.parametrize("profile", ["paper", "ci"])
def test_spec_plans_with_the_papers_design(path, profile):
    spec = load_spec(path)
    plan = build_plan(spec, profile, strict=False)
    if profile == "paper":
        assert len(plan.jobs) == PAPER_JOBS[spec.name]
    else:
        assert 0 < len(plan.jobs) <= PAPER_JOBS[spec.name]
    for job in plan.jobs:
        if job.id:  # jobs with references resolve only against a store
            assert job.config


# The fields that set a job's cost and its statistics (the paper's budget), by kind.
BUDGET = {
    "evolve": ("world", "swarm_size", "repeats", "population", "generations", "sigma0"),
    "retest": ("world", "swarm_size", "repetitions"),
}


MARL_SPECS = ("marl", "baseline-variants", "nulls_marl")


@pytest.mark.parametrize(
    "path", [p for p in SPECS if p.stem not in MARL_SPECS], ids=lambda p: p.stem
)
def test_quick_profile_keeps_the_paper_budget(path):
    """Swarm specs: quick = the paper's settings with fewer evolution runs. Every job is
    checked, with an id or not (a retest's jobs get theirs only against a store): its budget
    fields are there and are the paper's, and so is the rest of its config."""
    spec = load_spec(path)
    paper = build_plan(spec, "paper", strict=False).jobs
    quick = build_plan(spec, "quick", strict=False).jobs
    assert 0 < len(quick) <= len(paper)
    by_point = {j.point: j.config for j in paper}
    for job in quick:
        expected = by_point[job.point]  # a quick job is one of the paper's points
        for key in BUDGET[spec.kind]:
            assert job.config[key] == expected[key], (job.point, key)
        assert job.config == expected, job.point


PAPER_CODE_SPECS = [p for p in SPECS if "paper-code" in load_spec(p).profile_names]


def test_every_paper_swarm_experiment_has_the_authors_reading():
    names = {load_spec(p).name for p in PAPER_CODE_SPECS}
    swarm = {n for n in PAPER_JOBS if n not in MARL_SPECS and not n.startswith("reproduction")}
    assert names == swarm


@pytest.mark.parametrize("path", PAPER_CODE_SPECS, ids=lambda p: p.stem)
def test_paper_code_profile_is_the_paper_under_the_authors_reading(path):
    """paper-code: the same jobs as paper, each with the world preset authors-code, and the
    evolved controllers with the controller preset authors-code; nothing else differs."""
    spec = load_spec(path)
    paper = {j.point: j.config for j in build_plan(spec, "paper", strict=False).jobs}
    code = {j.point: j.config for j in build_plan(spec, "paper-code", strict=False).jobs}
    assert code.keys() == paper.keys()
    for point, config in code.items():
        expected = {**paper[point], "world": {**paper[point]["world"], "preset": "authors-code"}}
        if spec.kind == "evolve":
            controller = paper[point]["controller"]
            expected["controller"] = {**controller, "preset": "authors-code"}
        assert config == expected, point


@pytest.mark.parametrize("profile", ["ci", "quick", "paper"])
def test_plan_command_on_the_whole_folder(tmp_path, profile):
    res = CliRunner().invoke(
        app, ["plan", str(EXPERIMENTS), "--profile", profile, "--results", str(tmp_path)]
    )
    assert res.exit_code == 0, res.output
    for name in PAPER_JOBS:
        assert name in res.output


def test_a_new_experiment_is_estimated_from_its_kinds_jobs_in_other_experiments(tmp_path):
    """`hebbx plan` before a long batch: with nothing of the experiment stored yet, the time
    comes from the stored jobs of the same kind elsewhere in the store (wall / cost, summed)."""
    from hebbx.pipeline.experiments import plan_status
    from hebbx.runner import RunOptions, run_plan
    from hebbx.store import Store
    from tests.test_compaction import NORMALS

    first = tmp_path / "normals.toml"
    first.write_text(NORMALS)
    store = Store(tmp_path / "results")
    assert run_plan(build_plan(load_spec(first)), store, RunOptions(workers=0)).ok
    second = tmp_path / "others.toml"
    second.write_text(NORMALS.replace('name = "normals"', 'name = "others"'))
    status = plan_status(load_spec(second), "default", Store(store.root))
    rows = Store(store.root).metadata("normals", "default").to_pylist()
    # the normal task declares no cost: a job is one unit
    assert status.seconds_per_cost == pytest.approx(sum(r["wall_s"] for r in rows) / len(rows))
    assert status.rate_from == "stored normal jobs of other experiments"
    own = plan_status(load_spec(first), "default", Store(store.root))
    assert own.rate_from == "stored jobs"


def test_plan_profiles_lists_every_profile_of_every_spec_with_its_job_count(tmp_path):
    res = CliRunner().invoke(
        app, ["plan", str(EXPERIMENTS), "--profiles", "--results", str(tmp_path)]
    )
    assert res.exit_code == 0, res.output
    lines = {ln.split(" ", 1)[0]: ln for ln in res.output.splitlines()}
    for path in SPECS:
        spec = load_spec(path)
        line = lines[spec.name]
        for profile in spec.profile_names:
            jobs = len(build_plan(spec, profile, strict=False).jobs)
            assert f"{profile} ({jobs} jobs)" in line, (spec.name, profile)
    assert not any(tmp_path.iterdir())  # nothing written


def test_plan_over_several_specs_prints_their_total(tmp_path):
    from hebbx.pipeline.experiments import load_specs, plan_status
    from hebbx.store import Store

    paths = [EXPERIMENTS / "marl.toml", EXPERIMENTS / "evolution.toml"]
    res = CliRunner().invoke(
        app, ["plan", *map(str, paths), "--profile", "ci", "--results", str(tmp_path)]
    )
    assert res.exit_code == 0, res.output
    statuses = [plan_status(s, "ci", Store(tmp_path)) for s in load_specs(paths, "ci", False)]
    jobs = sum(len(s.jobs) for s in statuses)
    last = res.output.strip().splitlines()[-1]
    assert last.startswith(f"all {len(statuses)} specs [ci]: {jobs} jobs, {jobs} not stored")
