"""The paper's claims checked on a store: each test's p-value, difference and verdict agree
with scipy on the stored trials, read here straight from the parquet table."""

from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pytest
from scipy import stats as sps
from typer.testing import CliRunner

from hebbx.analysis.claims import check_claims, claims_markdown, load_claims
from hebbx.cli import app
from hebbx.store import Store

SCALABILITY = """
[experiment]
name = "scalability"
kind = "retest"
seed = 3
[settings]
repetitions = 6
world = {arena = "circular", trial_s = 10.0}
[matrix]
controller = ["best:evolution/hebbian", "best:evolution/baseline"]
swarm_size = [10, 20]
world = [
  {arena = "circular", label = "sighted"},
  {arena = "circular", fault_prob = 1.0, label = "blind"},
]
[[analysis]]
name = "scalability"
where = {world = ["sighted"]}
table = "trials"
value = "fitness"
method = "controller"
condition = "swarm_size"
reference = "hebbian"

[[analysis]]
name = "scalability_blind"
where = {world = ["blind"]}
table = "trials"
value = "fitness"
method = "controller"
condition = "swarm_size"
reference = "hebbian"
"""

CLAIMS = """
[[claim]]
id = "per-size"
claim = "Hebbian beats Baseline"
paper = "p <= 0.4"
experiment = "scalability"
conditions = ["10", "20", "100"]
a = {method = "hebbian"}
b = {method = "baseline"}
alpha = 0.4

[[claim]]
id = "pooled"
claim = "Baseline beats Hebbian, pooled"
paper = "p <= 0.3"
experiment = "scalability"
conditions = ["10", "20"]
pooled = true
a = {method = "baseline"}
b = {method = "hebbian"}
alpha = 0.3
test = "welch"

[[claim]]
id = "drop"
claim = "Baseline at 20 beats Baseline at 10"
paper = "p <= 0.2"
experiment = "scalability"
conditions = ["10"]
a = {method = "baseline", condition = "20"}
b = {method = "baseline"}
alpha = 0.2
"""


def _store(tmp_path: Path, evolution: str) -> Path:
    results = tmp_path / "results"
    for name, text in {"evolution": evolution, "scalability": SCALABILITY}.items():
        spec = tmp_path / f"{name}.toml"
        spec.write_text(text)
        res = CliRunner().invoke(app, ["run", str(spec), "--results", str(results), "-j", "0"])
        assert res.exit_code == 0, res.output
    return results


@pytest.fixture(scope="module")
def stored(tmp_path_factory, tiny_evolution_spec):
    tmp = tmp_path_factory.mktemp("claims")
    (tmp / "claims.toml").write_text(CLAIMS)
    return _store(tmp, tiny_evolution_spec), tmp / "claims.toml"


def _sighted(results: Path, controller: str, size: str, sight: str = "sighted") -> np.ndarray:
    trials = Store(results).read_table("scalability", "default", "trials")
    keep = pc.and_(
        pc.and_(
            pc.equal(trials.column("world"), sight),
            pc.equal(trials.column("controller"), controller),
        ),
        pc.equal(pc.cast(trials.column("swarm_size"), "string"), size),
    )
    return trials.filter(keep).column("fitness").to_numpy()


def _verdict(diff: float, p_claimed: float, p_opposite: float, alpha: float) -> str:
    if diff > 0:
        return "yes" if p_claimed <= alpha else "direction only"
    return "reversed, significant" if p_opposite <= alpha else "reversed"


def test_each_claim_agrees_with_scipy_on_the_stored_trials(stored):
    results, claims = stored
    tests = load_claims(claims)
    assert [(t.claim_id, t.condition) for t in tests] == [
        ("per-size", "10"),
        ("per-size", "20"),
        ("per-size", "100"),
        ("pooled", "pooled: 10, 20"),
        ("drop", "10"),
    ]
    outcomes = check_claims(Store(results), "default", tests)
    samples = {
        "per-size/10": (_sighted(results, "hebbian", "10"), _sighted(results, "baseline", "10")),
        "per-size/20": (_sighted(results, "hebbian", "20"), _sighted(results, "baseline", "20")),
        "pooled/pooled: 10, 20": (
            np.concatenate([_sighted(results, "baseline", s) for s in ("10", "20")]),
            np.concatenate([_sighted(results, "hebbian", s) for s in ("10", "20")]),
        ),
        "drop/10": (_sighted(results, "baseline", "20"), _sighted(results, "baseline", "10")),
    }
    for o in outcomes:
        key = f"{o.test.claim_id}/{o.test.condition}"
        if key == "per-size/100":
            assert o.verdict == "not run"
            assert o.missing == ("scalability/hebbian/100", "scalability/baseline/100")
            continue
        a, b = samples[key]
        assert len(a) == len(b) == (12 if "pooled" in key else 6)
        welch = o.test.test == "welch"
        ref = sps.ttest_ind(a, b, equal_var=not welch, alternative="greater")
        opposite = sps.ttest_ind(a, b, equal_var=not welch, alternative="less")
        assert o.n_a == len(a) and o.n_b == len(b)
        assert o.diff == pytest.approx(a.mean() - b.mean(), abs=1e-12)
        assert o.pvalue == pytest.approx(ref.pvalue, rel=1e-9)
        assert o.df == pytest.approx(ref.df, rel=1e-9)
        two = sps.ttest_ind(a, b, equal_var=not welch).confidence_interval(0.95)
        assert o.ci == pytest.approx((two.low, two.high), rel=1e-9)
        assert o.verdict == _verdict(a.mean() - b.mean(), ref.pvalue, opposite.pvalue, o.test.alpha)


def test_claims_table_has_a_row_per_test_and_a_tally_per_profile(stored):
    results, claims = stored
    tests = load_claims(claims)
    outcomes = check_claims(Store(results), "default", tests)
    lines = claims_markdown({"default": outcomes, "again": outcomes})
    rows = [line for line in lines if line.startswith("| ") and "---" not in line]
    assert len(rows) == 1 + len(tests)  # header + one per test
    tally = [line for line in lines if line.startswith("`default`:")]
    assert tally and "4 of 5 tests could run" in tally[0] and "not run 1" in tally[0]
    # the swarm half counted apart (these claims are all the swarm's: no MARL part)
    assert "(swarm: 4 of 5 tests could run" in tally[0] and "MARL" not in tally[0]


def test_report_puts_profiles_side_by_side_with_the_claims(stored, tmp_path):
    results, claims = stored
    readme = tmp_path / "README.md"
    readme.write_text("a\n<!-- paper-vs-hebbx:start -->\nold\n<!-- paper-vs-hebbx:end -->\nz\n")
    res = CliRunner().invoke(
        app,
        ["report", "-p", "default", "-p", "default", "--results", str(results)]
        + ["--claims", str(claims), "--readme", str(readme)],
    )
    assert res.exit_code == 0, res.output
    text = readme.read_text()
    hebbian = _sighted(results, "hebbian", "10")
    ours = f"{hebbian.mean():.2f} ± {np.std(hebbian, ddof=1):.3f} (N=6)"
    row = next(line for line in text.splitlines() if line.startswith("| Hebbian |"))
    # the paper's 10-robot cell, then the same stored (sighted only) cell for each profile
    assert f"0.77 ± 0.020 \\| {ours} \\| {ours}" in row
    assert "world preset paper-text" in text
    assert text.count("Hebbian beats Baseline") == 3


def test_a_bad_claims_file_names_the_file_and_key(tmp_path):
    bad = tmp_path / "claims.toml"
    bad.write_text(CLAIMS.replace("alpha = 0.2", "alpha = 2.0"))
    with pytest.raises(ValueError, match=r"claims.toml: claim\[2\].alpha: must be in \(0, 1\)"):
        load_claims(bad)


def test_a_claim_reads_the_analysis_it_names(stored, tmp_path):
    """`analysis = NAME`: the claim's samples are that [[analysis]]'s cells (here the blind
    trials), not those of the analysis named as the experiment (the sighted ones)."""
    results, _claims = stored
    path = tmp_path / "blind_claims.toml"
    path.write_text(
        """
[[claim]]
id = "blind"
claim = "Hebbian beats Baseline, blind"
paper = "p <= 0.4"
experiment = "scalability"
analysis = "scalability_blind"
conditions = ["10"]
a = {method = "hebbian"}
b = {method = "baseline"}
alpha = 0.4
"""
    )
    (outcome,) = check_claims(Store(results), "default", load_claims(path))
    a, b = (_sighted(results, c, "10", "blind") for c in ("hebbian", "baseline"))
    sighted = [_sighted(results, c, "10") for c in ("hebbian", "baseline")]
    assert a.mean() - b.mean() != pytest.approx(sighted[0].mean() - sighted[1].mean())
    ref = sps.ttest_ind(a, b, alternative="greater")
    assert (outcome.n_a, outcome.n_b) == (len(a), len(b)) == (6, 6)
    assert outcome.diff == pytest.approx(a.mean() - b.mean(), abs=1e-12)
    assert outcome.pvalue == pytest.approx(ref.pvalue, rel=1e-9)
    bad = tmp_path / "bad_claims.toml"
    bad.write_text(path.read_text().replace('"scalability_blind"', "3"))
    with pytest.raises(ValueError, match=r"claim\[0\].analysis: must name an \[\[analysis\]\]"):
        load_claims(bad)


def test_a_column_reads_a_table_and_its_claims_from_another_analysis(stored):
    """--column PROFILE:scalability=scalability/scalability_blind: the Scalability cells and
    the claims on them come from the blind analysis; the error to the paper is the root mean
    square of cell mean less the paper's mean over the stored cells (here 10 and 20)."""
    results, claims = stored
    res = CliRunner().invoke(
        app,
        ["report", "-p", "default", "--results", str(results), "--claims", str(claims)]
        + ["--column", "default:scalability=scalability/scalability_blind"],
    )
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    sighted, blind = (_sighted(results, "hebbian", "10", s) for s in ("sighted", "blind"))
    cell = [f"{v.mean():.2f} ± {np.std(v, ddof=1):.3f} (N=6)" for v in (sighted, blind)]
    row = next(line for line in lines if line.startswith("| Hebbian |"))
    assert f"0.77 ± 0.020 \\| {cell[0]} \\| {cell[1]}" in row
    errors = next(
        line
        for line in lines[lines.index(row) :]
        if line.startswith("| Hebbian |") and "(2)" in line
    )
    paper = {"10": 0.77, "20": 0.77}  # hebbx/paper_values.toml, Hebbian
    rms = [
        np.sqrt(
            np.mean([(_sighted(results, "hebbian", n, s).mean() - paper[n]) ** 2 for n in paper])
        )
        for s in ("sighted", "blind")
    ]
    assert errors == f"| Hebbian | {rms[0]:.3f} (2) | {rms[1]:.3f} (2) |"
    a, b = _sighted(results, "hebbian", "10", "blind"), _sighted(results, "baseline", "10", "blind")
    p = sps.ttest_ind(a, b, alternative="greater").pvalue
    claim = next(line for line in lines if line.startswith("| Hebbian beats Baseline | 10 |"))
    verdicts = claim.split(" | ")
    shown = f"{p:.1e}" if p < 0.001 else f"{p:.3f}"
    assert f"p = {shown}" in verdicts[-2]


def test_a_malformed_column_is_one_line_exit_2(stored):
    results, _claims = stored
    res = CliRunner().invoke(
        app, ["report", "--results", str(results), "--column", "default:scalability=nowhere"]
    )
    assert res.exit_code == 2
    assert "is not EXPERIMENT=SOURCE_EXPERIMENT/ANALYSIS" in res.output


def test_the_tally_counts_the_swarm_the_architecture_grid_and_marl_apart():
    from hebbx.analysis.claims import Outcome, Test

    def outcome(experiment: str, verdict: str) -> Outcome:
        cells = ((experiment, "a", "all"),)
        test = Test(experiment, f"{experiment} claim", "p", "all", 0.05, "student", cells, cells)
        return Outcome(test, verdict)

    outcomes = [
        outcome("scalability", "yes"),
        outcome("architecture", "reversed"),
        outcome("architecture", "not run"),
        outcome("marl", "yes"),
    ]
    (tally,) = [line for line in claims_markdown({"p": outcomes}) if line.startswith("`p`:")]
    assert "(swarm: 1 of 1 tests could run, yes 1;" in tally
    assert "architecture grid: 1 of 2 tests could run, reversed 1, not run 1;" in tally
    assert "MARL: 1 of 1 tests could run, yes 1)" in tally
