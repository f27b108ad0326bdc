"""One sample and two: descriptive statistics (`describe`) and the two-sample t-tests,
with their effect sizes and confidence intervals (`compare`). The conventions are those in
hebbx.stats's docstring."""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import numpy as np

# The t, normal and noncentral-t distributions from scipy.special, the functions that
# scipy.stats.t / norm / nct call: importing scipy.stats costs 0.5 s of every command.
from scipy.special import nctdtr, ndtri, stdtr, stdtrit

Alternative = Literal["two-sided", "greater", "less"]
TestKind = Literal["student", "welch"]
ALTERNATIVES = ("two-sided", "greater", "less")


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
