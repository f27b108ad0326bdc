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


def test_ready_runs_what_resolves_and_a_later_run_finishes(tmp_path: Path):
    runner = CliRunner()
    (tmp_path / "evo.toml").write_text(EVOLUTION)
    # the retest spec lives apart from evo.toml, so running it cannot run evo first
    (tmp_path / "retests").mkdir()
    retest = tmp_path / "retests" / "each.toml"
    retest.write_text(RETEST)
    results = tmp_path / "results"
    res = runner.invoke(
        app, ["run", str(tmp_path / "evo.toml"), "--results", str(results), "-j", "0"]
    )
    assert res.exit_code == 0, res.output
    # run 1 "not finished": its commit (the metadata row) removed
    evo = build_plan(load_spec(tmp_path / "evo.toml"), "default", Store(results))
    run1 = next(j for j in evo.jobs if dict(j.point)["run"] == "1")
    (results / "evo" / "default" / "metadata" / f"{run1.id}.parquet").unlink()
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
