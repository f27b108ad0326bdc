"""docs/examples/random_walk.toml: the task-plugin example of docs/spec-format.md runs as
written, its plugin found beside the spec by every worker, and its bad input refused."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.store import Store

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"


def test_the_plugin_example_runs_in_worker_processes_and_analyses(tmp_path):
    runner = CliRunner()
    results = tmp_path / "results"
    spec = str(EXAMPLES / "random_walk.toml")
    ran = runner.invoke(app, ["run", spec, "--profile", "ci", "--results", str(results), "-j", "2"])
    assert ran.exit_code == 0, ran.output
    walks = Store(results).read_table("random_walk", "ci", "walks")
    assert walks.num_rows == 2 * 3 * 10  # step sizes x runs x walkers (ci)
    size = np.array([float(v) for v in walks.column("step_size").to_pylist()])
    steps = walks.column("distance").to_numpy() / size
    # 100 steps of +-1 end an even number of steps from the start, at most 100
    assert np.array_equal(steps, np.round(steps)) and (steps % 2 == 0).all()
    assert steps.max() <= 100
    stats = runner.invoke(app, ["stats", spec, "--profile", "ci", "--results", str(results)])
    assert stats.exit_code == 0, stats.output
    assert "N = 30 walkers per cell" in stats.output


def test_a_bad_setting_is_one_line_naming_the_file_and_key(tmp_path):
    spec = tmp_path / "random_walk.toml"
    text = (EXAMPLES / "random_walk.toml").read_text().replace("walkers = 50", "walkers = 0")
    spec.write_text(text)
    shutil.copy(EXAMPLES / "random_walk_task.py", tmp_path)
    results = tmp_path / "results"
    ran = CliRunner().invoke(app, ["run", str(spec), "--results", str(results)])
    assert ran.exit_code != 0
    assert f"{spec}" in ran.output and "settings.walkers: must be an integer >= 1" in ran.output
    assert not results.exists()
