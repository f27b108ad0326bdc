"""The reproduction study's per-arm summary against the rule written out over the parquet."""

import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy import stats as sps
from typer.testing import CliRunner

from hebbx.analysis.study import per_run_values, summary_markdown
from hebbx.cli import app
from hebbx.store import Store

SPEC = """
[experiment]
name = "study"
kind = "normal"
seed = 5
plugins = ["tests.fake_tasks"]

[settings]
n = 8
shift = {"20" = 0.0, "100" = -0.3}

[settings.means]
"text.0" = 1.0
"text.1" = 1.2
"text.2" = 0.9
"code.0" = 2.0
"code.1" = 2.4
"code.2" = 2.2

# blinding helps text.0 and text.2 (neighbour-ignorers) and hurts the rest (users)
[settings.blind]
"text.0" = 1.5
"text.1" = -1.5
"text.2" = 1.5
"code.0" = -1.5
"code.1" = -1.5
"code.2" = -1.5

[matrix]
method = ["text.0", "text.1", "text.2", "code.0", "code.1", "code.2"]
condition = ["20", "100"]
sight = ["sighted", "blind"]
"""

AXES = ("method", "condition", "sight")


def _stored(tmp_path: Path, spec_text: str) -> Path:
    """The spec run into a fresh store under tmp_path; the store's root."""
    spec = tmp_path / "study.toml"
    spec.write_text(spec_text)
    results = tmp_path / "results"
    res = CliRunner().invoke(app, ["run", str(spec), "--results", str(results), "-j", "0"])
    assert res.exit_code == 0, res.output
    return results


def test_per_run_ratio_and_blind_gain_follow_the_definition(tmp_path: Path):
    results = _stored(tmp_path, SPEC)
    rows = pq.read_table(results / "study" / "default" / "trials").to_pylist()
    cell = {}
    for r in rows:
        cell.setdefault((r["method"], r["condition"], r["sight"]), []).append(r["fitness"])
    got = per_run_values(Store(results), "study", "default", axes=AXES)
    assert set(got) == {"text", "code"} and set(got["code"]) == {"0", "1", "2"}
    for arm in ("text", "code"):
        for run in ("0", "1", "2"):
            label = f"{arm}.{run}"
            f20 = np.mean(cell[(label, "20", "sighted")])
            f100 = np.mean(cell[(label, "100", "sighted")])
            gain = np.mean(cell[(label, "100", "blind")]) - f100
            v = got[arm][run]
            assert math.isclose(v["ratio"], f100 / f20, rel_tol=1e-12)
            assert math.isclose(v["blind_gain"], gain, rel_tol=1e-12, abs_tol=1e-15)
    text = summary_markdown(Store(results), "study", "default", reference="text", axes=AXES)
    ratios = {a: [got[a][r]["ratio"] for r in "012"] for a in got}
    p = sps.ttest_ind(ratios["code"], ratios["text"], equal_var=False).pvalue
    code_row = next(line for line in text.splitlines() if line.startswith("| code |"))
    assert f"{p:.3g}" in code_row.split("|")[9]
    large = {a: [got[a][r]["F100"] for r in "012"] for a in got}
    p_large = sps.ttest_ind(large["code"], large["text"], equal_var=False).pvalue
    assert code_row.split("|")[8].strip() == f"{p_large:.3g}"

    # neighbour-users (blind - sighted < 0 at 100) per arm, and Fisher's test against text
    users = {a: sum(got[a][r]["blind_gain"] < 0 for r in "012") for a in got}
    assert users["code"] + users["text"] >= 2 and users["text"] < 3  # both kinds present
    fisher = sps.fisher_exact(
        [[users["code"], 3 - users["code"]], [users["text"], 3 - users["text"]]]
    )
    cells = [c.strip() for c in code_row.split("|")]
    assert cells[12] == f"{users['code']} of 3" and cells[13] == f"{fisher.pvalue:.3g}"
    # users against ignorers over all six runs, Welch on each run's ratio
    every = [got[a][r] for a in got for r in "012"]
    u = [v["ratio"] for v in every if v["blind_gain"] < 0]
    i = [v["ratio"] for v in every if v["blind_gain"] >= 0]
    welch = sps.ttest_ind(u, i, equal_var=False).pvalue
    ratio_row = next(line for line in text.splitlines() if line.startswith("| F(100)/F(20) |"))
    assert f"{welch:.2g}" in ratio_row and f"(n = {len(u)})" in ratio_row


BY_SPEC = """
[experiment]
name = "study"
kind = "normal"
seed = 6
plugins = ["tests.fake_tasks"]

[settings]
n = 8
shift = {"20" = 0.0, "100" = -0.3}
means = {a = 1.0, b = 2.0}
blind = {a = 1.5, b = -1.5}

[matrix]
variant = [
  {label = "plain.0", method = "a"},
  {label = "plain.1", method = "b"},
  {label = "plain.2", method = "a"},
  {label = "rounded.0", method = "b", "world.quantise" = true},
  {label = "rounded.1", method = "b", "world.quantise" = true},
]
condition = ["20", "100"]
sight = ["sighted", "blind"]
"""


def test_runs_grouped_by_a_world_field_follow_the_rule_and_scipy(tmp_path: Path):
    from hebbx.analysis.study import arm_world_field, by_factor_markdown

    results = _stored(tmp_path, BY_SPEC)
    axes = ("variant", "condition", "sight")
    store = Store(results)
    assert arm_world_field(store, "study", "default", "quantise", axes) == {
        "plain": False,
        "rounded": True,
    }
    rows = pq.read_table(results / "study" / "default" / "trials").to_pylist()
    cell = {}
    for r in rows:
        cell.setdefault((r["variant"], r["condition"], r["sight"]), []).append(r["fitness"])
    counts, ratios = {}, {}
    for arm, labels in {
        "plain": ["plain.0", "plain.1", "plain.2"],
        "rounded": ["rounded.0", "rounded.1"],
    }.items():
        gains = [
            np.mean(cell[(v, "100", "blind")]) - np.mean(cell[(v, "100", "sighted")])
            for v in labels
        ]
        counts[arm] = sum(g < 0 for g in gains)
        ratios[arm] = [
            np.mean(cell[(v, "100", "sighted")]) / np.mean(cell[(v, "20", "sighted")])
            for v in labels
        ]
    text = by_factor_markdown(store, "study", "default", "quantise", axes)
    fisher = sps.fisher_exact(
        [[counts["plain"], 3 - counts["plain"]], [counts["rounded"], 2 - counts["rounded"]]]
    )
    welch = sps.ttest_ind(ratios["rounded"], ratios["plain"], equal_var=False)
    assert f"| False | plain | {counts['plain']} of 3 |" in text
    assert f"| True | rounded | {counts['rounded']} of 2 |" in text
    assert f"Fisher's exact test (two-sided): p = {fisher.pvalue:.2g}" in text
    assert f"Welch: p = {welch.pvalue:.2g}" in text
    with pytest.raises(ValueError, match="not a WorldConfig field"):
        arm_world_field(store, "study", "default", "quantize", axes)


def test_arm_option_keeps_only_that_arms_runs_everywhere(tmp_path: Path):
    results = _stored(tmp_path, SPEC)
    got = per_run_values(Store(results), "study", "default", axes=AXES)
    text = summary_markdown(
        Store(results), "study", "default", reference="text", axes=AXES, arms=["text"]
    )
    arm_rows = [line for line in text.splitlines() if line.startswith(("| text |", "| code |"))]
    assert len(arm_rows) == 1 and arm_rows[0].startswith("| text |")
    u = [got["text"][r]["ratio"] for r in "012" if got["text"][r]["blind_gain"] < 0]
    i = [got["text"][r]["ratio"] for r in "012" if got["text"][r]["blind_gain"] >= 0]
    ratio_row = next(line for line in text.splitlines() if line.startswith("| F(100)/F(20) |"))
    assert f"(n = {len(u)})" in ratio_row and f"(n = {len(i)})" in ratio_row
    with pytest.raises(ValueError, match="no arm 'nope'"):
        summary_markdown(Store(results), "study", "default", axes=AXES, arms=["nope"])


def test_where_keeps_one_condition_of_another_axis(tmp_path: Path):
    """--where start=b: each run's values from the trials of that condition only (pooled
    over both conditions they would differ)."""
    spec = SPEC.replace(
        'sight = ["sighted", "blind"]', 'sight = ["sighted", "blind"]\nstart = ["a", "b"]'
    )
    results = _stored(tmp_path, spec)
    rows = pq.read_table(results / "study" / "default" / "trials").to_pylist()
    cell = {}
    for r in rows:
        if r["start"] == "b":
            cell.setdefault((r["method"], r["condition"], r["sight"]), []).append(r["fitness"])
    got = per_run_values(Store(results), "study", "default", axes=AXES, where={"start": ["b"]})
    pooled = per_run_values(Store(results), "study", "default", axes=AXES)
    for arm in ("text", "code"):
        for run in "012":
            label = f"{arm}.{run}"
            f100 = np.mean(cell[(label, "100", "sighted")])
            want = f100 / np.mean(cell[(label, "20", "sighted")])
            assert math.isclose(got[arm][run]["ratio"], want, rel_tol=1e-12)
            assert got[arm][run]["F100"] != pooled[arm][run]["F100"]
    with pytest.raises(ValueError, match="no stored trials with start in nowhere"):
        per_run_values(Store(results), "study", "default", axes=AXES, where={"start": ["nowhere"]})
    res = CliRunner().invoke(
        app, ["study", "study", "-p", "default", "--results", str(results), "--where", "b"]
    )
    assert res.exit_code == 2 and "must be AXIS=LABEL" in res.output
