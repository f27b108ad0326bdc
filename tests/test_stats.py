"""hebbx.stats against scipy and the textbook formulas written out here."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

from hebbx import stats


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed))


def _pairs():
    # (n_a, n_b, sd_a, sd_b): equal and very unequal sizes / spreads.
    return [(60, 60, 0.03, 0.03), (12, 40, 0.05, 0.2), (2, 3, 1.0, 0.1), (180, 180, 0.1, 0.02)]


# ----------------------------------------------------------------------------- describe


@pytest.mark.parametrize("n", [2, 5, 60])
def test_describe_matches_numpy_and_scipy_interval(n):
    x = _rng(n).normal(0.6, 0.05, n)
    s = stats.describe(x)
    assert s.n == n
    assert s.mean == pytest.approx(x.sum() / n)
    assert s.std == pytest.approx(math.sqrt(((x - x.mean()) ** 2).sum() / (n - 1)))
    assert s.sem == pytest.approx(scipy.stats.sem(x))
    low, high = scipy.stats.t.interval(0.95, n - 1, loc=x.mean(), scale=scipy.stats.sem(x))
    assert (s.ci_low, s.ci_high) == (pytest.approx(low), pytest.approx(high))
    assert (s.min, s.max) == (x.min(), x.max())


def test_describe_other_confidence():
    x = _rng(3).normal(size=30)
    s = stats.describe(x, confidence=0.99)
    low, high = scipy.stats.t.interval(0.99, 29, loc=x.mean(), scale=scipy.stats.sem(x))
    assert (s.ci_low, s.ci_high) == (pytest.approx(low), pytest.approx(high))


def test_describe_single_value_is_nan_with_note():
    s = stats.describe([0.4])
    assert s.n == 1 and s.mean == 0.4
    assert math.isnan(s.std) and math.isnan(s.sem) and math.isnan(s.ci_low)
    assert "n < 2" in s.note


@pytest.mark.parametrize("bad", [[], np.array([])])
def test_describe_empty_raises(bad):
    with pytest.raises(ValueError, match="empty"):
        stats.describe(bad)


def test_describe_nan_raises():
    with pytest.raises(ValueError, match="non-finite"):
        stats.describe([0.1, float("nan")])


# ----------------------------------------------------------------------------- compare


@pytest.mark.parametrize("na,nb,sa,sb", _pairs())
def test_student_against_scipy_and_pooled_formula(na, nb, sa, sb):
    rng = _rng(na * 1000 + nb)
    a, b = rng.normal(0.7, sa, na), rng.normal(0.6, sb, nb)
    c = stats.compare(a, b)
    ref = scipy.stats.ttest_ind(a, b, equal_var=True)
    assert c.student.pvalue == pytest.approx(ref.pvalue, rel=1e-10)
    assert c.student.statistic == pytest.approx(ref.statistic, rel=1e-10)
    # Textbook: s_p^2 = ((na-1) s_a^2 + (nb-1) s_b^2) / (na+nb-2), t = diff / (s_p sqrt(1/na+1/nb))
    va, vb = a.var(ddof=1), b.var(ddof=1)
    df = na + nb - 2
    sp2 = ((na - 1) * va + (nb - 1) * vb) / df
    t = (a.mean() - b.mean()) / math.sqrt(sp2 * (1 / na + 1 / nb))
    assert c.student.df == df
    assert c.student.statistic == pytest.approx(t, rel=1e-10)
    assert c.student.pvalue == pytest.approx(2 * scipy.stats.t.sf(abs(t), df), rel=1e-8)
    assert c.mean_diff == pytest.approx(a.mean() - b.mean())
    assert (c.n_a, c.n_b) == (na, nb)


@pytest.mark.parametrize("na,nb,sa,sb", _pairs())
def test_welch_against_scipy_and_satterthwaite(na, nb, sa, sb):
    rng = _rng(na * 7 + nb)
    a, b = rng.normal(0.7, sa, na), rng.normal(0.65, sb, nb)
    c = stats.compare(a, b)
    ref = scipy.stats.ttest_ind(a, b, equal_var=False)
    assert c.welch.pvalue == pytest.approx(ref.pvalue, rel=1e-10)
    assert c.welch.statistic == pytest.approx(ref.statistic, rel=1e-10)
    va, vb = a.var(ddof=1), b.var(ddof=1)
    se2 = va / na + vb / nb
    df = se2**2 / ((va / na) ** 2 / (na - 1) + (vb / nb) ** 2 / (nb - 1))
    assert c.welch.df == pytest.approx(df, rel=1e-10)
    assert c.welch.df == pytest.approx(ref.df, rel=1e-10)
    t = (a.mean() - b.mean()) / math.sqrt(se2)
    assert c.welch.pvalue == pytest.approx(2 * scipy.stats.t.sf(abs(t), df), rel=1e-8)


@pytest.mark.parametrize("na,nb,sa,sb", _pairs())
def test_cohen_d_and_hedges_g_formulas(na, nb, sa, sb):
    rng = _rng(na + 31 * nb)
    a, b = rng.normal(1.0, sa, na), rng.normal(0.9, sb, nb)
    c = stats.compare(a, b)
    df = na + nb - 2
    sp = math.sqrt(((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / df)
    d = (a.mean() - b.mean()) / sp
    j = (
        math.gamma(df / 2) / (math.sqrt(df / 2) * math.gamma((df - 1) / 2))
        if df < 300
        else (1 - 3 / (4 * df - 1))
    )
    assert c.cohen_d == pytest.approx(d, rel=1e-10)
    assert c.hedges_g == pytest.approx(d * j, rel=1e-6 if df < 300 else 1e-5)
    assert abs(c.hedges_g) < abs(c.cohen_d)
    # the usual approximation J ~ 1 - 3 / (4 (na + nb) - 9)
    assert c.hedges_g == pytest.approx(d * (1 - 3 / (4 * (na + nb) - 9)), rel=0.02)


def test_compare_signs_follow_a_minus_b():
    rng = _rng(5)
    hi, lo = rng.normal(1.0, 0.1, 20), rng.normal(0.0, 0.1, 20)
    c = stats.compare(lo, hi)
    assert c.mean_diff < 0 and c.student.statistic < 0 and c.cohen_d < 0 and c.welch.statistic < 0


def test_compare_small_group_gives_nan_with_note():
    c = stats.compare([0.5], [0.4, 0.6, 0.5])
    assert math.isnan(c.student.pvalue) and math.isnan(c.welch.pvalue)
    assert math.isnan(c.cohen_d) and "n < 2" in c.note


def test_compare_identical_constant_groups_is_nan_not_crash():
    c = stats.compare([0.1] * 5, [0.1] * 7)
    assert math.isnan(c.student.pvalue) and math.isnan(c.welch.pvalue)
    assert c.student.df == 10
    assert "constant" in c.note


def test_compare_distinct_constant_groups_is_certain():
    c = stats.compare([1.0] * 4, [0.0] * 4)
    assert c.student.pvalue == 0.0 and c.student.statistic == math.inf
    assert c.note


def test_compare_empty_raises():
    with pytest.raises(ValueError, match="sample b: empty"):
        stats.compare([1.0, 2.0], [])


# ----------------------------------------------------------------------------- corrections


def _holm_by_definition(p: list[float], m: int) -> list[float]:
    """Holm (1979) step-down, written as a loop over the sorted p-values."""
    order = sorted(range(len(p)), key=lambda i: p[i])
    adjusted = [0.0] * len(p)
    previous = 0.0
    for k, i in enumerate(order, start=1):
        value = min(1.0, (m - k + 1) * p[i])
        previous = max(previous, value)
        adjusted[i] = previous
    return adjusted


def test_bonferroni_definition():
    p = [0.01, 0.04, 0.5, 0.0001]
    assert stats.bonferroni(p).tolist() == pytest.approx([min(1, x * 4) for x in p])
    assert stats.bonferroni(p, m=6).tolist() == pytest.approx([min(1, x * 6) for x in p])


def test_holm_definition_and_input_order():
    p = [0.04, 0.01, 0.03, 0.005, 0.2]
    assert stats.holm(p).tolist() == pytest.approx(_holm_by_definition(p, len(p)))
    assert stats.holm(p, m=8).tolist() == pytest.approx(_holm_by_definition(p, 8))


def test_corrections_reject_too_small_family_and_bad_p():
    with pytest.raises(ValueError, match="family size"):
        stats.bonferroni([0.1, 0.2], m=1)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        stats.holm([0.1, 1.5])


def test_corrections_keep_nan_and_count_it_in_m():
    p = [0.01, float("nan"), 0.02]
    b = stats.bonferroni(p)
    assert b[0] == pytest.approx(0.03) and math.isnan(b[1])
    h = stats.holm(p)
    assert math.isnan(h[1])
    assert h[[0, 2]].tolist() == pytest.approx(_holm_by_definition([0.01, 0.02], 3))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(min_value=0.0, max_value=1.0), min_size=1, max_size=25),
    st.integers(min_value=0, max_value=5),
)
def test_holm_properties(p, extra):
    m = len(p) + extra
    h, b = stats.holm(p, m=m), stats.bonferroni(p, m=m)
    assert np.all(h <= b + 1e-15)
    assert np.all(h >= np.asarray(p) - 1e-15)
    assert np.all((h >= 0) & (h <= 1))
    ranked = h[np.argsort(p, kind="stable")]
    assert np.all(np.diff(ranked) >= 0)
    assert h.tolist() == pytest.approx(_holm_by_definition(p, m))


# ----------------------------------------------------------------------------- families


METHODS = ["Baseline", "Baseline-A", "Hebbian"]
MEANS = {"Baseline": 0.50, "Baseline-A": 0.55, "Hebbian": 0.75}


def _records(conditions, n=60, seed=0, means=MEANS, sd=0.03):
    rng = _rng(seed)
    return [
        {"method": m, "condition": c, "value": float(v)}
        for c in conditions
        for m in means
        for v in rng.normal(means[m], sd, n)
    ]


def _samples(records, condition, method):
    return np.array(
        [
            r["value"]
            for r in records
            if str(r["condition"]) == str(condition) and r["method"] == method
        ]
    )


def test_family_default_m_is_conditions_times_others_and_bonferroni_matches():
    conds = [10, 50, 100]
    rows = _records(conds)
    res = stats.analyse_family(rows, reference="Hebbian", methods=METHODS)
    assert res.conditions == ("10", "50", "100") and res.methods == tuple(METHODS)
    assert len(res.reference_tests) == 6
    for t in res.reference_tests:
        raw = scipy.stats.ttest_ind(
            _samples(rows, t.condition, "Hebbian"), _samples(rows, t.condition, t.b)
        ).pvalue
        assert t.m == 6 and t.a == "Hebbian"
        assert t.comparison.student.pvalue == pytest.approx(raw, rel=1e-10)
        assert t.p_bonferroni == pytest.approx(min(1.0, 6 * raw))
    holm_expected = _holm_by_definition(
        [t.comparison.student.pvalue for t in res.reference_tests], 6
    )
    assert [t.p_holm for t in res.reference_tests] == pytest.approx(holm_expected)


def test_family_summaries_and_best():
    rows = _records(["linear", "bimodal"])
    res = stats.analyse_family(rows, reference="Hebbian")
    for c in ("linear", "bimodal"):
        for m in MEANS:
            x = _samples(rows, c, m)
            assert res.summaries[c][m].mean == pytest.approx(x.mean())
            assert res.summaries[c][m].std == pytest.approx(x.std(ddof=1))
        assert res.best[c] == "Hebbian"
        assert res.best_is_significant(c)
    low = stats.analyse_family(rows, reference="Hebbian", higher_is_better=False)
    assert low.best["linear"] == "Baseline"


def test_family_explicit_size_and_groups():
    rows = _records([10, 50, 100, 20])
    res = stats.analyse_family(
        rows, reference="Hebbian", others=["Baseline"], conditions=[10, 50, 100], family_size=3
    )
    assert [t.b for t in res.reference_tests] == ["Baseline"] * 3
    assert all(t.m == 3 for t in res.reference_tests)
    split = stats.analyse_family(
        rows, reference="Hebbian", others=["Baseline"], families={"20": "original"}
    )
    sizes = {t.condition: t.m for t in split.reference_tests}
    assert sizes == {"10": 3, "50": 3, "100": 3, "20": 1}
    with pytest.raises(ValueError, match="declared size m=2"):
        stats.analyse_family(
            rows, reference="Hebbian", others=["Baseline"], conditions=[10, 50, 100], family_size=2
        )


def test_family_best_not_significant_when_methods_tie():
    rng = _rng(9)
    shared = rng.normal(0.7, 0.05, 60)
    grouped = {"c": {"A": shared, "B": shared[::-1].copy(), "C": rng.normal(0.2, 0.05, 60)}}
    res = stats.analyse_family(grouped)
    assert res.best["c"] in ("A", "B")
    assert not res.best_is_significant("c")
    assert res.best_significant_over("c", "C")


def test_family_accepts_pyarrow_dict_of_columns_and_records_alike():
    rows = _records([10, 50], n=8)
    columns = {k: [r[k] for r in rows] for k in ("method", "condition", "value")}
    table = pa.table(columns)
    results = [stats.analyse_family(d, reference="Hebbian") for d in (rows, columns, table)]
    p = [[t.p_holm for t in r.reference_tests] for r in results]
    assert p[0] == p[1] == p[2]


def test_family_custom_column_names():
    rows = [
        {"ctrl": r["method"], "arena": r["condition"], "fitness": r["value"]}
        for r in _records(["x"], n=5)
    ]
    res = stats.analyse_family(
        rows, method_col="ctrl", condition_col="arena", value_col="fitness", reference="Hebbian"
    )
    assert res.conditions == ("x",)


def test_family_input_errors_are_clear():
    with pytest.raises(ValueError, match="no rows"):
        stats.analyse_family({"method": [], "condition": [], "value": []})
    with pytest.raises(ValueError, match="missing column 'value'"):
        stats.analyse_family({"method": ["a"], "condition": ["c"]})
    rows = _records(["c"], n=3)
    with pytest.raises(ValueError, match="reference method 'Nope'"):
        stats.analyse_family(rows, reference="Nope")
    with pytest.raises(ValueError, match="Hebbian@d"):
        stats.analyse_family(rows + [{"method": "Baseline", "condition": "d", "value": 1.0}])


def test_family_notes_degenerate_groups():
    grouped = {"c": {"A": [0.3, 0.3, 0.3], "B": [0.3, 0.3], "C": [0.9]}}
    res = stats.analyse_family(grouped, reference="A")
    assert res.best["c"] == "C"
    assert any("n < 2" in n for n in res.notes)
    assert any("constant" in n for n in res.notes)
    assert math.isnan(res.test("c", "A", "B").p_bonferroni)


@pytest.mark.parametrize("n_conditions,df", [(3, 358), (6, 718)])
def test_aggregate_pools_conditions_per_method(n_conditions, df):
    conds = [f"c{i}" for i in range(n_conditions)]
    rows = _records(conds, n=60, seed=n_conditions)
    agg = stats.aggregate(rows, reference="Hebbian", others=["Baseline"])
    (t,) = agg.reference_tests
    assert t.comparison.student.df == df
    heb = np.concatenate([_samples(rows, c, "Hebbian") for c in conds])
    base = np.concatenate([_samples(rows, c, "Baseline") for c in conds])
    assert heb.size == base.size == 60 * n_conditions
    assert t.comparison.student.pvalue == pytest.approx(
        scipy.stats.ttest_ind(heb, base).pvalue, rel=1e-10, abs=1e-300
    )
    assert agg.summaries[stats.AGGREGATE]["Hebbian"].mean == pytest.approx(heb.mean())
    assert agg.pooled_conditions == tuple(conds)


def test_family_aggregate_column_uses_chosen_conditions_and_its_own_family():
    rows = _records([10, 50, 100, 20], n=60)
    res = stats.analyse_family(
        rows,
        reference="Hebbian",
        others=["Baseline"],
        aggregate_conditions=[10, 50, 100],
        aggregate_family_size=6,
    )
    agg = res.aggregate
    assert agg is not None and agg.pooled_conditions == ("10", "50", "100")
    (t,) = agg.reference_tests
    assert t.comparison.student.df == 358 and t.m == 6
    assert t.p_bonferroni == pytest.approx(min(1.0, 6 * t.comparison.student.pvalue))


# ----------------------------------------------------------------------------- grids


def test_grid_marks_best_and_not_significantly_worse():
    rng = _rng(21)
    mu = {
        ("0.00", "4:0"): 0.60,
        ("0.00", "3:1"): 0.70,
        ("0.00", "2:2"): 0.72,
        ("0.25", "4:0"): 0.50,
        ("0.25", "3:1"): 0.71,
        ("0.25", "2:2"): 0.40,
    }
    data = {cell: rng.normal(m, 0.05, 60) for cell, m in mu.items()}
    res = stats.analyse_grid(data)
    best = max(data, key=lambda c: data[c].mean())
    assert res.best == frozenset({best})
    m = len(data) - 1
    assert res.m == m
    expected = {best}
    for cell, x in data.items():
        if cell == best:
            continue
        test = scipy.stats.ttest_ind(data[best], x)
        if not (min(1.0, m * test.pvalue) <= 0.05 and test.statistic > 0):
            expected.add(cell)
    assert res.marked == frozenset(expected)
    assert ("0.25", "2:2") not in res.marked


def test_grid_row_scope_has_one_best_per_row():
    rng = _rng(4)
    rows = [
        {"r_dist": r, "ratio": q, "fitness": float(v)}
        for r in (0.0, 0.5)
        for q in ("4:0", "0:4")
        for v in rng.normal(0.5 + (0.2 if (q == "0:4") == (r == 0.0) else 0.0), 0.02, 30)
    ]
    res = stats.analyse_grid(
        rows, row_col="r_dist", col_col="ratio", value_col="fitness", scope="row"
    )
    assert res.best == frozenset({("0.0", "0:4"), ("0.5", "4:0")})
    assert res.marked == res.best
    assert res.m == 2


# ----------------------------------------------------------------------------- one-sided, CIs


def _j(df: float) -> float:
    # Hedges' exact small-sample factor, written out: Gamma(df/2) / (sqrt(df/2) Gamma((df-1)/2))
    return math.exp(math.lgamma(df / 2) - math.lgamma((df - 1) / 2)) / math.sqrt(df / 2)


@pytest.mark.parametrize("alternative", ["two-sided", "greater", "less"])
@pytest.mark.parametrize("na,nb,sa,sb", _pairs())
def test_one_sided_p_values_match_scipy_for_student_and_welch(alternative, na, nb, sa, sb):
    rng = _rng(na * 7 + nb)
    a, b = rng.normal(0.5, sa, na), rng.normal(0.49, sb, nb)
    c = stats.compare(a, b, alternative=alternative)
    assert c.alternative == alternative
    for equal_var, got in ((True, c.student), (False, c.welch)):
        ref = scipy.stats.ttest_ind(a, b, equal_var=equal_var, alternative=alternative)
        assert got.statistic == pytest.approx(ref.statistic)
        assert got.pvalue == pytest.approx(ref.pvalue)


def test_unknown_alternative_is_refused():
    with pytest.raises(ValueError, match="alternative"):
        stats.compare([1.0, 2.0], [1.0, 3.0], alternative="bigger")


@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
@pytest.mark.parametrize("na,nb,sa,sb", _pairs())
def test_mean_difference_intervals_match_scipy(confidence, na, nb, sa, sb):
    rng = _rng(na + 3 * nb)
    a, b = rng.normal(0.6, sa, na), rng.normal(0.5, sb, nb)
    # the intervals stay two-sided whatever the alternative of the test
    c = stats.compare(a, b, alternative="greater", confidence=confidence)
    for equal_var, got in ((True, c.student), (False, c.welch)):
        ci = scipy.stats.ttest_ind(a, b, equal_var=equal_var).confidence_interval(confidence)
        assert (got.ci_low, got.ci_high) == (pytest.approx(ci.low), pytest.approx(ci.high))


@pytest.mark.parametrize(
    "na,nb,shift",
    # (3, 3, 12.0) and (3, 3, 16.0): t of 12-15 on df = 4, where scipy's nct.cdf is nan
    # for some noncentralities below t (the reproduction study's runs-as-unit tables)
    [(3, 3, 1.0), (3, 3, 12.0), (3, 3, 16.0), (5, 8, 2.5), (60, 60, 0.4), (60, 60, 12.0)]
    + [(180, 180, 0.1)],
)
def test_hedges_g_interval_is_the_noncentral_t_interval_times_j(na, nb, shift):
    # Independent statement: the limits L, U of delta satisfy
    # P(T <= t_obs | df, L / s) = 0.975 and P(T <= t_obs | df, U / s) = 0.025 (s =
    # sqrt(1/na + 1/nb), T noncentral t); g's limits are J(df) times these.
    rng = _rng(na * 11 + int(shift * 10))
    a, b = rng.normal(shift, 1.0, na), rng.normal(0.0, 1.3, nb)
    c = stats.compare(a, b)
    df = na + nb - 2
    sp = math.sqrt(((na - 1) * np.var(a, ddof=1) + (nb - 1) * np.var(b, ddof=1)) / df)
    s = math.sqrt(1 / na + 1 / nb)
    t_obs = (a.mean() - b.mean()) / (sp * s)
    j = _j(df)
    assert c.hedges_g == pytest.approx(j * (a.mean() - b.mean()) / sp)
    assert c.g_ci_method == "noncentral t"
    low, high = c.g_ci_low / (j * s), c.g_ci_high / (j * s)
    assert scipy.stats.nct.cdf(t_obs, df, low) == pytest.approx(0.975, abs=1e-6)
    assert scipy.stats.nct.cdf(t_obs, df, high) == pytest.approx(0.025, abs=1e-6)
    assert c.g_ci_low < c.hedges_g < c.g_ci_high


def test_hedges_g_interval_approaches_the_normal_approximation_for_large_samples():
    rng = _rng(5)
    na = nb = 2000
    a, b = rng.normal(0.5, 1.0, na), rng.normal(0.0, 1.0, nb)
    c = stats.compare(a, b)
    g = c.hedges_g
    se = math.sqrt((na + nb) / (na * nb) + g * g / (2 * (na + nb)))  # Hedges & Olkin 1985
    z = scipy.stats.norm.ppf(0.975)
    assert c.g_ci_low == pytest.approx(g - z * se, abs=2e-3)
    assert c.g_ci_high == pytest.approx(g + z * se, abs=2e-3)


def test_constant_groups_one_sided_p_follows_the_direction():
    assert stats.compare([1.0] * 4, [0.0] * 4, alternative="greater").student.pvalue == 0.0
    assert stats.compare([1.0] * 4, [0.0] * 4, alternative="less").student.pvalue == 1.0
    assert stats.compare([0.0] * 4, [1.0] * 4, alternative="less").welch.pvalue == 0.0


# ----------------------------------------------------------------------------- paper options


def _two_method_rows(seed, conditions, n=60, mu=None, sd=None):
    rng = _rng(seed)
    mu = mu or {"Hebbian": 0.6, "Baseline": 0.58, "Other": 0.5}
    sd = sd or {}
    return {c: {m: rng.normal(v, sd.get(m, 0.05), n) for m, v in mu.items()} for c in conditions}


def test_paper_family_rule_adjusts_each_aggregate_test_by_the_pooled_conditions():
    grouped = _two_method_rows(1, ["10", "50", "100", "20"])
    res = stats.analyse_family(
        grouped, reference="Hebbian", aggregate_conditions=["10", "50", "100"], family_rule="paper"
    )
    agg = res.aggregate
    assert agg.family_rule == "paper" and res.family_rule == "paper"
    pooled = {
        m: np.concatenate([grouped[c][m] for c in ("10", "50", "100")])
        for m in ("Hebbian", "Baseline", "Other")
    }
    assert len(agg.reference_tests) == 2  # two comparisons, each with m = 3
    for t in agg.reference_tests:
        ref = scipy.stats.ttest_ind(pooled["Hebbian"], pooled[t.b])
        assert t.comparison.student.df == 358
        assert t.m == 3 and t.alone
        assert t.p_bonferroni == pytest.approx(min(1.0, 3 * ref.pvalue))
        assert t.p_holm == t.p_bonferroni
        welch = scipy.stats.ttest_ind(pooled["Hebbian"], pooled[t.b], equal_var=False)
        assert t.p_welch_bonferroni == pytest.approx(min(1.0, 3 * welch.pvalue))
    # the per-condition tests keep their family: every test of the table
    assert {t.m for t in res.reference_tests} == {8}


def test_paper_family_rule_over_six_pooled_conditions_gives_df_718_and_m_6():
    grouped = _two_method_rows(
        2,
        ["10", "50", "100", "linear", "bimodal", "rosenbrock"],
        mu={"Hebbian": 0.6, "Baseline": 0.59},
    )
    res = stats.analyse_family(
        grouped, reference="Hebbian", aggregate_conditions="all", family_rule="paper"
    )
    (t,) = res.aggregate.reference_tests
    pooled = {m: np.concatenate([grouped[c][m] for c in grouped]) for m in ("Hebbian", "Baseline")}
    ref = scipy.stats.ttest_ind(pooled["Hebbian"], pooled["Baseline"])
    assert t.comparison.student.df == 718 and t.m == 6
    assert t.p_bonferroni == pytest.approx(min(1.0, 6 * ref.pvalue))


def test_paper_family_rule_needs_an_aggregate_and_excludes_declared_sizes():
    grouped = _two_method_rows(3, ["a", "b"])
    with pytest.raises(ValueError, match="aggregate"):
        stats.analyse_family(grouped, reference="Hebbian", family_rule="paper")
    with pytest.raises(ValueError, match="paper"):
        stats.analyse_family(
            grouped,
            reference="Hebbian",
            aggregate_conditions="all",
            family_rule="paper",
            aggregate_family_size=6,
        )


def test_welch_decides_the_marker_when_asked():
    # A tiny, very noisy runner-up: Student's pooled variance is dominated by the big,
    # tight group and calls the gap significant; Welch's does not.
    rng = _rng(4)
    best = rng.normal(0.70, 0.01, 60)
    noisy = np.array([0.2, 0.9, 0.35, 0.75])  # mean 0.55, sd ~0.32
    grouped = {"c": {"A": best, "B": noisy}}
    student = scipy.stats.ttest_ind(best, noisy).pvalue
    welch = scipy.stats.ttest_ind(best, noisy, equal_var=False).pvalue
    assert student <= 0.05 < welch  # the data does what the test needs
    by_student = stats.analyse_family(grouped)
    by_welch = stats.analyse_family(grouped, test="welch")
    assert by_student.best["c"] == "A" == by_welch.best["c"]
    assert by_student.best_is_significant("c") is True
    assert by_welch.best_is_significant("c") is False
    assert by_welch.test_kind == "welch"


@pytest.mark.parametrize("higher_is_better", [True, False])
def test_one_sided_reference_tests_and_best_tests_towards_better(higher_is_better):
    grouped = _two_method_rows(
        6, ["x", "y"], n=20, mu={"Hebbian": 0.55, "Baseline": 0.54, "Other": 0.5}
    )
    res = stats.analyse_family(
        grouped, reference="Hebbian", alternative="less", higher_is_better=higher_is_better
    )
    for t in res.reference_tests:
        ref = scipy.stats.ttest_ind(
            grouped[t.condition]["Hebbian"], grouped[t.condition][t.b], alternative="less"
        )
        assert t.comparison.student.pvalue == pytest.approx(ref.pvalue)
    towards = "greater" if higher_is_better else "less"
    for t in res.best_tests:
        ref = scipy.stats.ttest_ind(
            grouped[t.condition][t.a], grouped[t.condition][t.b], alternative=towards
        )
        assert t.comparison.alternative == towards
        assert t.comparison.student.pvalue == pytest.approx(ref.pvalue)
        assert t.p_bonferroni == pytest.approx(min(1.0, len(res.best_tests) * ref.pvalue))


def test_tied_best_means_are_all_reported():
    grouped = {
        "c": {"A": np.array([0.1, 0.3]), "B": np.array([0.3, 0.1]), "C": np.array([0.0, 0.1])}
    }
    res = stats.analyse_family(grouped)
    assert res.best["c"] == "A" and res.best_tied["c"] == ("A", "B")
    low = stats.analyse_family(grouped, higher_is_better=False)
    assert low.best_tied["c"] == ("C",)


def test_grid_ties_are_all_best_and_welch_and_one_sided_apply():
    rng = _rng(9)
    same = rng.normal(0.5, 0.05, 30)
    data = {
        ("r1", "a"): same,
        ("r1", "b"): same[::-1].copy(),
        ("r2", "a"): rng.normal(0.3, 0.05, 30),
        ("r2", "b"): rng.normal(0.49, 0.05, 30),
    }
    res = stats.analyse_grid(data, alternative="greater", test="welch")
    assert {("r1", "a"), ("r1", "b")} <= res.best
    t = res.tests[("r2", "b")]
    ref = scipy.stats.ttest_ind(same, data[("r2", "b")], equal_var=False, alternative="greater")
    assert t.comparison.welch.pvalue == pytest.approx(ref.pvalue)
    assert (("r2", "b") in res.marked) == (min(1.0, ref.pvalue * res.m) > 0.05)
