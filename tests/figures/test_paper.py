"""`hebbx figures paper` draws every figure from a small stored set of experiments."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hebbx.cli import app

PNG = b"\x89PNG\r\n\x1a\n"

REALITY = """
[experiment]
name = "reality_gap"
kind = "retest"
seed = 2
[settings]
repetitions = 3
swarm_size = 4
world = {arena = "reality_gap", trial_s = 10.0}
[matrix]
controller = ["best:evolution/baseline", "best:evolution/hebbian"]
"""


def _store(tmp_path: Path, specs: dict[str, str]) -> Path:
    """Run the given specs (name -> TOML) in process into tmp_path/results."""
    results = tmp_path / "results"
    for name, text in specs.items():
        spec = tmp_path / f"{name}.toml"
        spec.write_text(text)
        res = CliRunner().invoke(app, ["run", str(spec), "--results", str(results), "-j", "0"])
        assert res.exit_code == 0, res.output
    return results


def test_paper_figures_from_a_small_store(tmp_path: Path, tiny_evolution_spec):
    runner = CliRunner()
    results = _store(tmp_path, {"evolution": tiny_evolution_spec, "reality_gap": REALITY})
    out = tmp_path / "figs"
    res = runner.invoke(
        app, ["figures", "paper", "--results", str(results), "--out", str(out), "--trial-s", "10"]
    )
    assert res.exit_code == 0, res.output
    for name in ("light_maps", "learning_curves", "trajectories", "weight_dynamics", "reality_gap"):
        png = out / f"{name}.png"
        data = png.read_bytes()
        assert data[:8] == PNG and len(data) > 10_000, name
        assert (out / f"{name}.pdf").stat().st_size > 1000
    # what is not stored is said, not silently dropped
    assert "skipped architecture grid" in res.output
    assert "skipped MARL curves" in res.output


SCALABILITY = """
[experiment]
name = "scalability"
kind = "retest"
seed = 3
[settings]
repetitions = 3
world = {arena = "circular", trial_s = 10.0}
[matrix]
controller = ["best:evolution/hebbian"]
swarm_size = [10]
[[analysis]]
name = "scalability"
table = "trials"
value = "fitness"
method = "controller"
condition = "swarm_size"
"""


def test_report_sets_stored_numbers_beside_the_papers(tmp_path: Path, tiny_evolution_spec):
    import numpy as np

    from hebbx.store import Store

    runner = CliRunner()
    results = _store(tmp_path, {"evolution": tiny_evolution_spec, "scalability": SCALABILITY})
    readme = tmp_path / "README.md"
    readme.write_text(
        "intro\n<!-- paper-vs-hebbx:start -->\nold\n<!-- paper-vs-hebbx:end -->\nrest\n"
    )
    res = runner.invoke(
        app, ["report", "--profile", "default", "--results", str(results), "--readme", str(readme)]
    )
    assert res.exit_code == 0, res.output
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("rest\n") and "old" not in text
    # the section states the command that made it, which makes it again as written
    command = f"hebbx report --profile default --results {results} --readme {readme}"
    assert f"by `{command}`.\n<!-- paper-vs-hebbx:end -->" in text
    again = runner.invoke(app, command.split()[1:])
    assert again.exit_code == 0, again.output
    assert readme.read_text() == text
    fitness = Store(results).read_table("scalability", "default", "trials")
    fitness = fitness.column("fitness").to_numpy()
    ours = f"{fitness.mean():.2f} ± {np.std(fitness, ddof=1):.3f} (N=3)"
    hebbian_row = next(line for line in text.splitlines() if line.startswith("| Hebbian |"))
    assert f"0.77 ± 0.020 \\| {ours}" in hebbian_row  # paper's 10-robot cell beside ours
    assert "not run" in hebbian_row  # the 50/100/20 cells were not retested here
    # provenance names the evolution behind the deployed controller, with its commit
    source = json.loads(Store(results).metadata("scalability", "default").to_pylist()[0]["sources"])
    evolution = Store(results).metadata("evolution", "default").to_pylist()
    made = next(r for r in evolution if r["job_id"] == source["controller"]["job_id"])
    line = next(x for x in text.splitlines() if x.startswith("- `default`:"))
    assert "its controllers come from 1 evolution made on" in line
    assert line.rstrip(".").endswith(str(made["git_commit"])[:7])


def test_fitness_by_swarm_size_is_the_stored_cells_mean_and_t_interval(
    tmp_path: Path, tiny_evolution_spec
):
    import scipy.stats

    from hebbx.figures.paper import paper_figures, scalability_cells
    from hebbx.store import Store

    results = _store(tmp_path, {"evolution": tiny_evolution_spec, "scalability": SCALABILITY})
    store = Store(results)
    cells = scalability_cells(store, "default")
    fitness = store.read_table("scalability", "default", "trials").column("fitness").to_numpy()
    ((method, (sizes, means, lows, highs)),) = cells["default"].items()
    assert method == "hebbian" and sizes.tolist() == [10]
    interval = scipy.stats.t.interval(
        0.95, fitness.size - 1, loc=fitness.mean(), scale=scipy.stats.sem(fitness)
    )
    assert means[0] == pytest.approx(fitness.mean())
    assert (lows[0], highs[0]) == pytest.approx(interval)
    written = paper_figures(
        store, "default", tmp_path / "figures", trial_s=2.0, echo=lambda _: None
    )
    assert tmp_path / "figures" / "scalability_by_size.png" in written
