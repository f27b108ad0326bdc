"""Statistics for hebbx result tables: summaries, two-sample t-tests, multiple-comparison
corrections, and the family-level analysis behind the paper's Scalability / Flexibility tables.

Pure functions over numpy arrays; nothing else from hebbx is imported.

The paper reports "mean +- STD" (sample std, ddof=1), two-sample t-tests with df = 358 / 718
for pooled groups (Student's pooled-variance test on 3 x 60 vs 3 x 60 and 6 x 60 vs 6 x 60
samples) and a Bonferroni correction over the comparisons of a family (alpha / m). Welch's
test is reported beside Student's because the groups' variances differ a lot in the paper.

Conventions:
- condition and method labels are normalised to ``str`` (swarm size 10 becomes "10");
- a hypothesis is rejected when the adjusted p-value is <= alpha (the paper writes p <= .../m);
- p-values are two-sided.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal, TypeVar

import numpy as np
import scipy.stats

Correction = Literal["bonferroni", "holm"]
GridScope = Literal["grid", "row", "column"]
AGGREGATE = "aggregate"


# ----------------------------------------------------------------------------- summaries


@dataclass(frozen=True)
class Summary:
    """Descriptive statistics of one sample. std is the sample std (ddof=1)."""

    n: int
    mean: float
    std: float
    sem: float
    ci_low: float
    ci_high: float
    min: float
    max: float
    confidence: float = 0.95
    note: str = ""


def _as_sample(values: Iterable[float] | np.ndarray, what: str = "values") -> np.ndarray:
    arr = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=float)
    arr = arr.reshape(-1)
    if arr.size == 0:
        raise ValueError(f"{what}: empty sample (need at least one value)")
    if not np.all(np.isfinite(arr)):
        bad = int(np.sum(~np.isfinite(arr)))
        raise ValueError(f"{what}: {bad} non-finite value(s) (NaN/inf) in the sample")
    return arr


def describe(values: Iterable[float] | np.ndarray, confidence: float = 0.95) -> Summary:
    """n, mean, sample std (ddof=1), sem, t-distribution CI, min, max.

    n == 1 gives nan std/sem/CI with a note; an empty or non-finite sample raises ValueError.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    x = _as_sample(values)
    n = int(x.size)
    mean = float(np.mean(x))
    if n < 2:
        nan = math.nan
        return Summary(n, mean, nan, nan, nan, nan, float(x.min()), float(x.max()), confidence,
                       note="n < 2: std, sem and CI undefined")
    std = float(np.std(x, ddof=1))
    sem = std / math.sqrt(n)
    half = float(scipy.stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * sem
    return Summary(n, mean, std, sem, mean - half, mean + half, float(x.min()), float(x.max()),
                   confidence)


# ----------------------------------------------------------------------------- two samples


@dataclass(frozen=True)
class TTest:
    """One t-test: statistic, degrees of freedom, two-sided p-value."""

    statistic: float
    df: float
    pvalue: float


@dataclass(frozen=True)
class Comparison:
    """a versus b. mean_diff, statistics and effect sizes are signed as a - b."""

    n_a: int
    n_b: int
    mean_a: float
    mean_b: float
    mean_diff: float
    student: TTest
    welch: TTest
    cohen_d: float
    hedges_g: float
    note: str = ""


def _hedges_correction(df: float) -> float:
    # Exact small-sample factor J(df) = Gamma(df/2) / (sqrt(df/2) Gamma((df-1)/2)), Hedges 1981;
    # ~ 1 - 3 / (4 df - 1).
    return math.exp(math.lgamma(df / 2.0) - math.lgamma((df - 1.0) / 2.0)) / math.sqrt(df / 2.0)


def compare(a: Iterable[float] | np.ndarray, b: Iterable[float] | np.ndarray) -> Comparison:
    """Student's pooled-variance t-test (df = na + nb - 2) and Welch's test beside it,
    Cohen's d (pooled sd), Hedges' g, mean difference.

    Degenerate cases give nan (never a crash) and say why in ``note``: a group with n < 2,
    or two constant groups with the same value. Two constant groups with different values
    give an infinite statistic and p = 0.
    """
    x = _as_sample(a, "sample a")
    y = _as_sample(b, "sample b")
    na, nb = int(x.size), int(y.size)
    ma, mb = float(np.mean(x)), float(np.mean(y))
    diff = ma - mb
    nan = math.nan
    if na < 2 or nb < 2:
        undefined = TTest(nan, nan, nan)
        return Comparison(na, nb, ma, mb, diff, undefined, undefined, nan, nan,
                          note="n < 2 in a group: t-tests and effect sizes undefined")
    va, vb = float(np.var(x, ddof=1)), float(np.var(y, ddof=1))
    df_student = float(na + nb - 2)
    constant = np.ptp(x) == 0.0 and np.ptp(y) == 0.0
    if constant:
        # scipy is unreliable here (round-off gives t = 0 or nan), so decide explicitly,
        # comparing the values themselves (their means can differ by round-off).
        diff = float(x[0] - y[0])
        if diff == 0.0:
            t = TTest(nan, df_student, nan)
            return Comparison(na, nb, ma, mb, diff, t, TTest(nan, nan, nan), nan, nan,
                              note="both groups constant and identical: no test possible")
        stat = math.copysign(math.inf, diff)
        return Comparison(na, nb, ma, mb, diff, TTest(stat, df_student, 0.0),
                          TTest(stat, nan, 0.0), stat, stat,
                          note="zero variance in both groups: statistic infinite")
    with warnings.catch_warnings():
        # Near-constant data triggers a precision warning; the numbers are still what we report.
        warnings.simplefilter("ignore", RuntimeWarning)
        student = scipy.stats.ttest_ind(x, y, equal_var=True)
        welch = scipy.stats.ttest_ind(x, y, equal_var=False)
    sa, sb = va / na, vb / nb
    df_welch = (sa + sb) ** 2 / (sa**2 / (na - 1) + sb**2 / (nb - 1))
    pooled_sd = math.sqrt(((na - 1) * va + (nb - 1) * vb) / df_student)
    d = diff / pooled_sd
    g = d * _hedges_correction(df_student)
    return Comparison(
        na, nb, ma, mb, diff,
        TTest(float(student.statistic), df_student, float(student.pvalue)),
        TTest(float(welch.statistic), float(df_welch), float(welch.pvalue)),
        float(d), float(g),
    )


# ----------------------------------------------------------------------------- corrections


def _family_p(pvalues: Iterable[float] | np.ndarray, m: int | None) -> tuple[np.ndarray, int]:
    p = np.asarray(list(pvalues) if not isinstance(pvalues, np.ndarray) else pvalues,
                   dtype=float).reshape(-1)
    finite = p[~np.isnan(p)]
    if np.any((finite < 0.0) | (finite > 1.0)):
        raise ValueError("p-values must lie in [0, 1]")
    size = int(p.size) if m is None else int(m)
    if size < p.size:
        raise ValueError(f"family size m={size} is smaller than the {p.size} p-values given")
    return p, size


def bonferroni(pvalues: Iterable[float] | np.ndarray, m: int | None = None) -> np.ndarray:
    """min(1, p * m) in input order. m defaults to the number of p-values (nan included:
    an untestable hypothesis still belongs to the declared family); nan stays nan."""
    p, size = _family_p(pvalues, m)
    return np.minimum(1.0, p * size)


def holm(pvalues: Iterable[float] | np.ndarray, m: int | None = None) -> np.ndarray:
    """Holm's step-down adjusted p-values in input order (monotone in the sorted order).

    The j-th smallest (0-based) is multiplied by (m - j), then a running maximum is taken.
    With m larger than the number of p-values, the unseen hypotheses are taken to rank last,
    which is the conservative choice. nan stays nan and takes no rank.
    """
    p, size = _family_p(pvalues, m)
    out = np.full(p.shape, np.nan)
    order = [i for i in np.argsort(p, kind="stable") if not np.isnan(p[i])]
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (size - rank) * p[i]))
        out[i] = running
    return out


# ----------------------------------------------------------------------------- long-form data

Grouped = dict[str, dict[str, np.ndarray]]
Key = TypeVar("Key")


def _column(data: Any, name: str) -> list[Any]:
    if hasattr(data, "column_names") and hasattr(data, "column"):  # pyarrow.Table
        if name not in data.column_names:
            raise ValueError(f"missing column '{name}' (have: {', '.join(data.column_names)})")
        return list(data.column(name).to_pylist())
    if isinstance(data, Mapping):
        if name not in data:
            raise ValueError(f"missing column '{name}' (have: {', '.join(map(str, data))})")
        return list(data[name])
    if isinstance(data, Sequence) and not isinstance(data, str | bytes):
        try:
            return [row[name] for row in data]
        except KeyError as exc:
            raise ValueError(f"a record is missing key '{name}'") from exc
        except TypeError as exc:
            raise ValueError("records must be mappings (dicts)") from exc
    raise ValueError(f"unsupported data type {type(data).__name__}: pass a pyarrow Table, "
                     "a dict of columns, a list of records or {condition: {method: values}}")


def _is_grouped(data: Any) -> bool:
    return isinstance(data, Mapping) and len(data) > 0 and all(
        isinstance(v, Mapping) for v in data.values())


def group_values(data: Any, *, group_col: str, member_col: str, value_col: str = "value"
                 ) -> Grouped:
    """Long-form rows -> {group: {member: values}} with labels as str, first-seen order.

    ``data``: a pyarrow Table, a dict of equal-length columns, a list of record dicts, or an
    already grouped ``{group: {member: values}}`` mapping (passed through, labels str-ed).
    """
    if _is_grouped(data):
        return {str(g): {str(k): _as_sample(v, f"{g}/{k}") for k, v in inner.items()}
                for g, inner in data.items()}
    groups = _column(data, group_col)
    members = _column(data, member_col)
    values = _column(data, value_col)
    if not (len(groups) == len(members) == len(values)):
        raise ValueError(f"columns '{group_col}', '{member_col}', '{value_col}' differ in length")
    if not values:
        raise ValueError("no rows: the data is empty")
    collected: dict[str, dict[str, list[float]]] = {}
    for g, k, v in zip(groups, members, values, strict=True):
        if v is None:
            raise ValueError(f"{g}/{k}: missing value in column '{value_col}'")
        collected.setdefault(str(g), {}).setdefault(str(k), []).append(float(v))
    return {g: {k: _as_sample(v, f"{g}/{k}") for k, v in inner.items()}
            for g, inner in collected.items()}


def _ordered(requested: Sequence[Any] | None, seen: Iterable[str], what: str) -> tuple[str, ...]:
    seen_list = list(dict.fromkeys(seen))
    if requested is None:
        return tuple(seen_list)
    names = tuple(str(r) for r in requested)
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate {what} in the requested order: {names}")
    missing = [r for r in names if r not in seen_list]
    if missing:
        raise ValueError(f"{what} not in the data: {', '.join(missing)}")
    return names


# ----------------------------------------------------------------------------- families


@dataclass(frozen=True)
class PairTest:
    """One corrected comparison ``a`` vs ``b`` in ``condition`` (a is the reference or the
    best method). p-values are Student's (the paper's test) adjusted over ``family`` of
    size ``m``; Welch's raw and adjusted p are kept beside them."""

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

    def adjusted(self, correction: Correction = "bonferroni", welch: bool = False) -> float:
        if correction == "bonferroni":
            return self.p_welch_bonferroni if welch else self.p_bonferroni
        if correction == "holm":
            return self.p_welch_holm if welch else self.p_holm
        raise ValueError(f"unknown correction '{correction}' (use bonferroni or holm)")

    def a_significantly_better(self, alpha: float, correction: Correction = "bonferroni",
                               higher_is_better: bool = True, welch: bool = False) -> bool:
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
            self.alpha, self.correction, self.higher_is_better)

    def best_is_significant(self, condition: str) -> bool:
        """Best significantly better than every other method (after correction)."""
        tests = [t for t in self.best_tests if t.condition == str(condition)]
        return bool(tests) and all(
            t.a_significantly_better(self.alpha, self.correction, self.higher_is_better)
            for t in tests)

    def family_sizes(self) -> dict[str, int]:
        """family name -> m, for the footnote."""
        sizes: dict[str, int] = {}
        for t in (*self.best_tests, *self.reference_tests):
            sizes.setdefault(t.family, t.m)
        return sizes


def _pick_best(candidates: Iterable[tuple[Key, Summary]], higher_is_better: bool) -> Key | None:
    finite = [(k, s.mean) for k, s in candidates if math.isfinite(s.mean)]
    if not finite:
        return None
    # ties keep the caller's order (first wins), as max/min do.
    chooser = max if higher_is_better else min
    return chooser(finite, key=lambda kv: kv[1])[0]


def _correct(raw: list[tuple[str, str, str, Comparison]], family_of: Mapping[str, str],
             family_size: int | Mapping[str, int] | None) -> tuple[PairTest, ...]:
    """Adjust (condition, a, b, comparison) tuples family by family; keep input order."""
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
        if m < len(idx):
            raise ValueError(f"family '{fam}': declared size m={m} but it holds {len(idx)} tests")
        ps = np.array([raw[i][3].student.pvalue for i in idx])
        pw = np.array([raw[i][3].welch.pvalue for i in idx])
        pb, ph, wb, wh = bonferroni(ps, m), holm(ps, m), bonferroni(pw, m), holm(pw, m)
        for j, i in enumerate(idx):
            cond, a, b, comp = raw[i]
            out[i] = PairTest(cond, a, b, comp, fam, m, float(pb[j]), float(ph[j]),
                              float(wb[j]), float(wh[j]))
    return tuple(t for t in out if t is not None)


def analyse_grouped(grouped: Mapping[str, Mapping[str, np.ndarray]], *,
                    reference: str | None = None,
                    methods: Sequence[str] | None = None,
                    conditions: Sequence[Any] | None = None,
                    others: Sequence[str] | None = None,
                    families: Mapping[str, str] | None = None,
                    family_size: int | Mapping[str, int] | None = None,
                    best_family_size: int | Mapping[str, int] | None = None,
                    higher_is_better: bool = True, alpha: float = 0.05,
                    correction: Correction = "bonferroni", confidence: float = 0.95,
                    name: str = "") -> FamilyResult:
    """The family analysis on {condition: {method: values}} (no aggregate column).

    ``family_size`` declares m for the reference tests, ``best_family_size`` for the
    best-vs-others tests behind the table's marker; each defaults to its number of tests.
    """
    if not grouped:
        raise ValueError("no data: nothing to analyse")
    if not _is_grouped(grouped):
        raise ValueError("analyse_grouped expects {condition: {method: values}}")
    grouped = group_values(grouped, group_col="", member_col="")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if correction not in ("bonferroni", "holm"):
        raise ValueError(f"unknown correction '{correction}' (use bonferroni or holm)")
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

    summaries = {c: {m: describe(grouped[c][m], confidence) for m in meths} for c in conds}
    best = {c: _pick_best(summaries[c].items(), higher_is_better) for c in conds}
    ref_raw = [] if ref is None else [
        (c, ref, o, compare(grouped[c][ref], grouped[c][o])) for c in conds for o in targets]
    best_raw = [(c, top, o, compare(grouped[c][top], grouped[c][o]))
                for c in conds if (top := best[c]) is not None for o in meths if o != top]
    notes = sorted({f"{c}/{m}: {s.note}" for c in conds for m, s in summaries[c].items()
                    if s.note}
                   | {f"{cond}: {a} vs {b}: {comp.note}"
                      for cond, a, b, comp in (*ref_raw, *best_raw) if comp.note})
    return FamilyResult(
        name=name, methods=meths, conditions=conds, reference=ref, alpha=alpha,
        higher_is_better=higher_is_better, correction=correction, summaries=summaries,
        best=best,
        reference_tests=_correct(ref_raw, family_of, family_size),
        best_tests=_correct(best_raw, family_of, best_family_size),
        notes=tuple(notes),
    )


def pool(grouped: Mapping[str, Mapping[str, np.ndarray]], conditions: Sequence[Any],
         methods: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Concatenate each method's samples over ``conditions`` (the paper's pooled groups)."""
    conds = _ordered(conditions, grouped.keys(), "conditions")
    if not conds:
        raise ValueError("pool: no conditions given")
    meths = _ordered(methods, (m for c in conds for m in grouped[c]), "methods")
    missing = [f"{m}@{c}" for c in conds for m in meths if m not in grouped[c]]
    if missing:
        raise ValueError(f"pool: no values for method@condition: {', '.join(missing)}")
    return {m: np.concatenate([grouped[c][m] for c in conds]) for m in meths}


def aggregate(data: Any, *, conditions: Sequence[Any] | None = None,
              method_col: str = "method", condition_col: str = "condition",
              value_col: str = "value", label: str = AGGREGATE,
              family_size: int | None = None, best_family_size: int | None = None,
              **options: Any) -> FamilyResult:
    """Pool the given conditions (default: all) per method and test as one condition.

    3 conditions x 60 vs 3 x 60 gives Student df = 358; 6 x 60 vs 6 x 60 gives df = 718.
    The family is the aggregate tests alone (m = their number) unless ``family_size``
    (reference tests) / ``best_family_size`` (best-vs-others tests) say otherwise.
    ``options`` go to ``analyse_grouped`` (reference, methods, others, alpha, ...).
    """
    grouped = group_values(data, group_col=condition_col, member_col=method_col,
                           value_col=value_col)
    conds = tuple(grouped) if conditions is None else tuple(str(c) for c in conditions)
    pooled = pool(grouped, conds, options.get("methods"))
    result = analyse_grouped({label: pooled}, family_size=family_size,
                             best_family_size=best_family_size,
                             families={label: AGGREGATE}, **options)
    return replace(result, pooled_conditions=conds)


def analyse_family(data: Any, *, reference: str | None = None,
                   methods: Sequence[str] | None = None,
                   conditions: Sequence[Any] | None = None,
                   others: Sequence[str] | None = None,
                   method_col: str = "method", condition_col: str = "condition",
                   value_col: str = "value",
                   families: Mapping[str, str] | None = None,
                   family_size: int | Mapping[str, int] | None = None,
                   best_family_size: int | Mapping[str, int] | None = None,
                   aggregate_conditions: Sequence[Any] | Literal["all"] | None = None,
                   aggregate_family_size: int | None = None,
                   aggregate_best_family_size: int | None = None,
                   higher_is_better: bool = True, alpha: float = 0.05,
                   correction: Correction = "bonferroni", confidence: float = 0.95,
                   name: str = "") -> FamilyResult:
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
    e.g. 6 for the paper's alpha/6; ``aggregate_best_family_size`` for the marker).
    """
    grouped = group_values(data, group_col=condition_col, member_col=method_col,
                           value_col=value_col)
    common = dict(reference=reference, methods=methods, others=others,
                  higher_is_better=higher_is_better, alpha=alpha, correction=correction,
                  confidence=confidence, name=name)
    result = analyse_grouped(grouped, conditions=conditions, families=families,
                             family_size=family_size, best_family_size=best_family_size,
                             **common)
    if aggregate_conditions is None:
        return result
    pooled_conds = result.conditions if aggregate_conditions == "all" else tuple(
        str(c) for c in aggregate_conditions)
    agg = aggregate({c: grouped[c] for c in _ordered(pooled_conds, grouped, "conditions")},
                    family_size=aggregate_family_size,
                    best_family_size=aggregate_best_family_size, **common)
    return replace(result, aggregate=agg, notes=result.notes + agg.notes)


# ----------------------------------------------------------------------------- 2-D grids


@dataclass(frozen=True)
class GridResult:
    """rows x cols of Summaries; every cell compared with the best cell of its scope
    (whole grid, its row or its column), corrected over all those comparisons in the grid.
    ``marked`` = best cells plus cells not significantly worse than their best."""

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


def analyse_grid(data: Any, *, row_col: str = "row", col_col: str = "col",
                 value_col: str = "value", rows: Sequence[Any] | None = None,
                 cols: Sequence[Any] | None = None, scope: GridScope = "grid",
                 higher_is_better: bool = True, alpha: float = 0.05,
                 correction: Correction = "bonferroni", family_size: int | None = None,
                 confidence: float = 0.95, name: str = "") -> GridResult:
    """Grid of samples (long form, {row: {col: values}} or {(row, col): values}) ->
    best cell(s) and the cells not significantly worse (two-sided Student test vs best,
    adjusted over every comparison in the grid; m = family_size or their number)."""
    if scope not in ("grid", "row", "column"):
        raise ValueError(f"unknown scope '{scope}' (use grid, row or column)")
    if correction not in ("bonferroni", "holm"):
        raise ValueError(f"unknown correction '{correction}' (use bonferroni or holm)")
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
    for key, members in scopes.items():
        pick = _pick_best(((cell, summaries[cell]) for cell in members), higher_is_better)
        if pick is not None:
            best_of[key] = pick
    compared = [cell for cell in cells if best_of.get(scope_key(cell)) not in (None, cell)]
    raw = []
    for cell in compared:
        top = best_of[scope_key(cell)]
        comp = compare(grouped[top[0]][top[1]], grouped[cell[0]][cell[1]])
        raw.append((f"{cell[0]}|{cell[1]}", f"{top[0]}|{top[1]}", f"{cell[0]}|{cell[1]}", comp))
    corrected = _correct(raw, {t[0]: "grid" for t in raw}, family_size)
    tests = dict(zip(compared, corrected, strict=True))
    best = frozenset(best_of.values())
    not_worse = {cell for cell, t in tests.items()
                 if not t.a_significantly_better(alpha, correction, higher_is_better)}
    m = corrected[0].m if corrected else 0
    notes = tuple(sorted({f"{r}/{c}: {s.note}" for (r, c), s in summaries.items() if s.note}
                         | {f"{t.b} vs best {t.a}: {t.comparison.note}"
                            for t in corrected if t.comparison.note}))
    return GridResult(name, rr, cc, scope, alpha, higher_is_better, correction, summaries,
                      best, tests, frozenset(best | not_worse), m, notes)
