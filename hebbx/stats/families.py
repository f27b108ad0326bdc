"""Families of comparisons, the analysis behind the paper's Scalability and Flexibility
tables: per condition, every method against a reference or the best, corrected over the
family (`analyse_family`), conditions pooled (`pool`) and the aggregate over them."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal, TypeVar

import numpy as np

from hebbx.stats.corrections import Correction, bonferroni, check_correction, holm
from hebbx.stats.groups import _is_grouped, _ordered, group_values
from hebbx.stats.samples import (
    Alternative,
    Comparison,
    Summary,
    TestKind,
    _check_alternative,
    compare,
    describe,
)

Key = TypeVar("Key")
FamilyRule = Literal["tests", "paper"]
AGGREGATE = "aggregate"


@dataclass(frozen=True)
class PairTest:
    """One corrected comparison ``a`` vs ``b`` in ``condition`` (a is the reference or the
    best method). p-values are Student's (the paper's test) adjusted over ``family`` of
    size ``m``; Welch's raw and adjusted p are kept beside them. ``alone``: the test was
    adjusted by itself with m (the paper's rule for pooled tests, ``family_rule="paper"``),
    not together with the other tests of its family."""

    condition: str
    a: str
    b: str
    comparison: Comparison
    family: str
    m: int
    p_bonferroni: float
    p_holm: float
    p_welch_bonferroni: float
    p_welch_holm: float
    alone: bool = False

    def adjusted(self, correction: Correction = "bonferroni", welch: bool = False) -> float:
        if correction == "bonferroni":
            return self.p_welch_bonferroni if welch else self.p_bonferroni
        check_correction(correction)
        return self.p_welch_holm if welch else self.p_holm

    def a_significantly_better(
        self,
        alpha: float,
        correction: Correction = "bonferroni",
        higher_is_better: bool = True,
        welch: bool = False,
    ) -> bool:
        p = self.adjusted(correction, welch)
        if math.isnan(p) or p > alpha:
            return False
        diff = self.comparison.mean_diff
        return diff > 0 if higher_is_better else diff < 0


@dataclass(frozen=True)
class FamilyResult:
    """Everything a paper-style table needs.

    summaries[condition][method] -> Summary. ``reference_tests``: reference vs each other
    method per condition; ``best_tests``: the best method vs each other method per condition;
    each set is corrected over its own family (default: all its tests in the table).
    ``aggregate`` (optional) is a one-condition FamilyResult over the pooled conditions.
    ``test_kind``: whose p-values decide significance (the marker), "student" or "welch".
    ``alternative``: that of the reference tests; the best-vs-others tests are one-sided
    towards "better" whenever it is not "two-sided".
    ``best_tied[condition]``: every method whose mean equals the best's (the best first).
    ``family_rule``: "tests" (m = the tests of a family, or the declared size) or "paper"
    (each aggregate test adjusted alone with m = the number of pooled conditions).
    """

    name: str
    methods: tuple[str, ...]
    conditions: tuple[str, ...]
    reference: str | None
    alpha: float
    higher_is_better: bool
    correction: Correction
    summaries: Mapping[str, Mapping[str, Summary]]
    best: Mapping[str, str | None]
    reference_tests: tuple[PairTest, ...]
    best_tests: tuple[PairTest, ...]
    aggregate: FamilyResult | None = None
    pooled_conditions: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default=())
    test_kind: TestKind = "student"
    alternative: Alternative = "two-sided"
    best_tied: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    family_rule: FamilyRule = "tests"

    @property
    def welch(self) -> bool:
        return self.test_kind == "welch"

    def test(self, condition: str, a: str, b: str) -> PairTest:
        """The stored test of a vs b in condition (reference or best tests)."""
        for t in (*self.reference_tests, *self.best_tests):
            if (t.condition, t.a, t.b) == (str(condition), str(a), str(b)):
                return t
        raise KeyError(f"no test {a} vs {b} in condition {condition}")

    def best_significant_over(self, condition: str, other: str) -> bool:
        """Best method in condition significantly better than ``other`` after correction."""
        top = self.best[str(condition)]
        if top is None or top == str(other):
            return False
        return self.test(condition, top, other).a_significantly_better(
            self.alpha, self.correction, self.higher_is_better, self.welch
        )

    def best_is_significant(self, condition: str) -> bool:
        """Best significantly better than every other method (after correction)."""
        tests = [t for t in self.best_tests if t.condition == str(condition)]
        return bool(tests) and all(
            t.a_significantly_better(self.alpha, self.correction, self.higher_is_better, self.welch)
            for t in tests
        )


def _tied_best(
    candidates: Iterable[tuple[Key, Summary]], higher_is_better: bool
) -> tuple[Key, ...]:
    """Every candidate with the best finite mean, in the caller's order; the first is 'the'
    best (the one max/min would pick)."""
    finite = [(k, s.mean) for k, s in candidates if math.isfinite(s.mean)]
    if not finite:
        return ()
    top = (max if higher_is_better else min)(m for _k, m in finite)
    return tuple(k for k, m in finite if m == top)


def _check_family_rule(family_rule: str) -> None:
    if family_rule not in ("tests", "paper"):
        raise ValueError(f"unknown family_rule '{family_rule}' (use tests or paper)")


def best_alternative(alternative: Alternative, higher_is_better: bool) -> Alternative:
    """The alternative of the best-vs-others tests: one-sided towards better when one-sided
    tests are asked for, else two-sided."""
    _check_alternative(alternative)
    if alternative == "two-sided":
        return "two-sided"
    return "greater" if higher_is_better else "less"


def _correct(
    raw: list[tuple[str, str, str, Comparison]],
    family_of: Mapping[str, str],
    family_size: int | Mapping[str, int] | None,
    alone: bool = False,
) -> tuple[PairTest, ...]:
    """Adjust (condition, a, b, comparison) tuples family by family; keep input order.
    ``alone``: each test is adjusted by itself with its family's m, min(1, m p)."""
    by_family: dict[str, list[int]] = {}
    for i, (cond, _a, _b, _c) in enumerate(raw):
        by_family.setdefault(family_of[cond], []).append(i)
    out: list[PairTest | None] = [None] * len(raw)
    for fam, idx in by_family.items():
        if family_size is None:
            m = len(idx)
        elif isinstance(family_size, Mapping):
            m = int(family_size.get(fam, len(idx)))
        else:
            m = int(family_size)
        if m < len(idx) and not alone:
            raise ValueError(f"family '{fam}': declared size m={m} but it holds {len(idx)} tests")
        ps = np.array([raw[i][3].student.pvalue for i in idx])
        pw = np.array([raw[i][3].welch.pvalue for i in idx])
        if alone:
            pb = ph = np.minimum(1.0, ps * m)
            wb = wh = np.minimum(1.0, pw * m)
        else:
            pb, ph, wb, wh = bonferroni(ps, m), holm(ps, m), bonferroni(pw, m), holm(pw, m)
        for j, i in enumerate(idx):
            cond, a, b, comp = raw[i]
            out[i] = PairTest(
                cond,
                a,
                b,
                comp,
                fam,
                m,
                float(pb[j]),
                float(ph[j]),
                float(wb[j]),
                float(wh[j]),
                alone,
            )
    return tuple(t for t in out if t is not None)


def _check_test(test: str) -> None:
    if test not in ("student", "welch"):
        raise ValueError(f"unknown test '{test}' (use student or welch)")


def _layout(grouped, reference, methods, conditions, others, families):
    """The checked shape of an analysis: (values {condition: {method: array}}, conditions,
    methods, reference, the methods tested against it, {condition: its family})."""
    if not grouped:
        raise ValueError("no data: nothing to analyse")
    if not _is_grouped(grouped):
        raise ValueError("analyse_grouped expects {condition: {method: values}}")
    grouped = group_values(grouped, group_col="", member_col="")
    conds = _ordered(conditions, grouped.keys(), "conditions")
    seen_methods = (m for c in conds for m in grouped[c])
    meths = _ordered(methods, seen_methods, "methods")
    if not meths:
        raise ValueError("no methods in the data")
    missing = [f"{m}@{c}" for c in conds for m in meths if m not in grouped[c]]
    if missing:
        raise ValueError(f"no values for method@condition: {', '.join(missing)}")
    ref = None if reference is None else str(reference)
    if ref is not None and ref not in meths:
        raise ValueError(f"reference method '{ref}' not among methods {meths}")
    targets = tuple(m for m in meths if m != ref) if others is None else tuple(map(str, others))
    bad = [o for o in targets if o not in meths or o == ref]
    if bad:
        raise ValueError(f"others must be methods other than the reference: {', '.join(bad)}")
    family_of = {c: "table" for c in conds}
    if families is not None:
        unknown = [str(c) for c in families if str(c) not in family_of]
        if unknown:
            raise ValueError(f"families name unknown conditions: {', '.join(unknown)}")
        family_of.update({str(c): str(f) for c, f in families.items()})
    return grouped, conds, meths, ref, targets, family_of


def analyse_grouped(
    grouped: Mapping[str, Mapping[str, np.ndarray]],
    *,
    reference: str | None = None,
    methods: Sequence[str] | None = None,
    conditions: Sequence[Any] | None = None,
    others: Sequence[str] | None = None,
    families: Mapping[str, str] | None = None,
    family_size: int | Mapping[str, int] | None = None,
    best_family_size: int | Mapping[str, int] | None = None,
    higher_is_better: bool = True,
    alpha: float = 0.05,
    correction: Correction = "bonferroni",
    confidence: float = 0.95,
    alternative: Alternative = "two-sided",
    test: TestKind = "student",
    alone: bool = False,
    name: str = "",
) -> FamilyResult:
    """The family analysis on {condition: {method: values}} (no aggregate column).

    ``family_size`` declares m for the reference tests, ``best_family_size`` for the
    best-vs-others tests behind the table's marker; each defaults to its number of tests.
    ``alternative`` is that of the reference tests (a = the reference); the best tests are
    one-sided towards better when it is not two-sided. ``test``: whose p decides the marker.
    ``alone``: each test is adjusted by itself with the declared m (the paper's rule).
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    check_correction(correction)
    _check_test(test)
    if alone and (family_size is None or best_family_size is None):
        raise ValueError("alone: declare family_size and best_family_size (the m of each test)")
    grouped, conds, meths, ref, targets, family_of = _layout(
        grouped, reference, methods, conditions, others, families
    )
    best_alt = best_alternative(alternative, higher_is_better)
    summaries = {c: {m: describe(grouped[c][m], confidence) for m in meths} for c in conds}
    tied = {c: _tied_best(summaries[c].items(), higher_is_better) for c in conds}
    best = {c: (t[0] if t else None) for c, t in tied.items()}
    ref_raw = (
        []
        if ref is None
        else [
            (c, ref, o, compare(grouped[c][ref], grouped[c][o], alternative, confidence))
            for c in conds
            for o in targets
        ]
    )
    best_raw = [
        (c, top, o, compare(grouped[c][top], grouped[c][o], best_alt, confidence))
        for c in conds
        if (top := best[c]) is not None
        for o in meths
        if o != top
    ]
    notes = sorted(
        {f"{c}/{m}: {s.note}" for c in conds for m, s in summaries[c].items() if s.note}
        | {
            f"{cond}: {a} vs {b}: {comp.note}"
            for cond, a, b, comp in (*ref_raw, *best_raw)
            if comp.note
        }
    )
    return FamilyResult(
        name=name,
        methods=meths,
        conditions=conds,
        reference=ref,
        alpha=alpha,
        higher_is_better=higher_is_better,
        correction=correction,
        summaries=summaries,
        best=best,
        reference_tests=_correct(ref_raw, family_of, family_size, alone),
        best_tests=_correct(best_raw, family_of, best_family_size, alone),
        notes=tuple(notes),
        test_kind=test,
        alternative=alternative,
        best_tied=tied,
        family_rule="paper" if alone else "tests",
    )


def pool(
    grouped: Mapping[str, Mapping[str, np.ndarray]],
    conditions: Sequence[Any],
    methods: Sequence[str] | None = None,
) -> dict[str, np.ndarray]:
    """Concatenate each method's samples over ``conditions`` (the paper's pooled groups)."""
    conds = _ordered(conditions, grouped.keys(), "conditions")
    if not conds:
        raise ValueError("pool: no conditions given")
    meths = _ordered(methods, (m for c in conds for m in grouped[c]), "methods")
    missing = [f"{m}@{c}" for c in conds for m in meths if m not in grouped[c]]
    if missing:
        raise ValueError(f"pool: no values for method@condition: {', '.join(missing)}")
    return {m: np.concatenate([grouped[c][m] for c in conds]) for m in meths}


def aggregate(
    data: Any,
    *,
    conditions: Sequence[Any] | None = None,
    method_col: str = "method",
    condition_col: str = "condition",
    value_col: str = "value",
    label: str = AGGREGATE,
    family_size: int | None = None,
    best_family_size: int | None = None,
    family_rule: FamilyRule = "tests",
    **options: Any,
) -> FamilyResult:
    """Pool the given conditions (default: all) per method and test as one condition.

    3 conditions x 60 vs 3 x 60 gives Student df = 358; 6 x 60 vs 6 x 60 gives df = 718.
    The family is the aggregate tests alone (m = their number) unless ``family_size``
    (reference tests) / ``best_family_size`` (best-vs-others tests) say otherwise.
    ``family_rule="paper"``: each aggregate test is adjusted by itself with m = the number
    of pooled conditions (the paper's "p <= 0.01/alpha where alpha = 3, df = 358" for 3
    pooled conditions, alpha = 6, df = 718 for 6); it excludes the two sizes.
    ``options`` go to ``analyse_grouped`` (reference, methods, others, alpha, ...).
    """
    grouped = group_values(
        data, group_col=condition_col, member_col=method_col, value_col=value_col
    )
    conds = tuple(grouped) if conditions is None else tuple(str(c) for c in conditions)
    pooled = pool(grouped, conds, options.get("methods"))
    _check_family_rule(family_rule)
    alone = family_rule == "paper"
    if alone:
        if family_size is not None or best_family_size is not None:
            raise ValueError(
                "family_rule 'paper' sets m to the number of pooled conditions; "
                "do not also declare the aggregate family sizes"
            )
        family_size = best_family_size = len(conds)
    result = analyse_grouped(
        {label: pooled},
        family_size=family_size,
        best_family_size=best_family_size,
        families={label: AGGREGATE},
        alone=alone,
        **options,
    )
    return replace(result, pooled_conditions=conds)


def analyse_family(
    data: Any,
    *,
    reference: str | None = None,
    methods: Sequence[str] | None = None,
    conditions: Sequence[Any] | None = None,
    others: Sequence[str] | None = None,
    method_col: str = "method",
    condition_col: str = "condition",
    value_col: str = "value",
    families: Mapping[str, str] | None = None,
    family_size: int | Mapping[str, int] | None = None,
    best_family_size: int | Mapping[str, int] | None = None,
    aggregate_conditions: Sequence[Any] | Literal["all"] | None = None,
    aggregate_family_size: int | None = None,
    aggregate_best_family_size: int | None = None,
    family_rule: FamilyRule = "tests",
    higher_is_better: bool = True,
    alpha: float = 0.05,
    correction: Correction = "bonferroni",
    confidence: float = 0.95,
    alternative: Alternative = "two-sided",
    test: TestKind = "student",
    name: str = "",
) -> FamilyResult:
    """Per-condition summaries and corrected tests for one paper-style table.

    data: long-form rows (pyarrow Table, dict of columns, list of records) with
    method / condition / value columns, or {condition: {method: values}}.
    reference: the method tested against each of ``others`` (default: all other methods).
    Family: by default every test of the table (conditions x others); ``families`` maps
    condition -> family name to split it, ``family_size`` (int, or family -> int) declares
    m of the reference tests explicitly (e.g. the paper's alpha/3: 3 perturbed conditions,
    reference vs Baseline); ``best_family_size`` does the same for the best-vs-others tests
    behind the table's bold marker (default: conditions x (methods - 1)).
    aggregate_conditions: pool these conditions ("all" = every condition) per method into an
    aggregate column with its own family (``aggregate_family_size`` for the reference tests,
    e.g. 6 for the paper's alpha/6; ``aggregate_best_family_size`` for the marker), or,
    with ``family_rule="paper"``, each aggregate test adjusted alone with m = the number of
    pooled conditions (the paper's alpha/3 per aggregate, alpha/6 for 6 pooled conditions).
    alternative: "two-sided", "greater" or "less" for the reference tests (reference vs
    other); the best-vs-others tests are then one-sided towards better.
    test: "student" (default, the paper's) or "welch" decides the marker.
    """
    grouped = group_values(
        data, group_col=condition_col, member_col=method_col, value_col=value_col
    )
    _check_family_rule(family_rule)
    if family_rule == "paper" and aggregate_conditions is None:
        raise ValueError(
            "family_rule 'paper' sets the m of the aggregate tests: give aggregate_conditions"
        )
    common = dict(
        reference=reference,
        methods=methods,
        others=others,
        higher_is_better=higher_is_better,
        alpha=alpha,
        correction=correction,
        confidence=confidence,
        alternative=alternative,
        test=test,
        name=name,
    )
    result = analyse_grouped(
        grouped,
        conditions=conditions,
        families=families,
        family_size=family_size,
        best_family_size=best_family_size,
        **common,
    )
    if aggregate_conditions is None:
        return result
    pooled_conds = (
        result.conditions
        if aggregate_conditions == "all"
        else tuple(str(c) for c in aggregate_conditions)
    )
    agg = aggregate(
        {c: grouped[c] for c in _ordered(pooled_conds, grouped, "conditions")},
        family_size=aggregate_family_size,
        best_family_size=aggregate_best_family_size,
        family_rule=family_rule,
        **common,
    )
    return replace(result, aggregate=agg, notes=result.notes + agg.notes, family_rule=family_rule)
