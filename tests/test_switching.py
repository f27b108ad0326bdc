"""Baseline-A's deployed switch taken from its own stored ratio table."""

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.core.switching import SwitchTableError, derive, parse

THRESHOLDS = (127.0, 178.0, 229.0)


def cell(split, light, mean):
    return {"split": split, "light": light, "mean": mean}


def test_each_band_takes_the_share_of_its_best_cell():
    # the paper's table would come out of: 4:0 best at 255, 3:1 at 204, 2:2 at 153, 1:3 at 102
    cells = []
    best_at = {255.0: 1.0, 204.0: 0.75, 153.0: 0.5, 102.0: 0.25}
    for lt, best in best_at.items():
        for split in (1.0, 0.75, 0.5, 0.25, 0.0):
            cells.append(cell(split, lt, 0.9 if split == best else 0.5 - split / 10))
    probs, green, _ = derive(cells, THRESHOLDS)
    assert green == 0 and probs == (0.25, 0.5, 0.75, 1.0)


def test_green_is_the_network_favoured_at_the_brightest_start():
    # network 1 wins near the light: 0:4 best at 255, so P(green) there is 1 with green = 1
    cells = [
        cell(0.0, 255.0, 0.9),
        cell(1.0, 255.0, 0.2),
        cell(0.75, 204.0, 0.8),
        cell(0.25, 204.0, 0.1),
        cell(0.5, 153.0, 0.5),
        cell(1.0, 102.0, 0.6),
        cell(0.0, 102.0, 0.4),
        cell(0.25, 51.0, 0.7),
        cell(1.0, 51.0, 0.3),
    ]
    probs, green, _ = derive(cells, THRESHOLDS)
    assert green == 1
    # band <= 127: starts 102 (best split 1.0 -> green share 0) and 51 (0.25 -> 0.75): mean
    assert probs == (pytest.approx(0.375), 0.5, 0.25, 1.0)


def test_a_band_without_a_start_is_an_error():
    with pytest.raises(SwitchTableError, match="band"):
        derive([cell(1.0, 255.0, 0.9), cell(0.5, 153.0, 0.5)], THRESHOLDS)
    with pytest.raises(SwitchTableError, match="from:EXPERIMENT"):
        parse("ratios")


EVOLUTION = """
[experiment]
name = "evolution"
kind = "evolve"
seed = 1
[settings]
population = 4
generations = 1
repeats = 1
swarm_size = 4
world = {arena = "circular", trial_s = 5.0}
[matrix]
controller = ["baseline_a"]
"""

RATIOS = """
[experiment]
name = "ratios"
kind = "retest"
seed = 2
[settings]
repetitions = 3
swarm_size = 4
world = {arena = "circular", trial_s = 5.0}
[matrix]
controller = [
  {ref = "best:evolution/baseline_a", label = "4:0", group_split = 1.0},
  {ref = "best:evolution/baseline_a", label = "2:2", group_split = 0.5},
  {ref = "best:evolution/baseline_a", label = "0:4", group_split = 0.0},
]
"world.spawn_radius" = [0.0, 3.0, 6.0, 9.0, 12.0]
"""

DEPLOYED = """
[experiment]
name = "deployed"
kind = "retest"
seed = 3
[settings]
repetitions = 2
swarm_size = 4
world = {arena = "circular", trial_s = 5.0}
[[matrix.controller]]
ref = "best:evolution/baseline_a"
label = "baseline_a"
switch_interval_s = 0.0
switch_probs = "from:ratios"
"""


def test_a_deployed_pair_reads_its_probabilities_from_the_stored_ratio_table(tmp_path: Path):
    results = tmp_path / "results"
    runner = CliRunner()
    for name, text in (("evolution", EVOLUTION), ("deployed", DEPLOYED)):
        (tmp_path / f"{name}.toml").write_text(text)
    res = runner.invoke(
        app, ["run", str(tmp_path / "deployed.toml"), "--results", str(results), "-j", "0"]
    )
    assert res.exit_code != 0 and "from:ratios" in res.output  # ratios not run: refused
    assert not (results / "deployed").exists()
    (tmp_path / "ratios.toml").write_text(RATIOS)
    res = runner.invoke(
        app, ["run", str(tmp_path / "deployed.toml"), "--results", str(results), "-j", "0"]
    )
    assert res.exit_code == 0, res.output
    # the rule written out: mean fitness per (split, start), best split per start light
    trials = pq.read_table(results / "ratios" / "default" / "trials").to_pylist()
    plan = json.loads((results / "ratios" / "default" / "plan.json").read_text())
    config = {j["id"]: j["config"] for j in plan["jobs"]}
    cells: dict[tuple[float, float], list[float]] = {}
    for row in trials:
        c = config[row["job_id"]]
        key = (c["world"]["spawn_radius"], c["controller"]["group_split"])
        cells.setdefault(key, []).append(row["fitness"])
    best = {}
    for r in (0.0, 3.0, 6.0, 9.0, 12.0):
        splits = [s for (rr, s) in cells if rr == r]
        best[r] = max(splits, key=lambda s: (np.mean(cells[(r, s)]), s))
    green = 0 if best[0.0] >= 0.5 else 1
    share = {r: best[r] if green == 0 else 1 - best[r] for r in best}
    # start lights 255, 204, 153, 102, 51: bands 3, 2, 1, 0, 0
    want = [np.mean([share[9.0], share[12.0]]), share[6.0], share[3.0], share[0.0]]
    deployed = json.loads((results / "deployed" / "default" / "plan.json").read_text())
    ctrl = deployed["jobs"][0]["config"]["controller"]
    assert ctrl["green_set"] == green
    np.testing.assert_allclose(ctrl["switch_probs"], want)
