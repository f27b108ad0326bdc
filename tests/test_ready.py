"""`hebbx run --ready` runs the jobs whose references resolve and leaves the rest waiting."""

from pathlib import Path

from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.spec import build_plan, load_spec
from hebbx.store import Store

EVOLUTION = """
[experiment]
name = "evo"
kind = "evolve"
seed = 1
[settings]
controller = "baseline"
population = 4
generations = 1
repeats = 1
swarm_size = 3
world = {arena = "circular", trial_s = 2.0}
[matrix]
run = 2
"""

RETEST = """
[experiment]
name = "each"
kind = "retest"
seed = 2
[settings]
repetitions = 2
swarm_size = 3
world = {arena = "circular", trial_s = 2.0}
[matrix]
controller = ["run:evo/0", "run:evo/1"]
"""


def _evolved_with_run_1_unfinished(spec: Path, results: Path):
    """Run the evolution spec, then make its run 1 "not finished" (its commit, the metadata
    row, removed); its job."""
    res = CliRunner().invoke(app, ["run", str(spec), "--results", str(results), "-j", "0"])
    assert res.exit_code == 0, res.output
    evo = build_plan(load_spec(spec), "default", Store(results))
    run1 = next(j for j in evo.jobs if dict(j.point)["run"] == "1")
    (results / "evo" / "default" / "metadata" / f"{run1.id}.parquet").unlink()
    return run1


def _retest_apart_with_run_1_unfinished(tmp_path: Path) -> tuple[Path, Path]:
    """evo.toml evolved with its run 1 unfinished, and the retest spec in a folder apart
    from it (so running the retest cannot run evo first) -> (retest spec, results)."""
    (tmp_path / "evo.toml").write_text(EVOLUTION)
    (tmp_path / "retests").mkdir()
    retest = tmp_path / "retests" / "each.toml"
    retest.write_text(RETEST)
    results = tmp_path / "results"
    _evolved_with_run_1_unfinished(tmp_path / "evo.toml", results)
    return retest, results


def test_ready_runs_what_resolves_and_a_later_run_finishes(tmp_path: Path):
    runner = CliRunner()
    retest, results = _retest_apart_with_run_1_unfinished(tmp_path)
    strict = runner.invoke(app, ["run", str(retest), "--results", str(results), "-j", "0"])
    assert strict.exit_code == 2 and "run:evo/1" in strict.output
    assert not (results / "each").exists()
    # --ready: the retest of run 0 runs; run 1's waits (and its evolution is not rerun)
    res = runner.invoke(app, ["run", str(retest), "--results", str(results), "-j", "0", "--ready"])
    assert res.exit_code == 0, res.output
    assert "1 jobs wait" in res.output
    done = Store(results).completed("each", "default")
    assert len(done) == 1
    # once run 1 is finished, a plain run completes the rest
    res = runner.invoke(
        app, ["run", str(tmp_path / "evo.toml"), str(retest), "--results", str(results), "-j", "0"]
    )
    assert res.exit_code == 0, res.output
    assert len(Store(results).completed("each", "default")) == 2


def test_each_experiment_of_a_run_counts_its_own_jobs(tmp_path: Path):
    """One progress display shows several specs in turn: each 'finished' line counts that
    experiment's jobs only."""
    (tmp_path / "evo.toml").write_text(EVOLUTION)
    (tmp_path / "each.toml").write_text(RETEST)
    res = CliRunner().invoke(
        app, ["run", str(tmp_path / "each.toml"), "--results", str(tmp_path / "results"), "-j", "0"]
    )
    assert res.exit_code == 0, res.output
    finished = [line for line in res.output.splitlines() if "finished:" in line]
    assert len(finished) == 2
    for line in finished:
        assert "finished: 2 ok, 0 failed, 0 skipped, 0 left" in line, line


def test_no_follow_runs_only_the_given_spec_and_leaves_its_references_alone(tmp_path: Path):
    """Beside the spec it references (which `hebbx run` would otherwise run first),
    --no-follow --ready runs the given spec's resolvable jobs only."""
    (tmp_path / "evo.toml").write_text(EVOLUTION)
    (tmp_path / "each.toml").write_text(RETEST)
    results = tmp_path / "results"
    runner = CliRunner()
    run1 = _evolved_with_run_1_unfinished(tmp_path / "evo.toml", results)
    args = ["run", str(tmp_path / "each.toml"), "--results", str(results), "-j", "0", "--ready"]
    res = runner.invoke(app, [*args, "--no-follow"])
    assert res.exit_code == 0, res.output
    assert "evo[" not in res.output  # the evolution spec was not run, so run 1 stays missing
    assert run1.id not in Store(results).completed("evo", "default")
    assert len(Store(results).completed("each", "default")) == 1
    # followed (the default), the missing evolution run is run first and every retest after
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert run1.id in Store(results).completed("evo", "default")
    assert len(Store(results).completed("each", "default")) == 2


def test_where_runs_the_chosen_jobs_whose_references_resolve(tmp_path: Path):
    """`--where` naming only jobs whose references resolve runs them, though others of the
    plan wait; naming one that waits is refused at its reference, nothing written."""
    runner = CliRunner()
    retest, results = _retest_apart_with_run_1_unfinished(tmp_path)
    args = ["run", str(retest), "--results", str(results), "-j", "0", "--where"]
    waiting = runner.invoke(app, [*args, "controller=1"])
    assert waiting.exit_code == 2 and "run:evo/1" in waiting.output, waiting.output
    assert not (results / "each").exists()
    res = runner.invoke(app, [*args, "controller=0"])
    assert res.exit_code == 0, res.output
    assert "1 jobs wait for references that are not finished yet (outside --where)" in res.output
    done = Store(results).completed("each", "default")
    plan = build_plan(load_spec(retest), "default", Store(results), strict=False)
    (run0,) = [j for j in plan.jobs if dict(j.point)["controller"] == "0"]
    assert list(done) == [run0.id]
