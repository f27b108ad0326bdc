"""`hebbx ls EXPERIMENT` on an experiment of many jobs: the first rows and a summary."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.cli.options import LISTED_JOBS
from hebbx.runner import RunOptions, run_plan
from hebbx.spec import build_plan, load_spec
from hebbx.store import Store
from tests.test_compaction import NORMALS


def test_ls_of_a_large_experiment_lists_the_first_jobs_and_counts_all(tmp_path: Path):
    runs = 10  # 3 methods x 2 conditions x 10 runs = 60 jobs, more than LISTED_JOBS
    spec = tmp_path / "normals.toml"
    spec.write_text(NORMALS.replace("run = 2", f"run = {runs}"))
    plan = build_plan(load_spec(spec))
    jobs = list(plan.jobs)
    store = Store(tmp_path / "results")
    assert run_plan(plan, store, RunOptions(workers=0)).ok
    runner = CliRunner()
    out = runner.invoke(app, ["ls", "normals", "--results", str(store.root)], terminal_width=200)
    assert out.exit_code == 0, out.output
    listed = [j.id for j in jobs if j.id in out.output]
    assert listed == [j.id for j in jobs[:LISTED_JOBS]]
    assert f"... {len(jobs) - LISTED_JOBS} more jobs (--all); {len(jobs)} jobs: " in out.output
    assert out.output.rstrip().endswith(f"{len(jobs)} jobs: {len(jobs)} stored")
    full = runner.invoke(
        app, ["ls", "normals", "--all", "--results", str(store.root)], terminal_width=200
    )
    assert full.exit_code == 0, full.output
    assert all(j.id in full.output for j in jobs) and "more jobs" not in full.output
