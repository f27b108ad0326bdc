"""hebbx.analysis.tables: bold best cell, significance marker, valid Markdown and LaTeX shapes."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
import scipy.stats
from rich.console import Console

from hebbx import stats
from hebbx.analysis import tables

ORDER = ["Baseline", "Baseline_A", "Hebbian"]


def _grouped(seed=0, n=60, means=None):
    means = means or {"Baseline": 0.42, "Baseline_A": 0.55, "Hebbian": 0.77}
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    return {c: {m: rng.normal(mu, 0.02, n) for m, mu in means.items()} for c in ("10", "50")}


def _cell_text(x: np.ndarray, decimals: int = 3) -> str:
    return f"{x.mean():.{decimals}f} ± {x.std(ddof=1):.{decimals}f}"


def _md_rows(md: str) -> list[str]:
    return [line for line in md.splitlines() if line.startswith("|")]


def test_markdown_bold_and_marker_on_the_clear_best():
    data = _grouped()
    res = stats.analyse_family(data, reference="Hebbian", methods=ORDER)
    md = tables.to_markdown(res)
    rows = _md_rows(md)
    heb = next(r for r in rows if r.startswith("| Hebbian "))
    for c in ("10", "50"):
        assert f"**{_cell_text(data[c]['Hebbian'])}**\\*" in heb
        assert f"| {_cell_text(data[c]['Baseline'])} |" in md
    assert "**" not in next(r for r in rows if r.startswith("| Baseline "))
    assert md.count("**") == 2 * 2
    # caller's order, labels escaped
    labels = [r.split("|")[1].strip() for r in rows[2:]]
    assert labels == ["Baseline", "Baseline\\_A", "Hebbian"]


def test_markdown_every_row_has_the_same_number_of_pipes():
    res = stats.analyse_family(_grouped(), reference="Hebbian", aggregate_conditions="all")
    rows = _md_rows(tables.to_markdown(res))
    assert len(rows) == 2 + 3
    counts = {r.count("|") - r.count("\\|") for r in rows}
    assert counts == {1 + 1 + 2 + 1}  # label, two conditions, aggregate
    assert re.fullmatch(r"\|:---(\|---:)+\|", rows[1])


def test_no_marker_when_the_best_is_not_significantly_better():
    rng = np.random.default_rng(np.random.SeedSequence(3))
    x = rng.normal(0.7, 0.05, 60)
    data = {"c": {"A": x, "B": x[::-1] - 1e-9, "C": rng.normal(0.1, 0.05, 60)}}
    res = stats.analyse_family(data)
    md = tables.to_markdown(res)
    best_row = next(r for r in _md_rows(md) if r.startswith("| A "))
    assert f"**{_cell_text(x)}** |" in best_row
    assert "\\*" not in best_row


def test_marker_documented_in_footnote_with_test_correction_m_and_alpha():
    res = stats.analyse_family(_grouped(), reference="Hebbian", alpha=0.01)
    md = tables.to_markdown(res)
    note = md.strip().splitlines()[-1]
    assert "Student" in note and "Bonferroni" in note and "m=4" in note and "alpha=0.01" in note
    holm = stats.analyse_family(_grouped(), reference="Hebbian", correction="holm")
    assert "Holm" in tables.to_markdown(holm)


def test_latex_ampersands_bold_and_escaping():
    data = _grouped()
    res = stats.analyse_family(
        data, reference="Hebbian", methods=ORDER, aggregate_conditions="all", name="Scal_ability"
    )
    tex = tables.to_latex(res)
    lines = tex.splitlines()
    assert lines[0] == r"\begin{tabular}{l" + "c" * 3 + "}"
    body = [line for line in lines if line.endswith(r"\\")]
    assert len(body) == 1 + 3
    for line in body:
        assert line.count("&") - line.count(r"\&") == 3
    assert body[0].startswith(r"Scal\_ability & 10 & 50 & Aggregate")
    assert any(line.startswith(r"Baseline\_A &") for line in body)
    heb = next(line for line in body if line.startswith("Hebbian &"))
    m, s = data["10"]["Hebbian"].mean(), data["10"]["Hebbian"].std(ddof=1)
    assert rf"$\mathbf{{{m:.3f} \pm {s:.3f}}}^{{*}}$" in heb
    assert r"\mathbf" not in next(line for line in body if line.startswith("Baseline &"))
    assert r"\alpha" in lines[-1] and "_" not in lines[-1].replace(r"\_", "")


def test_decimals_are_configurable():
    data = _grouped()
    res = stats.analyse_family(data, reference="Hebbian")
    md = tables.to_markdown(res, tables.TableFormat(decimals=2))
    assert _cell_text(data["10"]["Baseline"], 2) in md


def test_labels_are_mapped():
    res = stats.analyse_family(_grouped(), reference="Hebbian")
    fmt = tables.TableFormat(
        method_labels={"Baseline_A": "Baseline-A"},
        condition_labels={"10": "N=10"},
        corner="Scalability",
    )
    md = tables.to_markdown(res, fmt)
    assert md.startswith("| Scalability | N=10 | 50 |")
    assert "| Baseline-A |" in md


def test_rich_table_renders_best_bold():
    data = _grouped()
    res = stats.analyse_family(data, reference="Hebbian")
    buf = io.StringIO()
    Console(file=buf, force_terminal=True, color_system="standard", width=200).print(
        tables.to_rich(res)
    )
    out = buf.getvalue()
    best = _cell_text(data["10"]["Hebbian"])
    assert re.search(r"\x1b\[1m" + re.escape(best), out)
    assert not re.search(r"\x1b\[1m" + re.escape(_cell_text(data["10"]["Baseline"])), out)
    assert "Bonferroni" in out


def test_grid_tables_mark_not_significantly_worse_cells():
    rng = np.random.default_rng(np.random.SeedSequence(8))
    mu = {
        ("0.00", "4:0"): 0.70,
        ("0.00", "0:4"): 0.82,
        ("0.25", "4:0"): 0.819,
        ("0.25", "0:4"): 0.30,
    }
    data = {cell: rng.normal(m, 0.01, 60) for cell, m in mu.items()}
    res = stats.analyse_grid(data, name="r_dist")
    md = tables.to_markdown(res)
    rows = _md_rows(md)
    assert {r.count("|") for r in rows} == {4}
    best = max(data, key=lambda c: data[c].mean())
    assert f"**{_cell_text(data[best])}**" in md
    for cell in data:
        text = _cell_text(data[cell])
        if cell in res.marked and cell != best:
            assert f"{text}†" in md
        elif cell != best:
            assert f"{text} |" in md
    assert len(res.marked) == 2  # 0.819 is within noise of 0.82, the rest are far below
    body = [line for line in tables.to_latex(res).splitlines() if line.endswith(r"\\")]
    assert all(line.count("&") == 2 for line in body)
    assert sum(line.count(r"^{\dagger}") for line in body) == 1


def test_write_tables_atomically(tmp_path):
    res = stats.analyse_family(_grouped(), reference="Hebbian")
    out = tmp_path / "deep" / "tables"
    md, tex = tables.write_tables(res, out, "scalability")
    assert md.read_text() == tables.to_markdown(res)
    assert tex.read_text() == tables.to_latex(res)
    fmt = tables.TableFormat(decimals=1)
    tables.write_tables(res, out, "scalability", fmt)
    assert md.read_text() == tables.to_markdown(res, fmt)
    assert sorted(p.name for p in out.iterdir()) == ["scalability.md", "scalability.tex"]
    with pytest.raises(ValueError, match="stem"):
        tables.write_tables(res, out, "a/b")


# ----------------------------------------------------------------------------- ties, notes


def test_tied_best_means_are_all_bold():
    data = {"c": {"A": np.array([0.1, 0.3]), "B": np.array([0.3, 0.1]), "C": np.array([0.0, 0.1])}}
    md = tables.to_markdown(stats.analyse_family(data))
    rows = {r.split("|")[1].strip(): r for r in _md_rows(md)[2:]}
    assert "**" in rows["A"] and "**" in rows["B"] and "**" not in rows["C"]


def test_footnote_names_welch_one_sided_the_paper_rule_and_the_unit():
    res = stats.analyse_family(
        _grouped(),
        reference="Hebbian",
        test="welch",
        alternative="greater",
        aggregate_conditions="all",
        family_rule="paper",
    )
    note = tables.to_markdown(res, tables.TableFormat(unit="runs")).strip().splitlines()[-1]
    assert "Welch's t-test" in note and "one-sided, best > other" in note
    assert "N=60 runs per cell" in note
    assert "m=2 for each test (aggregate)" in note and "paper's rule" in note


# ----------------------------------------------------------------------------- details


def _g4(x: float) -> str:
    return f"{x:.4g}"


def test_details_show_each_family_m_and_intervals_that_match_scipy():
    data = _grouped(seed=3)
    res = stats.analyse_family(data, reference="Hebbian", families={"10": "small", "50": "large"})
    sections = tables.detail_sections(res)
    ref_section = next(s for s in sections if "reference vs others" in s.title)
    assert "m=2 (small), m=2 (large)" in ref_section.title
    md = tables.to_markdown_details(res)
    for cond in ("10", "50"):
        a, b = data[cond]["Hebbian"], data[cond]["Baseline"]
        ci_s = scipy.stats.ttest_ind(a, b).confidence_interval(0.95)
        ci_w = scipy.stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
        row = next(r for r in ref_section.rows if r[:2] == (cond, "Hebbian vs Baseline"))
        assert row[3] == f"[{_g4(ci_s.low)}, {_g4(ci_s.high)}]"
        assert row[8] == f"[{_g4(ci_w.low)}, {_g4(ci_w.high)}]"
        assert row[3] in md
    tex = tables.to_latex_details(res)
    assert tex.count(r"\begin{tabular}") == len(sections)
    assert "%" not in tex.replace(r"\%", "")


def test_remove_tables_deletes_only_that_stem(tmp_path):
    res = stats.analyse_family(_grouped(), reference="Hebbian")
    tables.write_tables(res, tmp_path, "one")
    tables.write_details(res, tmp_path, "one")
    tables.write_tables(res, tmp_path, "two")
    removed = tables.remove_tables(tmp_path, "one")
    assert sorted(p.name for p in removed) == [
        "one.details.md",
        "one.details.tex",
        "one.md",
        "one.tex",
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.md", "two.tex"]


# ----------------------------------------------------------------------------- from the CLI

RUNS_SPEC = """
[experiment]
name = "arms"
kind = "normal"
seed = 4
plugins = ["tests.fake_tasks"]

[settings]
n = 6
shift = {{c1 = 0.0, c2 = 1.0}}

[settings.means]
"text.0" = 0.0
"text.1" = 0.4
"text.2" = 0.2
"code.0" = 1.0
"code.1" = 1.6
"code.2" = 1.2

[matrix]
method = ["text.0", "text.1", "text.2", "code.0", "code.1", "code.2"]
condition = ["c1", "c2"]

[[analysis]]
name = "arms_by_run"
table = "trials"
value = "fitness"
method = "method"
condition = "condition"
reference = "code"
unit = "run"
alternative = "greater"
{extra}
"""

POOL_ONE = """
[experiment]
name = "one"
kind = "normal"
seed = 5
plugins = ["tests.fake_tasks"]

[settings]
n = 20
means = {A = 0.0, B = 0.3}
shift = {c1 = 0.0, c2 = 0.5, c3 = 1.0, c4 = 9.0}

[matrix]
method = ["A", "B"]
condition = ["c1", "c2", "c3", "c4"]
"""

POOL_TWO = """
[experiment]
name = "two"
kind = "normal"
seed = 6
plugins = ["tests.fake_tasks"]

[settings]
n = 20
means = {A = 0.0, B = 0.2}
shift = {d1 = 0.0, d2 = -0.5, d3 = 2.0}

[matrix]
method = ["A", "B"]
condition = ["d1", "d2", "d3"]

[[analysis]]
name = "pooled"
table = "trials"
value = "fitness"
method = "method"
reference = "B"
family_rule = "paper"
pool = [{experiment = "one", condition = "condition", conditions = ["c1", "c2", "c3"]},
        {condition = "condition"}]
"""


def _run_spec(tmp_path, text, name):
    from hebbx.runner import RunOptions, run_plan
    from hebbx.spec import build_plan, load_spec
    from hebbx.store import Store

    spec = tmp_path / f"{name}.toml"
    spec.write_text(text)
    store = Store(tmp_path / "results")
    plan = build_plan(load_spec(spec), "default", store)
    assert run_plan(plan, store, RunOptions(workers=0)).ok
    return store, plan


def _job_samples(store, plan, experiment):
    import pyarrow.parquet as pq

    return {
        (j.labels["method"], j.labels["condition"]): np.asarray(
            pq.read_table(store.table_path(experiment, "default", "trials", j.id))[
                "fitness"
            ].to_pylist()
        )
        for j in plan.jobs
    }


def test_unit_run_tests_per_run_means_with_n_runs(tmp_path):
    from typer.testing import CliRunner

    from hebbx.analysis.experiment_tables import run_analysis
    from hebbx.cli import app

    store, plan = _run_spec(tmp_path, RUNS_SPEC.format(extra=""), "arms")
    samples = _job_samples(store, plan, "arms")
    manifest = store.read_plan("arms", "default")
    result, fmt, notes = run_analysis(store, manifest, manifest["analysis"][0])
    assert result.methods == ("text", "code")
    assert any("text = text.0, text.1, text.2" in n for n in notes)
    for cond in ("c1", "c2"):
        runs = {
            m: np.array([samples[(f"{m}.{r}", cond)].mean() for r in range(3)])
            for m in ("text", "code")
        }
        for m, x in runs.items():
            s = result.summaries[cond][m]
            assert s.n == 3 and s.mean == pytest.approx(x.mean())
            assert s.std == pytest.approx(np.std(x, ddof=1))
        (t,) = [t for t in result.reference_tests if t.condition == cond]
        ref = scipy.stats.ttest_ind(runs["code"], runs["text"], alternative="greater")
        assert t.comparison.student.df == 4
        assert t.comparison.student.pvalue == pytest.approx(ref.pvalue)
        assert t.p_bonferroni == pytest.approx(min(1.0, 2 * ref.pvalue))
    out = tmp_path / "tables"
    written = CliRunner().invoke(
        app, ["tables", "arms", "--results", str(store.root), "--out", str(out)]
    )
    assert written.exit_code == 0, written.output
    assert (
        "N=3 runs (each the mean of its job's trials) per cell"
        in (out / "arms_by_run.md").read_text()
    )
    assert "n (runs" in (out / "arms_by_run.details.md").read_text()


def test_a_title_says_the_n_per_cell_that_is_stored(tmp_path):
    """``{n}`` in a title is the stored samples per cell (a title written for 60 trials must
    not claim them on a profile that has 3)."""
    from hebbx.analysis.experiment_tables import run_analysis

    store, _plan = _run_spec(tmp_path, RUNS_SPEC.format(extra=""), "arms")
    manifest = store.read_plan("arms", "default")
    analysis = {**manifest["analysis"][0], "title": "Arms (N = {n} per cell)"}
    result, _, _ = run_analysis(store, manifest, analysis)
    assert result.name == "Arms (N = 3 per cell)"
    plain = {**analysis, "title": "Arms"}
    assert run_analysis(store, manifest, plain)[0].name == "Arms"


def test_unit_run_refuses_labels_without_a_run_suffix(tmp_path):
    from hebbx.analysis.experiment_tables import AnalysisError, run_analysis

    text = (
        RUNS_SPEC.format(extra="")
        .replace('"text.0", "text.1"', '"text.0", "text1"')
        .replace('"text.1" = 0.4', '"text1" = 0.4')
    )
    assert '"text1" = 0.4' in text
    store, _plan = _run_spec(tmp_path, text, "arms")
    manifest = store.read_plan("arms", "default")
    with pytest.raises(AnalysisError, match="run suffix"):
        run_analysis(store, manifest, manifest["analysis"][0])


def test_pooled_test_across_two_experiments_uses_the_papers_m(tmp_path):
    from typer.testing import CliRunner

    from hebbx.analysis.experiment_tables import run_analysis
    from hebbx.cli import app

    store, plan_one = _run_spec(tmp_path, POOL_ONE, "one")
    _store, plan_two = _run_spec(tmp_path, POOL_TWO, "two")
    one = _job_samples(store, plan_one, "one")
    two = _job_samples(store, plan_two, "two")
    manifest = store.read_plan("two", "default")
    result, _fmt, notes = run_analysis(store, manifest, manifest["analysis"][0])
    assert notes == []
    assert result.conditions == ("one/c1", "one/c2", "one/c3", "two/d1", "two/d2", "two/d3")
    pooled = {
        m: np.concatenate(
            [one[(m, c)] for c in ("c1", "c2", "c3")] + [two[(m, d)] for d in ("d1", "d2", "d3")]
        )
        for m in "AB"
    }
    (t,) = result.aggregate.reference_tests
    ref = scipy.stats.ttest_ind(pooled["B"], pooled["A"])
    assert t.comparison.student.df == 6 * 20 * 2 - 2
    assert t.m == 6 and t.p_bonferroni == pytest.approx(min(1.0, 6 * ref.pvalue))
    shown = CliRunner().invoke(
        app, ["stats", "two", "--details", "--results", str(store.root)], env={"COLUMNS": "250"}
    )
    assert shown.exit_code == 0, shown.output
    assert "m=6 for each test (aggregate)" in shown.output


def test_a_stored_null_is_refused_and_the_stale_tables_are_removed(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq
    from typer.testing import CliRunner

    from hebbx.cli import app

    store, plan = _run_spec(tmp_path, RUNS_SPEC.format(extra=""), "arms")
    out = tmp_path / "tables"
    args = ["tables", "arms", "--results", str(store.root), "--out", str(out)]
    assert CliRunner().invoke(app, args).exit_code == 0
    assert (out / "arms_by_run.md").exists() and not any(out.glob("later_by_run*"))
    path = store.table_path("arms", "default", "trials", plan.jobs[0].id)
    table = pq.read_table(path)
    values = table["fitness"].to_pylist()
    values[2] = None
    pq.write_table(
        table.set_column(
            table.column_names.index("fitness"), "fitness", pa.array(values, pa.float64())
        ),
        path,
    )
    refused = CliRunner().invoke(app, args)
    assert refused.exit_code == 1
    assert "1 null value(s)" in refused.output and "refused like NaN" in refused.output
    assert "removed stale" in refused.output
    assert not any(out.glob("arms_by_run*"))


@pytest.mark.parametrize("dtype", ["float64", "float32", "int64", "int8"])
def test_column_wise_grouping_gives_the_row_by_row_groups(dtype):
    """_job_values (axes as labels, no nulls) must give exactly the groups of the row loop:
    the same keys, each job's values in row order, the same floats, rows of one job
    scattered over the table."""
    import pyarrow as pa

    from hebbx.analysis.experiment_tables import _job_values, _row_values

    rng = np.random.default_rng(3)
    jobs = {
        f"j{i}": {"point": {"method": "AB"[i % 2], "run": str(i)}, "index": i} for i in range(7)
    }
    ids = [f"j{i}" for i in rng.integers(0, 7, 60)]
    values = rng.normal(0, 1e3, 60).astype(dtype)
    table = pa.table({"job_id": ids, "fitness": pa.array(values)})
    table = pa.concat_tables([table.slice(0, 25), table.slice(25)])  # two chunks
    axes = ["method", "run"]
    for sources in (("method", "run"), ("method", None), (None, None)):
        row = _row_values(table, {"value": "fitness", "table": "t"}, "w", jobs, axes, sources)
        col = _job_values(table, "fitness", jobs, sources)
        assert list(col) == list(row)
        for key, values in row.items():
            assert col[key].dtype == np.float64
            assert col[key].tobytes() == np.array(values, dtype=np.float64).tobytes()
            assert all(type(v) is float for v in values)


def test_grouped_segments_are_what_group_values_makes_of_the_long_form(tmp_path):
    """run_analysis hands hebbx.stats the samples grouped segment by segment: they must be
    exactly group_values over analysis_data's long form (keys, order and every value), for
    per-row values, per-run reductions, pooled experiments and a grid."""
    from hebbx.analysis.experiment_tables import _normalised, analysis_data, analysis_grouped

    (tmp_path / "runs").mkdir()
    (tmp_path / "pool").mkdir()
    store, _ = _run_spec(tmp_path / "runs", RUNS_SPEC.format(extra=""), "arms")
    pooled, _ = _run_spec(tmp_path / "pool", POOL_ONE, "one")
    _run_spec(tmp_path / "pool", POOL_TWO, "two")
    cases = [(store, "arms"), (pooled, "one"), (pooled, "two")]
    for st, name in cases:
        manifest = st.read_plan(name, "default")
        rows = [{**a, "unit": "row"} for a in manifest["analysis"] if a.get("unit") == "run"]
        for raw in manifest["analysis"] + rows:
            plain = raw.get("unit") != "run" and not raw.get("pool")
            for kind in ("family", "grid") if plain else ("family",):
                grid = {
                    "row": raw.get("method") or "method",
                    "col": raw.get("condition") or "condition",
                }
                analysis = _normalised({**raw, "type": kind, **(grid if kind == "grid" else {})})
                keys = ("row", "col") if kind == "grid" else ("condition", "method")
                long, notes = analysis_data(st, manifest, analysis)
                grouped, notes2 = analysis_grouped(st, manifest, analysis)
                expected = stats.group_values(long, group_col=keys[0], member_col=keys[1])
                got = stats.group_values(grouped, group_col="", member_col="")
                assert notes2 == notes
                assert list(got) == list(expected)
                for g in expected:
                    assert list(got[g]) == list(expected[g])
                    for m in expected[g]:
                        assert got[g][m].tobytes() == expected[g][m].tobytes()


def test_column_wise_grouping_of_a_partial_store_is_the_job_by_job_one(tmp_path):
    """The column-wise grouping (analysis_grouped's common case) must give what the job
    by job segments give when jobs are missing, compacted and not, with a `where`."""
    from hebbx.analysis.experiment_tables import _normalised, analysis_data, analysis_grouped
    from hebbx.store import Store
    from tests.test_compaction import NORMALS

    store, plan = _run_spec(tmp_path, NORMALS.replace("run = 2", "run = 4"), "normals")
    store.compact("normals", "default", part_jobs=7)
    base = store.exp_dir("normals", "default")
    for part in sorted((base / "metadata").glob("part-*.parquet"))[1:2]:
        part.unlink()  # a part's jobs are missing (as if never run)
    store.commit(  # one job stored again as a per-job file (it wins over its part)
        "normals",
        "default",
        plan.jobs[-1].id,
        {"trials": _one_trial(9.5)},
        {"experiment": "normals", "profile": "default", "kind": "normal"},
        plan.jobs[-1].labels,
    )
    full = Store(store.root).read_plan("normals", "default")
    light = Store(store.root).read_plan("normals", "default", configs=False)  # as stats reads
    assert "config" not in light["jobs"][0]
    for manifest, where in [(full, {"condition": ["c2"]}), (full, {}), (light, {})]:
        analysis = _normalised({**manifest["analysis"][0], "where": where})
        long, notes = analysis_data(Store(store.root), manifest, analysis)
        grouped, notes2 = analysis_grouped(Store(store.root), manifest, analysis)
        expected = stats.group_values(long, group_col="condition", member_col="method")
        got = stats.group_values(grouped, group_col="", member_col="")
        assert notes2 == notes and notes  # partial
        assert list(got) == list(expected)
        for g in expected:
            assert list(got[g]) == list(expected[g])
            for m in expected[g]:
                assert got[g][m].tobytes() == expected[g][m].tobytes()


def _one_trial(value: float):
    import pyarrow as pa

    return pa.table({"trial": pa.array([0], pa.int64()), "fitness": pa.array([value])})


def test_read_table_orders_rows_as_a_stable_sort_by_job_id_and_reads_metadata_by_column(
    tmp_path,
):
    """read_table sorts runs, not rows: the rows must come out as a stable sort of every
    row by job_id (a row loop), with job_id as strings or as dictionaries; and metadata
    read by column must be the full rows' columns."""
    import pyarrow as pa

    from hebbx.store import Store
    from tests.test_compaction import NORMALS

    store, plan = _run_spec(tmp_path, NORMALS.replace("run = 2", "run = 4"), "normals")
    store.compact("normals", "default", part_jobs=7)
    store.commit(  # a per-job file beside the parts (it wins over its part)
        "normals",
        "default",
        plan.jobs[3].id,
        {"trials": _one_trial(9.5)},
        {"experiment": "normals", "profile": "default", "kind": "normal"},
        plan.jobs[3].labels,
    )
    fresh = Store(store.root)
    loose = fresh.read_table("normals", "default", "trials", ordered=False)
    rows = loose.to_pylist()
    expected = [rows[i] for i in sorted(range(len(rows)), key=lambda i: rows[i]["job_id"])]
    assert fresh.read_table("normals", "default", "trials").to_pylist() == expected
    coded = Store(store.root).read_table("normals", "default", "trials", dictionary_ids=True)
    assert pa.types.is_dictionary(coded.schema.field("job_id").type)
    assert coded.cast(loose.schema).to_pylist() == expected
    full = Store(store.root).metadata("normals", "default")
    some = Store(store.root).metadata("normals", "default", ["status", "attempt"])
    assert some.column_names == ["job_id", "status", "attempt"]
    assert some.to_pylist() == full.select(some.column_names).to_pylist()
    done = Store(store.root).completed("normals", "default", columns=())
    assert sorted(done) == sorted(Store(store.root).completed("normals", "default"))


def test_skip_unstored_skips_only_experiments_with_nothing_stored(tmp_path):
    """`tables --skip-unstored` (make paper-tables RUN=stored) draws what is stored and names
    the rest; without it, or for any other error, the command fails."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from typer.testing import CliRunner

    from hebbx.cli import app

    store, plan = _run_spec(tmp_path, RUNS_SPEC.format(extra=""), "arms")
    never_run = tmp_path / "spec_not_run.toml"
    later = RUNS_SPEC.format(extra="").replace('"arms"', '"later"').replace("arms_by", "later_by")
    never_run.write_text(later)
    out = tmp_path / "tables"
    args = ["tables", "arms", str(never_run), "--results", str(store.root), "--out", str(out)]
    strict = CliRunner().invoke(app, args)
    assert strict.exit_code == 1 and "no stored rows" in strict.output
    lenient = CliRunner().invoke(app, [*args, "--skip-unstored"])
    assert lenient.exit_code == 0, lenient.output
    assert "skipped: later" in lenient.output
    assert (out / "arms_by_run.md").exists() and not any(out.glob("later_by_run*"))

    path = store.table_path("arms", "default", "trials", plan.jobs[0].id)
    table = pq.read_table(path)
    values = table["fitness"].to_pylist()
    values[0] = None
    column = table.column_names.index("fitness")
    pq.write_table(table.set_column(column, "fitness", pa.array(values, pa.float64())), path)
    refused = CliRunner().invoke(app, [*args, "--skip-unstored"])
    assert refused.exit_code == 1 and "refused like NaN" in refused.output


def test_two_experiments_with_one_analysis_name_are_refused_before_writing(tmp_path):
    from typer.testing import CliRunner

    from hebbx.cli import app

    store, _plan = _run_spec(tmp_path, RUNS_SPEC.format(extra=""), "arms")
    _run_spec(tmp_path, RUNS_SPEC.format(extra="").replace('"arms"', '"twin"'), "twin")
    out = tmp_path / "tables"
    args = ["tables", "arms", "twin", "--results", str(store.root), "--out", str(out)]
    refused = CliRunner().invoke(app, args)
    assert refused.exit_code == 2
    assert "'arms_by_run' is in both 'arms' and 'twin'" in refused.output
    assert not out.exists() or not any(out.iterdir())
    alone = CliRunner().invoke(app, ["tables", "arms", "arms", *args[3:]])
    assert alone.exit_code == 0, alone.output
