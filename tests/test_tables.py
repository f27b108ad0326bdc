"""hebbx.tables: bold best cell, significance marker, valid Markdown and LaTeX shapes."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
from rich.console import Console

from hebbx import stats, tables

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
    res = stats.analyse_family(data, reference="Hebbian", methods=ORDER,
                               aggregate_conditions="all", name="Scal_ability")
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
    fmt = tables.TableFormat(method_labels={"Baseline_A": "Baseline-A"},
                             condition_labels={"10": "N=10"}, corner="Scalability")
    md = tables.to_markdown(res, fmt)
    assert md.startswith("| Scalability | N=10 | 50 |")
    assert "| Baseline-A |" in md


def test_rich_table_renders_best_bold():
    data = _grouped()
    res = stats.analyse_family(data, reference="Hebbian")
    buf = io.StringIO()
    Console(file=buf, force_terminal=True, color_system="standard", width=200).print(
        tables.to_rich(res))
    out = buf.getvalue()
    best = _cell_text(data["10"]["Hebbian"])
    assert re.search(r"\x1b\[1m" + re.escape(best), out)
    assert not re.search(r"\x1b\[1m" + re.escape(_cell_text(data["10"]["Baseline"])), out)
    assert "Bonferroni" in out


def test_grid_tables_mark_not_significantly_worse_cells():
    rng = np.random.default_rng(np.random.SeedSequence(8))
    mu = {("0.00", "4:0"): 0.70, ("0.00", "0:4"): 0.82, ("0.25", "4:0"): 0.819,
          ("0.25", "0:4"): 0.30}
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
