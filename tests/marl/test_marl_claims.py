"""The paper's MARL claims on a real (ci-sized) MARL store: the report's run-as-unit table
against scipy on each run's final performance read straight from the stored table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps
from typer.testing import CliRunner

pytest.importorskip("pettingzoo")
pytest.importorskip("torch")

from hebbx.cli import app  # noqa: E402
from hebbx.store import Store  # noqa: E402

SPEC = Path(__file__).resolve().parents[2] / "experiments" / "marl.toml"


def _final(results: Path, method: str) -> np.ndarray:
    rows = Store(results).read_table("marl", "ci", "final").to_pylist()
    return np.array(
        [r["episode_return"] for r in rows if r["method"] == method and r["env"] == "multiwalker"]
    )


def test_marl_claims_with_the_run_as_the_unit_agree_with_scipy(tmp_path):
    results = tmp_path / "results"
    runner = CliRunner()
    run = ["run", str(SPEC), "--profile", "ci", "--results", str(results), "-j", "0"]
    # first one run per method: each claim has its cells but no t-test (n = 1 a side)
    res = runner.invoke(app, [*run, "--where", "env=multiwalker", "--where", "run=0"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["report", "--profile", "ci", "--results", str(results)])
    assert res.exit_code == 0, res.output
    one = {m: _final(results, m) for m in ("hebbian", "maddpg")}
    assert all(len(v) == 1 for v in one.values())
    row = next(
        line
        for line in res.output.splitlines()
        if line.startswith("| MARL multiwalker\\_v9: Hebbian outperforms MADDPG ")
        and "`ci`" in line
    )
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[3:] == [
        "1 / 1",
        f"{one['hebbian'][0] - one['maddpg'][0]:+.2f}",
        "-",
        "-",
        "-",
        "too few to test",
    ]
    assert "± nan" not in res.output and f"{one['hebbian'][0]:.1f} (N=1)" in res.output

    res = runner.invoke(app, [*run, "--where", "env=multiwalker"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["report", "--profile", "ci", "--results", str(results)])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    for method in ("maddpg", "matd3", "baseline"):
        a, b = _final(results, "hebbian"), _final(results, method)
        assert len(a) == len(b) == 2  # the ci profile's runs, one value each
        label = {"maddpg": "MADDPG", "matd3": "MATD3", "baseline": "Baseline"}[method]
        row = next(
            line
            for line in lines
            if line.startswith(f"| MARL multiwalker\\_v9: Hebbian outperforms {label} ")
            and "`ci`" in line
        )
        cells = [c.strip() for c in row.strip("|").split("|")]
        student = sps.ttest_ind(a, b, alternative="greater").pvalue
        welch = sps.ttest_ind(a, b, equal_var=False, alternative="greater").pvalue
        assert cells[3] == "2 / 2"
        assert cells[4] == f"{a.mean() - b.mean():+.2f}"
        for shown, p in ((cells[5], student), (cells[6], welch)):
            assert shown == (f"{p:.1e}" if p < 0.001 else f"{p:.3f}")
    waterworld = [line for line in lines if "waterworld\\_v4: Hebbian" in line and "`ci`" in line]
    assert waterworld and all(line.rstrip().endswith("not run |") for line in waterworld)
    # provenance: MARL runs have no swarm world, so no world preset; hosts, dates, commits
    # are those of the stored runs' metadata
    made = [r for r in Store(results).metadata("marl", "ci").to_pylist() if r["status"] == "ok"]
    hosts = ", ".join(sorted({r["worker_host"] or r["host"] for r in made}))
    days = sorted(str(r["start"])[:10] for r in made)
    commits = ", ".join(sorted({str(r["git_commit"])[:7] for r in made if r["git_commit"]}))
    line = next(x for x in lines if x.startswith("- `ci`:"))
    assert line == (
        f"- `ci`: marl ({len(made)} runs) made on {hosts} ({days[0]} to {days[-1]}), "
        f"hebbx commit(s) {commits or '-'}."
    )
