"""The public API (`import hebbx`) does what a notebook needs, without the CLI: run specs
(references followed, reruns resume), plan, load the stored best, retest it, analyse."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import hebbx

EVOLUTION = """
[experiment]
name = "evo"
kind = "evolve"
seed = 1
[settings]
population = 4
generations = 2
repeats = 1
swarm_size = 3
world = {arena = "circular", trial_s = 2.0}
[matrix]
controller = ["baseline", "hebbian"]
"""

RETEST = """
[experiment]
name = "scal"
kind = "retest"
seed = 2
[settings]
repetitions = 4
world = {arena = "linear", trial_s = 2.0}
[matrix]
controller = ["best:evo/baseline", "best:evo/hebbian"]
swarm_size = [3, 5]

[[analysis]]
name = "scal"
table = "trials"
value = "fitness"
method = "controller"
condition = "swarm_size"
reference = "hebbian"
"""


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    root = tmp_path_factory.mktemp("api")
    (root / "evo.toml").write_text(EVOLUTION)
    (root / "scal.toml").write_text(RETEST)
    store = hebbx.Store(root / "results")
    summaries = hebbx.run(root / "scal.toml", store=store, workers=0)
    return root, store, summaries


def test_run_follows_the_reference_to_the_spec_beside_it_and_runs_it_first(ran):
    _root, _store, summaries = ran
    assert [s.experiment for s in summaries] == ["evo", "scal"]
    assert all(s.ok for s in summaries)


def test_a_second_run_resumes_and_runs_nothing_and_plan_says_everything_is_stored(ran):
    root, store, _ = ran
    again = hebbx.run(str(root / "scal.toml"), store=str(store.root), workers=0)
    assert [(s.completed, s.already) for s in again] == [(0, 2), (0, 4)]
    statuses = hebbx.plan(root / "scal.toml", store=store)
    assert [s.plan.spec.name for s in statuses] == ["evo", "scal"]
    for status in statuses:
        assert {j.status for j in status.jobs} == {"stored"}
        assert status.pending_cost == 0 and status.estimate(2) is None


def test_best_is_the_stored_genome_with_the_highest_best_fitness(ran):
    _root, store, _ = ran
    controller, genome = hebbx.best(store, "best:evo/hebbian")
    assert isinstance(controller, hebbx.faces.api.Controller) and controller.kind == "hebbian"
    manifest = store.read_plan("evo", "default")
    (job,) = [j for j in manifest["jobs"] if j["point"]["controller"] == "hebbian"]
    gens = store.read_table("evo", "default", "generations", job_ids=[job["id"]])
    best = int(np.argmax(gens.column("best").to_numpy()))
    np.testing.assert_array_equal(genome, gens.column("best_genome")[best].as_py())
    with pytest.raises(ValueError, match="no job matches"):
        hebbx.best(store, "best:evo/nonesuch")


def test_retest_gives_the_stored_trials_of_a_retest_job_bit_for_bit(ran):
    root, store, _ = ran
    (status,) = [s for s in hebbx.plan(root / "scal.toml", store=store, follow=False)]
    job = next(
        j.job for j in status.jobs if j.job.labels == {"controller": "hebbian", "swarm_size": "5"}
    )
    controller, genome = hebbx.best(store, "best:evo/hebbian")
    world = hebbx.preset("linear", trial_s=2.0)
    fitness = hebbx.retest(
        controller, genome, world, swarm_size=5, repetitions=4, seed=job.seed_sequence()
    )
    stored = pq.read_table(store.table_path("scal", "default", "trials", job.id))
    np.testing.assert_array_equal(fitness, stored.column("fitness").to_numpy())
    # the same from a controller table and a world table, as a spec writes them
    again = hebbx.retest(
        job.config["controller"],
        genome,
        job.config["world"],
        swarm_size=5,
        repetitions=4,
        seed=job.seed_sequence(),
    )
    np.testing.assert_array_equal(again, fitness)


def test_analyse_gives_the_tables_of_a_stored_experiment(ran, tmp_path):
    _root, store, _ = ran
    (table,) = hebbx.analyse(store, "scal")
    assert table.name == "scal" and table.result.methods == ("baseline", "hebbian")
    markdown = table.to_markdown()
    # no method_labels in the spec: the table of methods' labels (hebbx/core/methods.py)
    assert "| Hebbian" in markdown.replace("**", "") and "| Baseline" in markdown
    assert "trials" in table.details_markdown()
    written = table.write(tmp_path / "tables")
    assert sorted(p.name for p in written) == [
        "scal.details.md",
        "scal.details.tex",
        "scal.md",
        "scal.tex",
    ]
    assert (tmp_path / "tables" / "scal.md").read_text() == markdown


def test_a_bad_spec_raises_a_spec_error_naming_file_and_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(EVOLUTION.replace("population = 4", "population = 1"))
    with pytest.raises(hebbx.SpecError, match=r"bad.toml: settings.population: must be >= 2"):
        hebbx.plan(bad, store=tmp_path / "results")


def test_import_hebbx_is_cheap_and_the_api_never_loads_the_cli():
    code = (
        "import sys, hebbx; assert 'hebbx.faces.api' not in sys.modules; "
        "hebbx.preset('linear'); hebbx.analyse, hebbx.run, hebbx.best; "
        "assert 'hebbx.cli' not in sys.modules, sorted(sys.modules)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parent)


EVOLVE_ARGS = dict(generations=2, population=4, swarm_size=3, repeats=1, trial_s=2.0, seed=5)


def _without_wall_time(path: Path):
    return pq.read_table(path).drop_columns(["wall_s"])


def test_evolve_stores_a_run_and_a_second_call_returns_the_stored_one(tmp_path):
    first = hebbx.evolve("hebbian", store=tmp_path, **EVOLVE_ARGS)
    assert (
        first.path
        == tmp_path
        / "adhoc"
        / "evolve"
        / "hebbian-circular-s5-g2-p4-n3-r1-t2"
        / "generations.parquet"
    )
    assert not first.already and not first.interrupted
    table = pq.read_table(first.path)
    assert table.column("generation").to_pylist() == [0, 1]
    assert first.best == table.column("best_so_far").to_pylist()[-1]
    written = first.path.stat().st_mtime_ns
    # the first call imported the CMA-ES module (hebbx.core.cmaes): the name still calls the API
    again = hebbx.evolve("hebbian", store=hebbx.Store(tmp_path), **EVOLVE_ARGS)
    assert again.already and again.best == first.best
    assert again.path.stat().st_mtime_ns == written  # returned, not rerun


def test_evolve_gives_the_numbers_of_the_cli_for_the_same_arguments(tmp_path):
    from typer.testing import CliRunner

    from hebbx.cli import app

    api = hebbx.evolve(
        {"kind": "mlp", "depth": 1, "width": 3}, store=tmp_path / "api", **EVOLVE_ARGS
    )
    options = [f"--{name.replace('_', '-')}={value}" for name, value in EVOLVE_ARGS.items()]
    cli = tmp_path / "cli"
    args = ["evolve", "--controller", "mlp", "--depth", "1", "--width", "3", *options]
    result = CliRunner().invoke(app, [*args, "--out", str(cli)])
    assert result.exit_code == 0, result.output
    stored = (
        cli / "adhoc" / "evolve" / "mlp-circular-s5-g2-p4-n3-r1-t2-d1-w3" / "generations.parquet"
    )
    assert _without_wall_time(stored).equals(_without_wall_time(api.path))


def test_evolve_with_a_bad_controller_raises_a_spec_error_and_writes_nothing(tmp_path):
    with pytest.raises(hebbx.SpecError, match=r"settings.controller.kind: unknown controller kind"):
        hebbx.evolve("hebian", store=tmp_path / "results", **EVOLVE_ARGS)
    assert not (tmp_path / "results").exists()
