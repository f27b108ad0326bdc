"""`hebbx evolve`, `hebbx simulate` and `hebbx bench` through the CLI."""

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from typer.testing import CliRunner

from hebbx.cli import app

runner = CliRunner()


def test_evolve_writes_generations_and_simulate_retests_them(tmp_path):
    args = [
        "evolve",
        "--controller",
        "hebbian",
        "--generations",
        "2",
        "--population",
        "4",
        "--swarm-size",
        "4",
        "--repeats",
        "1",
        "--trial-s",
        "10",
        "--seed",
        "3",
        "--out",
        str(tmp_path),
    ]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    path = (
        tmp_path
        / "adhoc"
        / "evolve"
        / "hebbian-circular-s3-g2-p4-n4-r1-t10"
        / "generations.parquet"
    )
    table = pq.read_table(path)
    assert table.column("generation").to_pylist() == [0, 1]
    assert {
        "best",
        "median",
        "mean",
        "std",
        "sigma",
        "evaluations",
        "wall_s",
        "best_so_far",
        "best_genome",
    } <= set(table.column_names)
    assert all(len(g) == 720 for g in table.column("best_genome").to_pylist())
    config = json.loads(table.schema.metadata[b"hebbx.config"])
    assert config["controller"] == {"kind": "hebbian"} and config["population"] == 4
    best = table.column("best").to_numpy()
    assert np.all(np.diff(table.column("best_so_far").to_numpy()) >= 0)
    assert table.column("best_so_far").to_numpy()[-1] == best.max()
    again = runner.invoke(app, args)
    assert again.exit_code == 0 and "already done" in again.output
    sim = runner.invoke(
        app,
        [
            "simulate",
            str(path.parent),
            "--arena",
            "linear",
            "--swarm-size",
            "6",
            "--reps",
            "2",
            "--trial-s",
            "10",
        ],
    )
    assert sim.exit_code == 0, sim.output
    assert "hebbian in linear (paper-text), 6 robots, 2 trials" in sim.output


def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path):
    res = runner.invoke(
        app, ["evolve", "--controller", "hebbain", "--generations", "1", "--out", str(tmp_path)]
    )
    assert res.exit_code == 2
    assert "unknown kind 'hebbain'" in res.output
    assert not any(tmp_path.iterdir())
    res = runner.invoke(
        app, ["evolve", "--arena", "moon", "--generations", "1", "--out", str(tmp_path)]
    )
    assert res.exit_code == 2 and "unknown arena 'moon'" in res.output
    res = runner.invoke(app, ["simulate", str(tmp_path / "missing")])
    assert res.exit_code == 2 and "no such file" in res.output


def test_bench_prints_its_figures(tmp_path):
    out = tmp_path / "bench.json"
    res = runner.invoke(
        app, ["bench", "--steps", "10", "--json", str(out), "--no-generation", "--no-phases"]
    )
    assert res.exit_code == 0, res.output
    figures = json.loads(out.read_text())
    for label in (
        "evolution batch 90 worlds x 20",
        "one world of 20",
        "one world of 100",
        "one world of 1000",
    ):
        assert figures[label]["robot_steps_per_s"] > 0
        assert label in res.output
    assert "threads" in res.output and "M robot-steps/s" in res.output


def test_version_prints_the_package_version_and_its_commit():
    import subprocess

    import hebbx

    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0, res.output
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"],
        capture_output=True,
        text=True,
        cwd=Path(hebbx.__file__).parent,
    ).stdout.strip()
    assert res.output.startswith(f"hebbx {hebbx.__version__} (commit ")
    assert head and head in res.output


def test_kernels_prints_what_this_machine_runs_and_the_pins_variables():
    from hebbx.core import kernels as pin

    res = CliRunner().invoke(app, ["kernels"])
    assert res.exit_code == 0, res.output
    assert f"mode      {pin.record()['mode']}" in res.output
    exports = CliRunner().invoke(app, ["kernels", "--env"]).output.splitlines()
    assert exports == [f'export {k}="{v}"' for k, v in pin.PIN_ENV.items()]
