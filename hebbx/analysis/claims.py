"""Does each of the paper's claims of significance reproduce on a stored profile?

hebbx/paper_claims.toml lists the claims (`a` beats `b`, at level alpha, per condition or on
the conditions pooled). `check_claims` tests each on the cells of the stored experiments'
[[analysis]] tables (hebbx.stats.compare, one-sided as the claim is) and gives a verdict:

- "yes": the difference has the claimed sign and p <= alpha;
- "direction only": the claimed sign, p > alpha;
- "reversed": the opposite sign ("reversed, significant" when the opposite one-sided test
  has p <= alpha);
- "too few to test": every cell is stored but a side has fewer than 2 values (a run-level
  claim while its runs are still being made), so no t-test exists; a - b is shown;
- "not run": a cell the claim needs is not stored.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hebbx.analysis.experiment_tables import AnalysisError, analysis_cells
from hebbx.analysis.tables import markdown_table, md_escape
from hebbx.stats import compare

PAPER_CLAIMS = Path(__file__).resolve().parent.parent / "paper_claims.toml"
_TESTS = ("student", "welch")


@dataclass(frozen=True)
class Test:
    """One test of one claim: `a` beats `b` on `condition` (a label; "pooled: ..." for an
    aggregate)."""

    claim_id: str
    claim: str
    paper: str
    condition: str
    alpha: float
    test: str
    a: tuple[tuple[str, str, str], ...]  # (experiment, method, condition) cells pooled
    b: tuple[tuple[str, str, str], ...]
    unit: str = "trial"  # "run": one value per run; the report adds Welch's p and g
    analysis: str | None = None  # the experiment's [[analysis]] read (default: its namesake)


@dataclass(frozen=True)
class Outcome:
    test: Test
    verdict: str
    n_a: int = 0
    n_b: int = 0
    diff: float = math.nan
    ci: tuple[float, float] = (math.nan, math.nan)
    df: float = math.nan
    pvalue: float = math.nan
    missing: tuple[str, ...] = ()
    welch_p: float = math.nan  # one-sided, beside the claim's own test
    g: float = math.nan  # Hedges' g (a - b) with its 95% CI
    g_ci: tuple[float, float] = (math.nan, math.nan)


def _fail(path: Path, where: str, problem: str) -> ValueError:
    return ValueError(f"{path}: {where}: {problem}")


def _cells_of(side: dict, members: list[tuple[str, str]]) -> tuple[tuple[str, str, str], ...]:
    """The (experiment, method, condition) cells of one side: its fixed condition, if it
    names one, else each member's."""
    fixed = side.get("condition")
    cells = ((e, side["method"], fixed if fixed is not None else c) for e, c in members)
    return tuple(dict.fromkeys(cells))


def load_claims(path: Path = PAPER_CLAIMS) -> list[Test]:
    """The claims file expanded into one Test per condition (or one per pooled claim)."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: {exc}") from None
    tests: list[Test] = []
    for i, claim in enumerate(raw.get("claim", [])):
        at = f"claim[{i}]"
        for key in ("id", "claim", "paper", "experiment", "conditions", "a", "b", "alpha"):
            if key not in claim:
                raise _fail(path, f"{at}.{key}", "missing")
        alpha = claim["alpha"]
        if not isinstance(alpha, float | int) or not 0 < alpha < 1:
            raise _fail(path, f"{at}.alpha", f"must be in (0, 1), not {alpha!r}")
        test = claim.get("test", "student")
        if test not in _TESTS:
            raise _fail(path, f"{at}.test", f"must be one of {', '.join(_TESTS)}")
        unit = claim.get("unit", "trial")
        if unit not in ("trial", "run"):
            raise _fail(path, f"{at}.unit", "must be trial or run")
        analysis = claim.get("analysis")
        if analysis is not None and (not isinstance(analysis, str) or not analysis):
            raise _fail(path, f"{at}.analysis", "must name an [[analysis]] of the experiment")
        experiments = claim["experiment"]
        if isinstance(experiments, str):
            experiments = [experiments]
            conditions = {experiments[0]: claim["conditions"]}
        else:
            conditions = claim["conditions"]
            if not isinstance(conditions, dict) or set(conditions) != set(experiments):
                raise _fail(path, f"{at}.conditions", "needs one list per experiment")
        for side in ("a", "b"):
            if "method" not in claim[side]:
                raise _fail(path, f"{at}.{side}.method", "missing")

        pairs = [(e, c) for e in experiments for c in conditions[e]]
        groups = (
            [("pooled: " + ", ".join(c for _, c in pairs), pairs)]
            if claim.get("pooled", False)
            else [(c, [(e, c)]) for e, c in pairs]
        )
        for label, members in groups:
            tests.append(
                Test(
                    claim["id"],
                    claim["claim"],
                    claim["paper"],
                    label,
                    float(alpha),
                    test,
                    _cells_of(claim["a"], members),
                    _cells_of(claim["b"], members),
                    unit,
                    analysis,
                )
            )
    return tests


class _Cells:
    """The stored cells {condition: {method: values}} of each experiment's [[analysis]] of
    the same name in one profile, read once."""

    def __init__(self, store, profile: str, source=None) -> None:
        self.store, self.profile = store, profile
        # experiment -> (experiment, analysis) its cells are read from (report.Column.source)
        self.source = source or (lambda experiment: (experiment, experiment))
        self._cache: dict[str, dict] = {}

    def get(self, experiment: str, analysis: str | None = None) -> dict:
        key = (experiment, analysis)
        if key not in self._cache:
            stored, name = self.source(experiment)
            if analysis is not None and (stored, name) == (experiment, experiment):
                name = analysis  # the claim's own analysis, unless the column reads another
            manifest = self.store.read_plan(stored, self.profile)
            analyses = [a for a in (manifest or {}).get("analysis", []) if a.get("name") == name]
            grouped = None
            if analyses:
                try:
                    grouped, _notes = analysis_cells(self.store, manifest, analyses[0])
                except AnalysisError:
                    grouped = None  # nothing stored yet
            self._cache[key] = grouped or {}
        return self._cache[key]

    def sample(self, cells, analysis: str | None = None) -> tuple[np.ndarray, list[str]]:
        parts, missing = [], []
        for exp, method, cond in cells:
            values = self.get(exp, analysis).get(cond, {}).get(method)
            if values is None or len(values) == 0:
                missing.append(f"{exp}/{method}/{cond}")
            else:
                parts.append(np.asarray(values, dtype=float))
        return (np.concatenate(parts) if parts else np.empty(0)), missing


TOO_FEW = "too few to test"
UNTESTED = ("not run", TOO_FEW)


def check_claims(store, profile: str, tests: list[Test], source=None) -> list[Outcome]:
    """Each test on the profile's stored cells; `source(experiment)` may name another
    (experiment, analysis) to read an experiment's cells from (report.Column)."""
    cells = _Cells(store, profile, source)
    out = []
    for test in tests:
        a, missing_a = cells.sample(test.a, test.analysis)
        b, missing_b = cells.sample(test.b, test.analysis)
        if missing_a or missing_b:
            out.append(Outcome(test, "not run", missing=tuple(missing_a + missing_b)))
            continue
        if min(len(a), len(b)) < 2:
            diff = float(np.mean(a) - np.mean(b))
            out.append(Outcome(test, TOO_FEW, len(a), len(b), diff))
            continue
        c = compare(a, b, alternative="greater")
        t = c.student if test.test == "student" else c.welch
        if c.mean_diff > 0:
            verdict = "yes" if t.pvalue <= test.alpha else "direction only"
        else:
            opposite = compare(a, b, alternative="less")
            p_rev = (opposite.student if test.test == "student" else opposite.welch).pvalue
            verdict = "reversed, significant" if p_rev <= test.alpha else "reversed"
        out.append(
            Outcome(
                test,
                verdict,
                c.n_a,
                c.n_b,
                c.mean_diff,
                (t.ci_low, t.ci_high),
                t.df,
                t.pvalue,
                welch_p=c.welch.pvalue,
                g=c.hedges_g,
                g_ci=(c.g_ci_low, c.g_ci_high),
            )
        )
    return out


def effects_markdown(outcomes_by_profile: dict[str, list[Outcome]]) -> list[str]:
    """The claims tested with the run as the unit (unit = "run"), one row per test and
    profile: n per side, a - b, the claim's one-sided p, Welch's, Hedges' g with its 95% CI,
    and the verdict. Empty when there are none."""
    rows = []
    for profile, outcomes in outcomes_by_profile.items():
        for o in outcomes:
            if o.test.unit != "run":
                continue
            if o.verdict == "not run":
                cells = ["-", "-", "-", "-", "-"]
            elif o.verdict == TOO_FEW:
                cells = [f"{o.n_a} / {o.n_b}", f"{o.diff:+.2f}", "-", "-", "-"]
            else:
                low, high = o.g_ci
                cells = [
                    f"{o.n_a} / {o.n_b}",
                    f"{o.diff:+.2f}",
                    _p(o.pvalue),
                    _p(o.welch_p),
                    f"{o.g:+.2f} [{low:+.2f}, {high:+.2f}]",
                ]
            rows.append(
                [
                    md_escape(o.test.claim),
                    md_escape(o.test.paper),
                    f"`{profile}`",
                    *cells,
                    o.verdict,
                ]
            )
    if not rows:
        return []
    header = [
        "claim",
        "paper",
        "profile",
        "runs a / b",
        "a - b",
        "p (Student)",
        "p (Welch)",
        "Hedges' g [95% CI]",
        "reproduces?",
    ]
    return markdown_table([md_escape(h) for h in header], rows)


def _p(p: float) -> str:
    return "-" if math.isnan(p) else (f"{p:.1e}" if p < 0.001 else f"{p:.3f}")


def _cell(o: Outcome) -> str:
    if o.verdict == "not run":
        return "not run"
    if o.verdict == TOO_FEW:
        return f"{o.diff:+.3f}, n = {o.n_a} / {o.n_b}"
    low, high = o.ci
    return f"{o.diff:+.3f} [{low:+.3f}, {high:+.3f}], p = {_p(o.pvalue)}"


def claims_markdown(outcomes_by_profile: dict[str, list[Outcome]]) -> list[str]:
    """One row per test: the claim, the paper's bound, then per profile the difference
    a - b with its 95% CI, the one-sided p, and the verdict; then a tally per profile."""
    profiles = list(outcomes_by_profile)
    header = ["claim", "condition", "paper"]
    for p in profiles:
        header += [f"`{p}`: a - b [95% CI], p", f"`{p}`: reproduces?"]
    rows = []
    columns = list(zip(*outcomes_by_profile.values(), strict=True))
    for per_profile in columns:
        test = per_profile[0].test
        row = [md_escape(test.claim), md_escape(test.condition), md_escape(test.paper)]
        for o in per_profile:
            row += [md_escape(_cell(o)), o.verdict]
        rows.append(row)
    lines = markdown_table([md_escape(h) if "`" not in h else h for h in header], rows)
    for p, outcomes in outcomes_by_profile.items():
        # the paper's two halves counted apart too, and its appendix's architecture grid
        halves = {"swarm": [], "architecture grid": [], "MARL": []}
        for o in outcomes:
            halves[_half(o.test)].append(o)
        parts = "; ".join(f"{half}: {_tally(part)}" for half, part in halves.items() if part)
        lines.append("")
        lines.append(f"`{p}`: {_tally(outcomes)} ({parts}).")
    return lines


def _half(test: Test) -> str:
    experiments = {cell[0] for cell in test.a}
    if experiments == {"marl"}:
        return "MARL"
    return "architecture grid" if experiments == {"architecture"} else "swarm"


def _tally(outcomes: list[Outcome]) -> str:
    """``ran of all tests could run; verdict count, ...``"""
    counts: dict[str, int] = {}
    for o in outcomes:
        counts[o.verdict] = counts.get(o.verdict, 0) + 1
    ran = len(outcomes) - sum(counts.get(v, 0) for v in UNTESTED)
    tally = ", ".join(f"{v} {n}" for v, n in counts.items())
    return f"{ran} of {len(outcomes)} tests could run, {tally}"
