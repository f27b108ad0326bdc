"""Render hebbx.stats results like the paper's tables: terminal (rich), Markdown, LaTeX.

Family tables (FamilyResult): methods as rows, conditions as columns, cells "mean ± std",
the best cell per column in bold, with ``*`` when the best is significantly better than
every other method after the result's correction, an optional aggregate column, and a
footnote stating test, correction, family size m and alpha.

Grid tables (GridResult, e.g. Baseline-A ratios x r_dist): the best cell in bold, ``†`` on
cells not significantly worse than the best.

Bold marks every cell whose mean, as printed, equals the best's (ties are all bold).
Details (``detail_sections``; ``to_markdown_details`` / ``to_latex_details``): every cell's
n, mean, std and CI, and every test behind the marks with both tests' p, the corrected p,
each family's m, the mean difference with its Student and Welch CIs, Hedges' g and its CI.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rich.table import Table
from rich.text import Text

from hebbx.core.atomic import atomic_write_text
from hebbx.core.methods import BY_KEY
from hebbx.stats import FamilyResult, GridResult, PairTest, Summary, best_alternative

TableResult = FamilyResult | GridResult
NOT_WORSE_MARK = "†"


@dataclass(frozen=True)
class TableFormat:
    """How to print a table. Labels map internal names (as str) to display names."""

    decimals: int = 3
    method_labels: Mapping[str, str] = field(default_factory=dict)
    condition_labels: Mapping[str, str] = field(default_factory=dict)
    corner: str | None = None  # top-left header cell; default: the result's name
    show_aggregate: bool = True
    aggregate_label: str = "Aggregate"
    show_std: bool = True
    marker: str = "*"
    unit: str = "samples"  # what one sample is, for "over N=... <unit> per cell": trials, runs
    left_out: str = ""  # a last sentence of the footnote: data left out (damaged files)


@dataclass(frozen=True)
class _Cell:
    summary: Summary
    bold: bool = False
    marker: str = ""


@dataclass(frozen=True)
class _Layout:
    corner: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, tuple[_Cell, ...]], ...]


# ----------------------------------------------------------------------------- layout


def _family_layout(result: FamilyResult, fmt: TableFormat) -> _Layout:
    cols: list[tuple[FamilyResult, str, str]] = [
        (result, c, fmt.condition_labels.get(c, c)) for c in result.conditions
    ]
    if fmt.show_aggregate and result.aggregate is not None:
        cols.append((result.aggregate, result.aggregate.conditions[0], fmt.aggregate_label))
    rows = []
    for method in result.methods:
        cells = []
        for res, cond, _label in cols:
            top = res.best[cond]
            is_best = top == method
            bold = is_best or (
                top is not None
                and _shown_equal(res.summaries[cond][method], res.summaries[cond][top], fmt)
            )
            mark = fmt.marker if is_best and res.best_is_significant(cond) else ""
            cells.append(_Cell(res.summaries[cond][method], bold, mark))
        rows.append((_method_label(fmt, method), tuple(cells)))
    corner = result.name if fmt.corner is None else fmt.corner
    return _Layout(corner, tuple(label for _r, _c, label in cols), tuple(rows))


def _grid_layout(result: GridResult, fmt: TableFormat) -> _Layout:
    rows = []
    for r in result.rows:
        cells = []
        for c in result.cols:
            cell = (r, c)
            # a cell printed like a best cell of its own scope is bold too
            is_best = cell in result.best or any(
                _same_scope(result, b, cell)
                and _shown_equal(result.summaries[cell], result.summaries[b], fmt)
                for b in result.best
            )
            mark = NOT_WORSE_MARK if cell in result.marked and not is_best else ""
            cells.append(_Cell(result.summaries[cell], is_best, mark))
        rows.append((_method_label(fmt, r), tuple(cells)))
    corner = result.name if fmt.corner is None else fmt.corner
    return _Layout(corner, tuple(fmt.condition_labels.get(c, c) for c in result.cols), tuple(rows))


def _method_label(fmt: TableFormat, name: str) -> str:
    """The spec's label for a method; by default the table of methods' (hebbx/core/methods.py)
    for a stored key as the specs spell it ('baseline_a'), any other name unchanged."""
    if name in fmt.method_labels:
        return fmt.method_labels[name]
    entry = BY_KEY.get(name)
    return entry.label if entry else name


def _shown_equal(a: Summary, b: Summary, fmt: TableFormat) -> bool:
    return _num(a.mean, fmt.decimals) == _num(b.mean, fmt.decimals) and not math.isnan(a.mean)


def _same_scope(result: GridResult, a: tuple[str, str], b: tuple[str, str]) -> bool:
    return {"grid": True, "row": a[0] == b[0], "column": a[1] == b[1]}[result.scope]


def _layout(result: TableResult, fmt: TableFormat) -> _Layout:
    if isinstance(result, FamilyResult):
        return _family_layout(result, fmt)
    if isinstance(result, GridResult):
        return _grid_layout(result, fmt)
    raise TypeError(f"cannot render {type(result).__name__}: expected FamilyResult/GridResult")


# ----------------------------------------------------------------------------- footnotes


def _n_text(summaries: Sequence[Summary]) -> str:
    ns = sorted({s.n for s in summaries})
    return f"N={ns[0]}" if len(ns) == 1 else f"N={ns[0]}-{ns[-1]}"


def _correction_name(correction: str) -> str:
    return {"bonferroni": "Bonferroni", "holm": "Holm"}[correction]


def _test_name(welch: bool) -> str:
    return "Welch's" if welch else "Student's pooled-variance"


def _side(alternative: str, a: str = "a", b: str = "b") -> str:
    if alternative == "two-sided":
        return "two-sided"
    return f"one-sided, {a} {'>' if alternative == 'greater' else '<'} {b}"


def _best_side(result: TableResult) -> str:
    return _side(best_alternative(result.alternative, result.higher_is_better), "best", "other")


def family_text(tests: Sequence[PairTest]) -> str:
    """Each family's m: 'm=4 (table)', 'm=2 (a), m=2 (b)', 'm=3 for each test (alone)'."""
    sizes: dict[str, tuple[int, bool]] = {}
    for t in tests:
        sizes.setdefault(t.family, (t.m, t.alone))
    return (
        ", ".join(
            f"m={m} {'for each test ' if alone else ''}({name})"
            for name, (m, alone) in sizes.items()
        )
        or "m=0"
    )


def _family_note(result: FamilyResult, fmt: TableFormat, pm: str, alpha: str) -> str:
    cells = [s for c in result.conditions for s in result.summaries[c].values()]
    direction = "highest" if result.higher_is_better else "lowest"
    parts = [
        f"{f'Mean {pm} STD' if fmt.show_std else 'Mean'} over {_n_text(cells)} {fmt.unit} "
        "per cell.",
        f"Bold: {direction} mean per column.",
        f"{fmt.marker}: best significantly better than every other method "
        f"({_best_side(result)} {_test_name(result.welch)} t-test, "
        f"{_correction_name(result.correction)}-corrected, {family_text(result.best_tests)}, "
        f"{alpha}={result.alpha:g}).",
    ]
    agg = result.aggregate
    if fmt.show_aggregate and agg is not None:
        pooled = ", ".join(fmt.condition_labels.get(c, c) for c in agg.pooled_conditions)
        agg_cells = [s for c in agg.conditions for s in agg.summaries[c].values()]
        rule = (
            " (the paper's rule: m = the number of pooled conditions, each test alone)"
            if agg.family_rule == "paper"
            else ""
        )
        parts.append(
            f"{fmt.aggregate_label}: conditions {pooled} pooled per method "
            f"({_n_text(agg_cells)}), {family_text(agg.best_tests)}{rule}."
        )
    return " ".join(parts)


def _grid_note(result: GridResult, fmt: TableFormat, pm: str, alpha: str) -> str:
    where = {"grid": "of the grid", "row": "of each row", "column": "of each column"}
    direction = "highest" if result.higher_is_better else "lowest"
    stat = f"Mean {pm} STD" if fmt.show_std else "Mean"
    return (
        f"{stat} over {_n_text(list(result.summaries.values()))} {fmt.unit} per cell. "
        f"Bold: {direction} mean {where[result.scope]}. "
        f"{NOT_WORSE_MARK}: not significantly worse than that best cell "
        f"({_best_side(result)} {_test_name(result.welch)} t-test, "
        f"{_correction_name(result.correction)}-corrected, "
        f"m={result.m}, {alpha}={result.alpha:g})."
    )


def _note(result: TableResult, fmt: TableFormat, pm: str, alpha: str) -> str:
    if isinstance(result, FamilyResult):
        note = _family_note(result, fmt, pm, alpha)
    else:
        note = _grid_note(result, fmt, pm, alpha)
    return f"{note} {fmt.left_out}" if fmt.left_out else note


# ----------------------------------------------------------------------------- numbers


def _num(x: float, decimals: int) -> str:
    return "n/a" if math.isnan(x) else f"{x:.{decimals}f}"


# ----------------------------------------------------------------------------- details


@dataclass(frozen=True)
class DetailSection:
    """One table of the details: a title, a header and rows of text."""

    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


def _g4(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.4g}"


def _p(p: float) -> str:
    return "nan" if p != p else (f"{p:.1e}" if p < 1e-3 else f"{p:.3f}")


def _ci(low: float, high: float) -> str:
    return f"[{_g4(low)}, {_g4(high)}]"


def test_groups(result: TableResult) -> list[tuple[str, tuple[PairTest, ...]]]:
    """(name, tests) of every set of tests behind a table, in print order."""
    if isinstance(result, FamilyResult):
        groups = [
            ("reference vs others", result.reference_tests),
            ("best vs others", result.best_tests),
        ]
        if result.aggregate is not None:
            groups += [
                ("aggregate: reference vs others", result.aggregate.reference_tests),
                ("aggregate: best vs others", result.aggregate.best_tests),
            ]
        return [(name, tests) for name, tests in groups if tests]
    tests = tuple(result.tests.values())
    return [("each cell vs the best of its scope", tests)] if tests else []


def _cells(result: TableResult) -> list[tuple[str, str, Summary]]:
    if isinstance(result, FamilyResult):
        cells = [(m, c, result.summaries[c][m]) for c in result.conditions for m in result.methods]
        if result.aggregate is not None:
            agg = result.aggregate
            cells += [(m, c, agg.summaries[c][m]) for c in agg.conditions for m in agg.methods]
        return cells
    return [(r, c, result.summaries[(r, c)]) for r in result.rows for c in result.cols]


def detail_sections(result: TableResult, fmt: TableFormat | None = None) -> list[DetailSection]:
    """The cells (n, mean, std, t CI) and every set of tests, each titled with its test,
    its alternative and the m of each of its families."""
    fmt = fmt or TableFormat()
    first = "method" if isinstance(result, FamilyResult) else "row"
    second = "condition" if isinstance(result, FamilyResult) else "col"
    confidence = next((s.confidence for _a, _b, s in _cells(result)), 0.95)
    level = f"{confidence * 100:g}%"
    sections = [
        DetailSection(
            f"{result.name}: cells (n = {fmt.unit}; {level} CI from the t distribution)",
            (first, second, f"n ({fmt.unit})", "mean", "std", "CI low", "CI high"),
            tuple(
                (a, b, str(s.n), _g4(s.mean), _g4(s.std), _g4(s.ci_low), _g4(s.ci_high))
                for a, b, s in _cells(result)
            ),
        )
    ]
    adj = {"bonferroni": "bonf", "holm": "holm"}[result.correction]
    for name, tests in test_groups(result):
        comp = tests[0].comparison
        title = (
            f"{result.name}: {name} ({_side(comp.alternative)} t-tests, Student and "
            f"Welch; p adjusted ({result.correction}) over {family_text(tests)}; "
            f"significance from {_test_name(result.welch)} p; {level} CIs: a - b "
            f"(Student, Welch), Hedges' g ({comp.g_ci_method or 'noncentral t'}))"
        )
        rows = []
        for t in tests:
            c = t.comparison
            rows.append(
                (
                    t.condition,
                    f"{t.a} vs {t.b}",
                    _g4(c.mean_diff),
                    _ci(c.student.ci_low, c.student.ci_high),
                    f"{c.student.statistic:.3g}",
                    f"{c.student.df:.0f}",
                    _p(c.student.pvalue),
                    _p(t.adjusted(result.correction)),
                    _ci(c.welch.ci_low, c.welch.ci_high),
                    f"{c.welch.df:.1f}",
                    _p(c.welch.pvalue),
                    _p(t.adjusted(result.correction, welch=True)),
                    f"{c.hedges_g:.3g}",
                    _ci(c.g_ci_low, c.g_ci_high),
                )
            )
        sections.append(
            DetailSection(
                title,
                (
                    "cond",
                    "a vs b",
                    "a - b",
                    "CI Student",
                    "t",
                    "df",
                    "p",
                    f"p {adj}",
                    "CI Welch",
                    "Welch df",
                    "Welch p",
                    f"W {adj}",
                    "g",
                    "g CI",
                ),
                tuple(rows),
            )
        )
    return sections


def to_markdown_details(result: TableResult, fmt: TableFormat | None = None) -> str:
    """The details (cells and every test) as Markdown tables, each under its title."""
    out = []
    for sec in detail_sections(result, fmt):
        out += [f"**{_md_escape(sec.title)}**", ""]
        out += markdown_table(
            [_md_escape(h) for h in sec.header],
            [[_md_escape(v) for v in row] for row in sec.rows],
            [":---" if i < 2 else "---:" for i in range(len(sec.header))],
        )
        out.append("")
    return "\n".join(out)


def to_latex_details(result: TableResult, fmt: TableFormat | None = None) -> str:
    """The details as plain ``tabular``s, each after its title."""
    out = []
    for sec in detail_sections(result, fmt):
        out += [
            r"\par{\footnotesize " + latex_escape(sec.title) + "}",
            r"\begin{tabular}{ll" + "r" * (len(sec.header) - 2) + "}",
            r"\hline",
            " & ".join(latex_escape(h) for h in sec.header) + r" \\",
            r"\hline",
        ]
        out += [" & ".join(latex_escape(v) for v in row) + r" \\" for row in sec.rows]
        out += [r"\hline", r"\end{tabular}", ""]
    return "\n".join(out)


def _value_parts(cell: _Cell, fmt: TableFormat) -> tuple[str, str | None]:
    mean = _num(cell.summary.mean, fmt.decimals)
    std = _num(cell.summary.std, fmt.decimals) if fmt.show_std else None
    return mean, std


# ----------------------------------------------------------------------------- rich


def to_rich(result: TableResult, fmt: TableFormat | None = None) -> Table:
    """A rich Table for the terminal (caption = footnote)."""
    fmt = fmt or TableFormat()
    lay = _layout(result, fmt)
    table = Table(caption=_note(result, fmt, "±", "alpha"), caption_justify="left")
    table.add_column(Text(lay.corner), justify="left")
    for col in lay.columns:
        table.add_column(Text(col), justify="right")
    for label, cells in lay.rows:
        texts = [Text(label)]
        for cell in cells:
            mean, std = _value_parts(cell, fmt)
            body = mean if std is None else f"{mean} ± {std}"
            text = Text(body, style="bold" if cell.bold else "")
            if cell.marker:
                text.append(cell.marker)
            texts.append(text)
        table.add_row(*texts)
    return table


def details_to_rich(result: TableResult, fmt: TableFormat | None = None) -> list[Table]:
    """The details for the terminal: n, mean, std and CI of every cell, then every test
    behind the table, one rich table per set of tests (titled with each family's m), with
    the CIs of the mean difference and of Hedges' g."""
    from rich import box

    out = []
    for section in detail_sections(result, fmt):
        table = Table(title=section.title, title_justify="left", box=box.SIMPLE, pad_edge=False)
        for i, col in enumerate(section.header):
            table.add_column(col, justify="left" if i < 2 else "right")
        for row in section.rows:
            table.add_row(*row)
        out.append(table)
    return out


# ----------------------------------------------------------------------------- markdown


def md_escape(text: str) -> str:
    """Plain text as Markdown that shows it as written (in a table cell too)."""
    out = text.replace("\\", "\\\\")
    for ch in "|*_`":
        out = out.replace(ch, "\\" + ch)
    return out


_md_escape = md_escape


def markdown_table(
    header: Sequence[str], rows: Sequence[Sequence[str]], align: Sequence[str] | None = None
) -> list[str]:
    """The lines of a GitHub-flavoured Markdown table; the one writer of them in hebbx.
    Cells are Markdown already (pass plain text through md_escape); ``align`` gives each
    column's ":---", "---:" or "---" (default "---")."""
    align = align or ["---"] * len(header)
    return [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(align) + "|",
        *("| " + " | ".join(row) + " |" for row in rows),
    ]


def to_markdown(result: TableResult, fmt: TableFormat | None = None) -> str:
    """A GitHub-flavoured Markdown table followed by its footnote paragraph."""
    fmt = fmt or TableFormat()
    lay = _layout(result, fmt)
    header = [_md_escape(lay.corner), *(_md_escape(c) for c in lay.columns)]
    rows = []
    for label, cells in lay.rows:
        rendered = [_md_escape(label)]
        for cell in cells:
            mean, std = _value_parts(cell, fmt)
            body = mean if std is None else f"{mean} ± {std}"
            if cell.bold:
                body = f"**{body}**"
            rendered.append(body + _md_escape(cell.marker))
        rows.append(rendered)
    lines = markdown_table(header, rows, [":---", *["---:"] * len(lay.columns)])
    lines += ["", _md_escape(_note(result, fmt, "±", "alpha"))]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- latex

_LATEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "±": r"$\pm$",
    "†": r"$^{\dagger}$",
    "<": r"$<$",
    ">": r"$>$",
}


def latex_escape(text: str) -> str:
    """Escape LaTeX's special characters in plain text (labels, footnotes)."""
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in text)


def _latex_marker(marker: str) -> str:
    if not marker:
        return ""
    if marker == NOT_WORSE_MARK:
        return r"^{\dagger}"
    return "^{" + "".join("\\" + ch if ch in "&%$#_{}" else ch for ch in marker) + "}"


def to_latex(result: TableResult, fmt: TableFormat | None = None) -> str:
    """A plain ``tabular`` (no booktabs) and a footnote line after it."""
    fmt = fmt or TableFormat()
    lay = _layout(result, fmt)
    lines = [r"\begin{tabular}{l" + "c" * len(lay.columns) + "}", r"\hline"]
    header = [latex_escape(lay.corner), *(latex_escape(c) for c in lay.columns)]
    lines += [" & ".join(header) + r" \\", r"\hline"]
    for label, cells in lay.rows:
        rendered = [latex_escape(label)]
        for cell in cells:
            mean, std = _value_parts(cell, fmt)
            body = mean if std is None else rf"{mean} \pm {std}"
            if cell.bold:
                body = rf"\mathbf{{{body}}}"
            rendered.append(f"${body}{_latex_marker(cell.marker)}$")
        lines.append(" & ".join(rendered) + r" \\")
    lines += [r"\hline", r"\end{tabular}"]
    note = latex_escape(_note(result, fmt, "±", "alpha")).replace("alpha=", r"$\alpha$=")
    lines.append(r"\par{\footnotesize " + note + "}")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- files


def write_tables(
    result: TableResult, out_dir: str | os.PathLike[str], stem: str, fmt: TableFormat | None = None
) -> tuple[Path, Path]:
    """Write ``<stem>.md`` and ``<stem>.tex`` into out_dir (created), each atomically."""
    return _write_pair(out_dir, stem, to_markdown(result, fmt), to_latex(result, fmt))


def write_details(
    result: TableResult, out_dir: str | os.PathLike[str], stem: str, fmt: TableFormat | None = None
) -> tuple[Path, Path]:
    """Write ``<stem>.details.md`` and ``<stem>.details.tex`` (cells and every test)."""
    md, tex = to_markdown_details(result, fmt), to_latex_details(result, fmt)
    return _write_pair(out_dir, f"{stem}.details", md, tex)


def _write_pair(
    out_dir: str | os.PathLike[str], stem: str, markdown: str, latex: str
) -> tuple[Path, Path]:
    # each file atomically: readers never see a half-written table
    _check_stem(stem)
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    md, tex = directory / f"{stem}.md", directory / f"{stem}.tex"
    atomic_write_text(md, markdown)
    atomic_write_text(tex, latex)
    return md, tex


def _check_stem(stem: str) -> None:
    if not stem or os.sep in stem or (os.altsep and os.altsep in stem):
        raise ValueError(f"stem must be a plain file name, got '{stem}'")


def remove_tables(out_dir: str | os.PathLike[str], stem: str) -> list[Path]:
    """Delete the files ``write_tables`` / ``write_details`` wrote for ``stem`` (a table
    that can no longer be computed must not be left behind stale); -> those removed."""
    _check_stem(stem)
    removed = []
    for suffix in (".md", ".tex", ".details.md", ".details.tex"):
        path = Path(out_dir) / f"{stem}{suffix}"
        if path.is_file():
            path.unlink()
            removed.append(path)
    return removed
