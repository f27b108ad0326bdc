"""Render hebbx.stats results like the paper's tables: terminal (rich), Markdown, LaTeX.

Family tables (FamilyResult): methods as rows, conditions as columns, cells "mean ± std",
the best cell per column in bold, with ``*`` when the best is significantly better than
every other method after the result's correction, an optional aggregate column, and a
footnote stating test, correction, family size m and alpha.

Grid tables (GridResult, e.g. Baseline-A ratios x r_dist): the best cell in bold, ``†`` on
cells not significantly worse than the best.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rich.table import Table
from rich.text import Text

from hebbx.atomic import atomic_write_text
from hebbx.stats import FamilyResult, GridResult, Summary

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
        (result, c, fmt.condition_labels.get(c, c)) for c in result.conditions]
    if fmt.show_aggregate and result.aggregate is not None:
        cols.append((result.aggregate, result.aggregate.conditions[0], fmt.aggregate_label))
    rows = []
    for method in result.methods:
        cells = []
        for res, cond, _label in cols:
            is_best = res.best[cond] == method
            mark = fmt.marker if is_best and res.best_is_significant(cond) else ""
            cells.append(_Cell(res.summaries[cond][method], is_best, mark))
        rows.append((fmt.method_labels.get(method, method), tuple(cells)))
    corner = result.name if fmt.corner is None else fmt.corner
    return _Layout(corner, tuple(label for _r, _c, label in cols), tuple(rows))


def _grid_layout(result: GridResult, fmt: TableFormat) -> _Layout:
    rows = []
    for r in result.rows:
        cells = []
        for c in result.cols:
            cell = (r, c)
            is_best = cell in result.best
            mark = NOT_WORSE_MARK if cell in result.marked and not is_best else ""
            cells.append(_Cell(result.summaries[cell], is_best, mark))
        rows.append((fmt.method_labels.get(r, r), tuple(cells)))
    corner = result.name if fmt.corner is None else fmt.corner
    return _Layout(corner, tuple(fmt.condition_labels.get(c, c) for c in result.cols),
                   tuple(rows))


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


def _family_note(result: FamilyResult, fmt: TableFormat, pm: str, alpha: str) -> str:
    cells = [s for c in result.conditions for s in result.summaries[c].values()]
    direction = "highest" if result.higher_is_better else "lowest"
    sizes = {t.family: t.m for t in result.best_tests}
    families = ", ".join(f"m={m} ({name})" for name, m in sizes.items()) or "m=0"
    parts = [
        f"{f'Mean {pm} STD' if fmt.show_std else 'Mean'} over {_n_text(cells)} runs per cell.",
        f"Bold: {direction} mean per column.",
        f"{fmt.marker}: best significantly better than every other method "
        f"(two-sided Student's pooled-variance t-test, {_correction_name(result.correction)}-"
        f"corrected, {families}, {alpha}={result.alpha:g}).",
    ]
    agg = result.aggregate
    if fmt.show_aggregate and agg is not None:
        agg_m = {t.m for t in agg.best_tests}
        pooled = ", ".join(fmt.condition_labels.get(c, c) for c in agg.pooled_conditions)
        parts.append(f"{fmt.aggregate_label}: conditions {pooled} pooled per method, "
                     f"m={max(agg_m) if agg_m else 0}.")
    return " ".join(parts)


def _grid_note(result: GridResult, fmt: TableFormat, pm: str, alpha: str) -> str:
    where = {"grid": "of the grid", "row": "of each row", "column": "of each column"}
    direction = "highest" if result.higher_is_better else "lowest"
    stat = f"Mean {pm} STD" if fmt.show_std else "Mean"
    return (f"{stat} over {_n_text(list(result.summaries.values()))} runs per cell. "
            f"Bold: {direction} mean {where[result.scope]}. "
            f"{NOT_WORSE_MARK}: not significantly worse than that best cell (two-sided "
            f"Student's pooled-variance t-test, {_correction_name(result.correction)}-corrected, "
            f"m={result.m}, {alpha}={result.alpha:g}).")


def _note(result: TableResult, fmt: TableFormat, pm: str, alpha: str) -> str:
    if isinstance(result, FamilyResult):
        return _family_note(result, fmt, pm, alpha)
    return _grid_note(result, fmt, pm, alpha)


# ----------------------------------------------------------------------------- numbers


def _num(x: float, decimals: int) -> str:
    return "n/a" if math.isnan(x) else f"{x:.{decimals}f}"


def _value_parts(cell: _Cell, fmt: TableFormat) -> tuple[str, str | None]:
    mean = _num(cell.summary.mean, fmt.decimals)
    std = _num(cell.summary.std, fmt.decimals) if fmt.show_std else None
    return mean, std


# ----------------------------------------------------------------------------- rich


def to_rich(result: TableResult, fmt: TableFormat | None = None) -> Table:
    """A rich Table for the terminal (caption = footnote)."""
    fmt = fmt or TableFormat()
    lay = _layout(result, fmt)
    table = Table(caption=_note(result, fmt, "±", "alpha"),
                  caption_justify="left")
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


# ----------------------------------------------------------------------------- markdown


def _md_escape(text: str) -> str:
    out = text.replace("\\", "\\\\")
    for ch in "|*_`":
        out = out.replace(ch, "\\" + ch)
    return out


def to_markdown(result: TableResult, fmt: TableFormat | None = None) -> str:
    """A GitHub-flavoured Markdown table followed by its footnote paragraph."""
    fmt = fmt or TableFormat()
    lay = _layout(result, fmt)
    header = [_md_escape(lay.corner), *(_md_escape(c) for c in lay.columns)]
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join([":---", *["---:"] * len(lay.columns)]) + "|"]
    for label, cells in lay.rows:
        rendered = [_md_escape(label)]
        for cell in cells:
            mean, std = _value_parts(cell, fmt)
            body = mean if std is None else f"{mean} ± {std}"
            if cell.bold:
                body = f"**{body}**"
            rendered.append(body + _md_escape(cell.marker))
        lines.append("| " + " | ".join(rendered) + " |")
    lines += ["", _md_escape(_note(result, fmt, "±", "alpha"))]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- latex

_LATEX_SPECIAL = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
    "±": r"$\pm$", "†": r"$^{\dagger}$",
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


def _write_atomic(path: Path, text: str) -> None:
    # Readers never see a half-written table.
    atomic_write_text(path, text)


def write_tables(result: TableResult, out_dir: str | os.PathLike[str], stem: str,
                 fmt: TableFormat | None = None) -> tuple[Path, Path]:
    """Write ``<stem>.md`` and ``<stem>.tex`` into out_dir (created), each atomically."""
    if not stem or os.sep in stem or (os.altsep and os.altsep in stem):
        raise ValueError(f"stem must be a plain file name, got '{stem}'")
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    md, tex = directory / f"{stem}.md", directory / f"{stem}.tex"
    _write_atomic(md, to_markdown(result, fmt))
    _write_atomic(tex, to_latex(result, fmt))
    return md, tex
