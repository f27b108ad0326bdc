"""Bad input outside specs: each is one line `what: problem`, exit code 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.tasks.swarm import controller_from
from tests.test_store import _filled

runner = CliRunner()
GENOME = controller_from({"kind": "hebbian"}).genome_size


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")
    }


@pytest.fixture
def place(tmp_path):
    """A folder with genome files, a plain file, an empty store and a small stored one."""
    (tmp_path / "short.json").write_text(
        json.dumps({"genome": [0.1, 0.2], "controller": {"kind": "hebbian"}})
    )
    (tmp_path / "nan.json").write_text(
        json.dumps({"genome": [float("nan")] * GENOME, "controller": {"kind": "hebbian"}})
    )
    (tmp_path / "inf.json").write_text(
        json.dumps({"genome": [0.1] * (GENOME - 1) + [1e400], "controller": {"kind": "hebbian"}})
    )
    (tmp_path / "ok.json").write_text(
        json.dumps({"genome": [0.1] * GENOME, "controller": {"kind": "hebbian"}})
    )
    (tmp_path / "option.json").write_text(
        json.dumps({"genome": [0.1] * GENOME, "controller": {"kind": "hebbian", "bogus": 1}})
    )
    (tmp_path / "afile").write_text("x")
    (tmp_path / "empty").mkdir()
    _filled(tmp_path)  # tmp_path/results: experiment "exp", profile "ci"
    (tmp_path / "tiny.toml").write_text(TINY_WORLD)
    return tmp_path


TINY_WORLD = """
[experiment]
name = "tiny"
kind = "evolve"
seed = 1

[settings]
controller = "hebbian"
swarm_size = 2
population = 3
generations = 1
world = {trial_s = 1e-9}
"""

EVOLVE = [
    "evolve",
    "--generations",
    "1",
    "--population",
    "2",
    "--swarm-size",
    "2",
    "--trial-s",
    "1",
    "--repeats",
    "1",
]
SIM = ["--reps", "1", "--trial-s", "1"]

CASES = {
    "simulate a short genome": (["simulate", "short.json", *SIM], "short.json: genome: 2 values"),
    "replay a short genome": (
        ["replay", "short.json", "--trial-s", "1", "--out", "t.gif"],
        "short.json: genome: 2 values",
    ),
    "trajectories of a short genome": (
        ["figures", "trajectories", "short.json", "--out", "figs"],
        "short.json: genome: 2 values",
    ),
    "a NaN genome": (["simulate", "nan.json", *SIM], "nan.json: genome: "),
    "an infinite genome": (["simulate", "inf.json", *SIM], "inf.json: genome: 1 values are NaN"),
    "an unknown controller option": (
        ["simulate", "option.json", *SIM],
        "option.json: controller option 'bogus' does not exist",
    ),
    "--trial-s inf": (
        ["simulate", "ok.json", "--trial-s", "inf"],
        "--trial-s: must be a finite number",
    ),
    "--trial-s 1e-9": (
        ["simulate", "ok.json", "--trial-s", "1e-9"],
        "--trial-s: 1e-09 s is shorter than one control step",
    ),
    "--seed -1 (simulate)": (["simulate", "ok.json", *SIM, "--seed", "-1"], "--seed: must be"),
    "--seed -1 (evolve)": ([*EVOLVE, "--seed", "-1", "--out", "o"], "--seed: must be"),
    "a swarm of 1e9": (
        ["simulate", "ok.json", *SIM, "--swarm-size", "1000000000"],
        "--swarm-size: must be between 1 and",
    ),
    "a swarm of 2**63": (
        ["simulate", "ok.json", *SIM, "--swarm-size", str(2**63)],
        "--swarm-size: must be between 1 and",
    ),
    "evolve --out at a file": (
        [*EVOLVE, "--out", "afile"],
        "--out: afile exists and is not a directory",
    ),
    "replay --out below a file": (
        ["replay", "ok.json", "--trial-s", "1", "--out", "afile/t.gif"],
        "--out: afile is not a directory",
    ),
    "export --out at a file": (
        ["export", "exp", "-p", "ci", "--results", "results", "--out", "afile"],
        "--out: afile exists and is not a directory",
    ),
    "export --table nosuch": (
        ["export", "exp", "-p", "ci", "--results", "results", "--table", "nosuch"],
        "--table: exp[ci] has no table 'nosuch'",
    ),
    "export --table ../../x": (
        ["export", "exp", "-p", "ci", "--results", "results", "--table", "../../x"],
        "--table: exp[ci] has no table",
    ),
    "report on an empty store": (
        ["report", "--results", "empty", "--profile", "ci"],
        "--profile: no stored experiments in profile 'ci'",
    ),
    "report on an unknown profile": (
        ["report", "--results", "results", "--profile", "nope"],
        "--profile: no stored experiments in profile 'nope'",
    ),
    "figures paper on an empty store": (
        ["figures", "paper", "--results", "empty", "--out", "figs"],
        "--profile: no stored experiments",
    ),
    "figures paper on an unknown profile": (
        ["figures", "paper", "--results", "results", "-p", "nope", "--out", "figs"],
        "--profile: no stored experiments in profile",
    ),
    "plan --workers -3": (
        ["plan", "tiny.toml", "--workers", "-3"],
        "--workers: must be at least 1, not -3",
    ),
    "ls --results at a file": (["ls", "--results", "afile"], "--results: afile is not a dir"),
    "run --results at a file": (
        ["run", "tiny.toml", "--results", "afile"],
        "--results: afile is not a directory",
    ),
    "run --timeout -1": (["run", "tiny.toml", "--timeout", "-1"], "--timeout: must be"),
    "trial_s = 1e-9 in a spec": (
        ["plan", "tiny.toml"],
        "settings.world.trial_s: 1e-09 s is shorter than one control",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(place, monkeypatch, case):
    args, message = CASES[case]
    monkeypatch.chdir(place)
    before = snapshot(place)
    result = runner.invoke(app, args)
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and message in lines[0], result.output
    assert snapshot(place) == before


def test_a_spec_with_a_utf8_bom_is_read(tmp_path):
    spec = tmp_path / "bom.toml"
    spec.write_bytes(b"\xef\xbb\xbf" + TINY_WORLD.replace("1e-9", "1.0").encode())
    result = runner.invoke(app, ["plan", str(spec), "--results", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    assert "1 jobs" in result.output
