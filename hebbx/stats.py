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
- p-values are two-sided unless ``alternative`` says "greater" (H1: mean a > mean b) or
  "less"; confidence intervals are always two-sided at ``confidence``;
- mean-difference CIs: Student's pooled-variance interval and Welch's interval (the duals of
  the two tests); Hedges' g CI: the noncentral-t interval for delta (Steiger & Fouladi 1997:
  the noncentrality parameters whose noncentral t puts the observed Student t at the
  (1 + confidence) / 2 and (1 - confidence) / 2 quantiles, times sqrt(1/na + 1/nb)), its limits
  multiplied by Hedges' J like the point estimate (as R's effectsize does); where that
  inversion fails numerically, the normal approximation of Hedges & Olkin (1985),
  g +- z sqrt((na + nb) / (na nb) + g^2 / (2 (na + nb))), with a note.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal, TypeVar

import numpy as np

# The t, normal and noncentral-t distributions from scipy.special, the functions that
# scipy.stats.t / norm / nct call: importing scipy.stats costs 0.5 s of every command.
from scipy.special import nctdtr, ndtri, stdtr, stdtrit

Correction = Literal["bonferroni", "holm"]
GridScope = Literal["grid", "row", "column"]
Alternative = Literal["two-sided", "greater", "less"]
TestKind = Literal["student", "welch"]
FamilyRule = Literal["tests", "paper"]
ALTERNATIVES = ("two-sided", "greater", "less")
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
        return Summary(
            n,
            mean,
            nan,
            nan,
            nan,
            nan,
            float(x.min()),
            float(x.max()),
            confidence,
            note="n < 2: std, sem and CI undefined",
        )
    std = float(np.std(x, ddof=1))
    sem = std / math.sqrt(n)
    half = float(stdtrit(n - 1, 0.5 + confidence / 2.0)) * sem
    return Summary(
        n, mean, std, sem, mean - half, mean + half, float(x.min()), float(x.max()), confidence
    )


# ----------------------------------------------------------------------------- two samples


@dataclass(frozen=True)
class TTest:
    """One t-test: statistic, degrees of freedom, p-value (of the Comparison's alternative),
    and the two-sided confidence interval of the mean difference a - b that goes with it."""

    statistic: float
    df: float
    pvalue: float
    ci_low: float = math.nan
    ci_high: float = math.nan


@dataclass(frozen=True)
class Comparison:
    """a versus b. mean_diff, statistics and effect sizes are signed as a - b.

    ``g_ci_low`` / ``g_ci_high``: the CI of Hedges' g at ``confidence`` (method in
    ``g_ci_method``: "noncentral t" or "normal approximation"; see the module docstring)."""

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
    alternative: Alternative = "two-sided"
    confidence: float = 0.95
    g_ci_low: float = math.nan
    g_ci_high: float = math.nan
    g_ci_method: str = ""


def _hedges_correction(df: float) -> float:
    # Exact small-sample factor J(df) = Gamma(df/2) / (sqrt(df/2) Gamma((df-1)/2)), Hedges 1981;
    # ~ 1 - 3 / (4 df - 1).
    return math.exp(math.lgamma(df / 2.0) - math.lgamma((df - 1.0) / 2.0)) / math.sqrt(df / 2.0)


def _check_alternative(alternative: str) -> None:
    if alternative not in ALTERNATIVES:
        raise ValueError(f"unknown alternative '{alternative}' (use {', '.join(ALTERNATIVES)})")


def _infinite_p(diff: float, alternative: str) -> float:
    """p of an infinite statistic signed like diff (both groups constant, different)."""
    if alternative == "greater":
        return 0.0 if diff > 0 else 1.0
    if alternative == "less":
        return 0.0 if diff < 0 else 1.0
    return 0.0


def _g_interval_normal(g: float, na: int, nb: int, confidence: float) -> tuple[float, float]:
    # Hedges & Olkin (1985), eq. 5.15: var(g) ~ (na + nb) / (na nb) + g^2 / (2 (na + nb)).
    z = float(ndtri(0.5 + confidence / 2.0))
    se = math.sqrt((na + nb) / (na * nb) + g * g / (2.0 * (na + nb)))
    return g - z * se, g + z * se


def _bisect(f, lo: float, hi: float) -> float:
    """The root of a decreasing ``f`` with f(lo) > 0 > f(hi), to 1e-12 (relative above 1).
    nctdtr gives nan far below t_obs, where the cdf is 1 to double precision: a nan steers
    the search as a positive value would, and the root is taken only if both ends of the
    final bracket are real values of opposite sign (then it lies between them); otherwise
    ValueError, and the caller falls back to the normal approximation."""
    while hi - lo > 1e-12 * max(1.0, abs(lo), abs(hi)):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        value = f(mid)
        if value > 0 or math.isnan(value):
            lo = mid
        else:
            hi = mid
    if not f(lo) > 0 > f(hi):
        raise ValueError("no sign change between real values of the cdf")
    return 0.5 * (lo + hi)


def _t_pvalue(t: float, df: float, alternative: Alternative) -> float:
    """p of Student's t with ``df`` against ``alternative``, as scipy.stats.ttest_ind gives
    it (t.sf(x) is stdtr(df, -x))."""
    if alternative == "greater":
        return float(stdtr(df, -t))
    if alternative == "less":
        return float(stdtr(df, t))
    return float(min(1.0, 2.0 * stdtr(df, -abs(t))))


def _ncp_for(t_obs: float, df: float, prob: float) -> float:
    """The noncentrality lambda with P(T <= t_obs | df, lambda) = prob (decreasing in lambda)."""

    def f(ncp: float) -> float:
        return float(nctdtr(df, ncp, t_obs)) - prob

    step = 2.0 + abs(t_obs) * 0.5
    lo, hi = t_obs - step, t_obs + step
    for _ in range(60):
        if f(lo) > 0 > f(hi):
            return _bisect(f, lo, hi)
        step *= 2.0
        if not f(lo) > 0:
            lo -= step
        if not f(hi) < 0:
            hi += step
    raise ArithmeticError("no bracket for the noncentrality parameter")


def hedges_g_interval(
    t_student: float, na: int, nb: int, confidence: float = 0.95
) -> tuple[float, float, str]:
    """Two-sided CI of Hedges' g from Student's t (df = na + nb - 2): the noncentral-t
    interval for delta (limits lambda * sqrt(1/na + 1/nb)) times J(df); the normal
    approximation of Hedges & Olkin where the noncentral t cannot be inverted.
    -> (low, high, method)."""
    df = float(na + nb - 2)
    scale = math.sqrt(1.0 / na + 1.0 / nb)
    j = _hedges_correction(df)
    tail = (1.0 - confidence) / 2.0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            lam_low = _ncp_for(t_student, df, 1.0 - tail)
            lam_high = _ncp_for(t_student, df, tail)
        if not (math.isfinite(lam_low) and math.isfinite(lam_high)):
            raise ArithmeticError("non-finite noncentrality")
        return j * lam_low * scale, j * lam_high * scale, "noncentral t"
    except (ArithmeticError, ValueError, RuntimeError):
        low, high = _g_interval_normal(j * t_student * scale, na, nb, confidence)
        return low, high, "normal approximation"


def compare(
    a: Iterable[float] | np.ndarray,
    b: Iterable[float] | np.ndarray,
    alternative: Alternative = "two-sided",
    confidence: float = 0.95,
) -> Comparison:
    """Student's pooled-variance t-test (df = na + nb - 2) and Welch's test beside it,
    Cohen's d (pooled sd), Hedges' g, mean difference, and their confidence intervals.

    ``alternative``: "two-sided" (default), "greater" (H1: mean a > mean b) or "less", as
    in scipy.stats.ttest_ind; it sets the p-values only, the intervals are two-sided.
    Degenerate cases give nan (never a crash) and say why in ``note``: a group with n < 2,
    or two constant groups with the same value. Two constant groups with different values
    give an infinite statistic and p = 0 (or 1 against the one-sided alternative).
    """
    _check_alternative(alternative)
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    x = _as_sample(a, "sample a")
    y = _as_sample(b, "sample b")
    na, nb = int(x.size), int(y.size)
    ma, mb = float(np.mean(x)), float(np.mean(y))
    diff = ma - mb
    nan = math.nan
    # every outcome below is a Comparison of these two samples
    result = functools.partial(
        Comparison, na, nb, ma, mb, alternative=alternative, confidence=confidence
    )
    if na < 2 or nb < 2:
        undefined = TTest(nan, nan, nan)
        return result(
            diff,
            undefined,
            undefined,
            nan,
            nan,
            note="n < 2 in a group: t-tests and effect sizes undefined",
        )
    va, vb = float(np.var(x, ddof=1)), float(np.var(y, ddof=1))
    df_student = float(na + nb - 2)
    if np.ptp(x) == 0.0 and np.ptp(y) == 0.0:
        # scipy is unreliable here (round-off gives t = 0 or nan), so decide explicitly,
        # comparing the values themselves (their means can differ by round-off).
        diff = float(x[0] - y[0])
        if diff == 0.0:
            return result(
                diff,
                TTest(nan, df_student, nan, diff, diff),
                TTest(nan, nan, nan, diff, diff),
                nan,
                nan,
                note="both groups constant and identical: no test possible",
            )
        stat = math.copysign(math.inf, diff)
        p = _infinite_p(diff, alternative)
        return result(
            diff,
            TTest(stat, df_student, p, diff, diff),
            TTest(stat, nan, p, diff, diff),
            stat,
            stat,
            note="zero variance in both groups: statistic infinite",
        )
    sa, sb = va / na, vb / nb
    df_welch = (sa + sb) ** 2 / (sa**2 / (na - 1) + sb**2 / (nb - 1))
    pooled_sd = math.sqrt(((na - 1) * va + (nb - 1) * vb) / df_student)
    root = math.sqrt(1 / na + 1 / nb)
    q = 0.5 + confidence / 2.0
    half_student = float(stdtrit(df_student, q)) * pooled_sd * root
    half_welch = float(stdtrit(df_welch, q)) * math.sqrt(sa + sb)

    def test(stat: float, df: float, half: float) -> TTest:
        return TTest(stat, float(df), _t_pvalue(stat, df, alternative), diff - half, diff + half)

    # the statistics as scipy.stats.ttest_ind writes them, operation for operation
    pooled_var = ((na - 1) * va + (nb - 1) * vb) / df_student
    student = test(diff / math.sqrt(pooled_var * (1.0 / na + 1.0 / nb)), df_student, half_student)
    welch = test(diff / math.sqrt(sa + sb), df_welch, half_welch)
    d = diff / pooled_sd
    g_low, g_high, g_method = hedges_g_interval(diff / (pooled_sd * root), na, nb, confidence)
    return result(
        diff,
        student,
        welch,
        float(d),
        float(d * _hedges_correction(df_student)),
        g_ci_low=float(g_low),
        g_ci_high=float(g_high),
        g_ci_method=g_method,
    )


# ----------------------------------------------------------------------------- corrections


def _family_p(pvalues: Iterable[float] | np.ndarray, m: int | None) -> tuple[np.ndarray, int]:
    p = np.asarray(
        list(pvalues) if not isinstance(pvalues, np.ndarray) else pvalues, dtype=float
    ).reshape(-1)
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
    raise ValueError(
        f"unsupported data type {type(data).__name__}: pass a pyarrow Table, "
        "a dict of columns, a list of records or {condition: {method: values}}"
    )


def _is_grouped(data: Any) -> bool:
    return (
        isinstance(data, Mapping)
        and len(data) > 0
        and all(isinstance(v, Mapping) for v in data.values())
    )


def group_values(
    data: Any, *, group_col: str, member_col: str, value_col: str = "value"
) -> Grouped:
    """Long-form rows -> {group: {member: values}} with labels as str, first-seen order.

    ``data``: a pyarrow Table, a dict of equal-length columns, a list of record dicts, or an
    already grouped ``{group: {member: values}}`` mapping (passed through, labels str-ed).
    """
    if _is_grouped(data):
        return {
            str(g): {str(k): _as_sample(v, f"{g}/{k}") for k, v in inner.items()}
            for g, inner in data.items()
        }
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
    return {
        g: {k: _as_sample(v, f"{g}/{k}") for k, v in inner.items()}
        for g, inner in collected.items()
    }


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
        if correction == "holm":
            return self.p_welch_holm if welch else self.p_holm
        raise ValueError(f"unknown correction '{correction}' (use bonferroni or holm)")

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

    def family_sizes(self) -> dict[str, int]:
        """family name -> m, for the footnote."""
        sizes: dict[str, int] = {}
        for t in (*self.best_tests, *self.reference_tests):
            sizes.setdefault(t.family, t.m)
        return sizes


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


def _pick_best(candidates: Iterable[tuple[Key, Summary]], higher_is_better: bool) -> Key | None:
    tied = _tied_best(candidates, higher_is_better)
    return tied[0] if tied else None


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
    if not grouped:
        raise ValueError("no data: nothing to analyse")
    if not _is_grouped(grouped):
        raise ValueError("analyse_grouped expects {condition: {method: values}}")
    grouped = group_values(grouped, group_col="", member_col="")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if correction not in ("bonferroni", "holm"):
        raise ValueError(f"unknown correction '{correction}' (use bonferroni or holm)")
    _check_test(test)
    best_alt = best_alternative(alternative, higher_is_better)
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
    if alone and (family_size is None or best_family_size is None):
        raise ValueError("alone: declare family_size and best_family_size (the m of each test)")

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
    if family_rule not in ("tests", "paper"):
        raise ValueError(f"unknown family_rule '{family_rule}' (use tests or paper)")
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
    if family_rule not in ("tests", "paper"):
        raise ValueError(f"unknown family_rule '{family_rule}' (use tests or paper)")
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


# ----------------------------------------------------------------------------- 2-D grids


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
    if correction not in ("bonferroni", "holm"):
        raise ValueError(f"unknown correction '{correction}' (use bonferroni or holm)")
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
