"""The reproduction study's per-arm summary against the rule written out over the parquet."""

import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from scipy import stats as sps
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.store import Store
from hebbx.study import per_run_values, summary_markdown

SPEC = """
[experiment]
name = "study"
kind = "normal"
seed = 5
plugins = ["fake_tasks"]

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

[matrix]
method = ["text.0", "text.1", "text.2", "code.0", "code.1", "code.2"]
condition = ["20", "100"]
sight = ["sighted", "blind"]
"""

AXES = ("method", "condition", "sight")


def test_per_run_ratio_and_blind_gain_follow_the_definition(tmp_path: Path, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    spec = tmp_path / "study.toml"
    spec.write_text(SPEC)
    results = tmp_path / "results"
    res = CliRunner().invoke(app, ["run", str(spec), "--results", str(results), "-j", "0"])
    assert res.exit_code == 0, res.output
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
    assert f"{p:.3g}" in code_row.split("|")[8]
