"""2-D grids of conditions (rows x columns, e.g. the Flexibility table's arenas and
swarm sizes): every cell compared with the best of its scope, corrected over the grid."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from hebbx.stats.corrections import Correction, check_correction
from hebbx.stats.families import (
    PairTest,
    _check_test,
    _correct,
    _tied_best,
    best_alternative,
)
from hebbx.stats.groups import _ordered, group_values
from hebbx.stats.samples import (
    Alternative,
    Summary,
    TestKind,
    compare,
    describe,
)

GridScope = Literal["grid", "row", "column"]


@dataclass(frozen=True)
class GridResult:
    """rows x cols of Summaries; every cell compared with the best cell of its scope
    (whole grid, its row or its column), corrected over all those comparisons in the grid.
    ``best``: the best cell of each scope and every cell tied with it (equal mean);
    ``marked`` = best cells plus cells not significantly worse than their best.
    ``test_kind``: whose p decides "not significantly worse"; ``alternative`` not two-sided:
    the tests are one-sided (the best better than the cell)."""

    name: str
    rows: tuple[str, ...]
    cols: tuple[str, ...]
    scope: GridScope
    alpha: float
    higher_is_better: bool
    correction: Correction
    summaries: Mapping[tuple[str, str], Summary]
    best: frozenset[tuple[str, str]]
    tests: Mapping[tuple[str, str], PairTest]
    marked: frozenset[tuple[str, str]]
    m: int
    notes: tuple[str, ...] = ()
    test_kind: TestKind = "student"
    alternative: Alternative = "two-sided"

    @property
    def welch(self) -> bool:
        return self.test_kind == "welch"


def analyse_grid(
    data: Any,
    *,
    row_col: str = "row",
    col_col: str = "col",
    value_col: str = "value",
    rows: Sequence[Any] | None = None,
    cols: Sequence[Any] | None = None,
    scope: GridScope = "grid",
    higher_is_better: bool = True,
    alpha: float = 0.05,
    correction: Correction = "bonferroni",
    family_size: int | None = None,
    confidence: float = 0.95,
    alternative: Alternative = "two-sided",
    test: TestKind = "student",
    name: str = "",
) -> GridResult:
    """Grid of samples (long form, {row: {col: values}} or {(row, col): values}) ->
    best cell(s) and the cells not significantly worse (Student test vs best, or Welch's
    with ``test="welch"``; two-sided, or one-sided towards better when ``alternative`` is
    not two-sided; adjusted over every comparison in the grid; m = family_size or their
    number)."""
    if scope not in ("grid", "row", "column"):
        raise ValueError(f"unknown scope '{scope}' (use grid, row or column)")
    check_correction(correction)
    _check_test(test)
    best_alt = best_alternative(alternative, higher_is_better)
    if isinstance(data, Mapping) and data and all(isinstance(k, tuple) for k in data):
        nested: dict[str, dict[str, Any]] = {}
        for (r, c), v in data.items():
            nested.setdefault(str(r), {})[str(c)] = v
        data = nested
    grouped = group_values(data, group_col=row_col, member_col=col_col, value_col=value_col)
    rr = _ordered(rows, grouped.keys(), "rows")
    cc = _ordered(cols, (c for r in rr for c in grouped[r]), "columns")
    missing = [f"({r}, {c})" for r in rr for c in cc if c not in grouped[r]]
    if missing:
        raise ValueError(f"grid cells without values: {', '.join(missing)}")
    cells = [(r, c) for r in rr for c in cc]
    summaries = {cell: describe(grouped[cell[0]][cell[1]], confidence) for cell in cells}

    def scope_key(cell: tuple[str, str]) -> str:
        return {"grid": "grid", "row": cell[0], "column": cell[1]}[scope]

    scopes: dict[str, list[tuple[str, str]]] = {}
    for cell in cells:
        scopes.setdefault(scope_key(cell), []).append(cell)
    best_of: dict[str, tuple[str, str]] = {}
    tied: set[tuple[str, str]] = set()
    for key, members in scopes.items():
        picks = _tied_best(((cell, summaries[cell]) for cell in members), higher_is_better)
        if picks:
            best_of[key] = picks[0]
            tied.update(picks)
    compared = [cell for cell in cells if best_of.get(scope_key(cell)) not in (None, cell)]
    raw = []
    for cell in compared:
        top = best_of[scope_key(cell)]
        comp = compare(grouped[top[0]][top[1]], grouped[cell[0]][cell[1]], best_alt, confidence)
        raw.append((f"{cell[0]}|{cell[1]}", f"{top[0]}|{top[1]}", f"{cell[0]}|{cell[1]}", comp))
    corrected = _correct(raw, {t[0]: "grid" for t in raw}, family_size)
    tests = dict(zip(compared, corrected, strict=True))
    best = frozenset(tied)
    not_worse = {
        cell
        for cell, t in tests.items()
        if not t.a_significantly_better(alpha, correction, higher_is_better, test == "welch")
    }
    m = corrected[0].m if corrected else 0
    notes = tuple(
        sorted(
            {f"{r}/{c}: {s.note}" for (r, c), s in summaries.items() if s.note}
            | {f"{t.b} vs best {t.a}: {t.comparison.note}" for t in corrected if t.comparison.note}
        )
    )
    return GridResult(
        name,
        rr,
        cc,
        scope,
        alpha,
        higher_is_better,
        correction,
        summaries,
        best,
        tests,
        frozenset(best | not_worse),
        m,
        notes,
        test,
        alternative,
    )
