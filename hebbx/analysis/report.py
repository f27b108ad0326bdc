"""The README's "paper vs hebbx" section, generated from a result store - never typed by hand.

`paper_vs_hebbx(store, profiles, values_file, claims_file)` renders, for every table of the
paper listed in hebbx/paper_values.toml, each method x condition cell as "paper | hebbx" for
each profile (mean +- std of the cell of the experiment's [[analysis]] of the same name, so
its `where` applies: sighted only in Scalability), then the paper's claims of significance
(hebbx/paper_claims.toml, hebbx.analysis.claims) with whether each reproduces, and where, when and
under which world preset each profile's numbers were made. `update_readme` replaces the text
between the markers below.
"""

from __future__ import annotations

import json
import math
import socket
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import partial
from pathlib import Path

from hebbx.analysis.claims import (
    PAPER_CLAIMS,
    check_claims,
    claims_markdown,
    effects_markdown,
    load_claims,
)
from hebbx.analysis.experiment_tables import AnalysisError, analysis_cells
from hebbx.analysis.tables import markdown_table, md_escape
from hebbx.core.atomic import atomic_write_text
from hebbx.core.methods import method_label
from hebbx.stats import describe

PAPER_VALUES = Path(__file__).resolve().parent.parent / "paper_values.toml"
START = "<!-- paper-vs-hebbx:start -->"
END = "<!-- paper-vs-hebbx:end -->"


@dataclass(frozen=True)
class Column:
    """One column of the report: a stored profile, where some of the paper's tables may be
    read from another experiment's [[analysis]] (one condition of a sensitivity experiment,
    e.g. Scalability under another start rule): (experiment, source experiment, analysis)."""

    profile: str
    substitutes: tuple[tuple[str, str, str], ...] = ()

    @property
    def label(self) -> str:
        if not self.substitutes:
            return self.profile
        return f"{self.profile}, " + ", ".join(f"{src}/{name}" for _, src, name in self.substitutes)

    def source(self, experiment: str) -> tuple[str, str]:
        """The (experiment, analysis name) this column reads the paper's table `experiment`
        from."""
        for table, src, name in self.substitutes:
            if table == experiment:
                return src, name
        return experiment, experiment


def parse_column(text: str) -> Column:
    """'PROFILE' or 'PROFILE:EXPERIMENT=SOURCE/ANALYSIS[,EXPERIMENT=SOURCE/ANALYSIS...]'."""
    profile, _, rest = text.partition(":")
    if not profile:
        raise ValueError(f"--column {text!r}: no profile before ':'")
    substitutes = []
    for part in filter(None, rest.split(",")):
        table, eq, source = part.partition("=")
        src, slash, name = source.partition("/")
        if not (eq and slash and table and src and name):
            raise ValueError(
                f"--column {text!r}: {part!r} is not EXPERIMENT=SOURCE_EXPERIMENT/ANALYSIS"
            )
        substitutes.append((table, src, name))
    return Column(profile, tuple(substitutes))


def _cells(store, experiment: str, profile: str, name: str | None = None) -> dict:
    """{condition: {method: values}} of the experiment's [[analysis]] named `name` (default:
    named like the experiment)."""
    name = experiment if name is None else name
    manifest = store.read_plan(experiment, profile)
    for analysis in (manifest or {}).get("analysis", []):
        if analysis.get("name") == name:
            try:
                grouped, _notes = analysis_cells(store, manifest, analysis)
            except AnalysisError:
                return {}
            return grouped or {}
    return {}


def _made(records) -> tuple[set, list, set]:
    """Hosts, start dates and short commits of ok metadata records."""
    hosts, dates, commits = set(), [], set()
    for rec in records:
        if rec.get("status") != "ok":
            continue
        hosts.add(rec.get("worker_host") or rec.get("host") or "?")
        if rec.get("start") is not None:
            dates.append(str(rec["start"])[:10])
        if rec.get("git_commit"):
            commits.add(str(rec["git_commit"])[:7])
    return hosts, dates, commits


def _referenced(store, records) -> list[dict]:
    """The metadata records of the stored jobs that these records' references resolved to
    (the evolutions whose controllers a retest deployed)."""
    wanted: dict[tuple[str, str], set[str]] = {}
    for rec in records:
        for source in json.loads(rec.get("sources") or "{}").values():
            if isinstance(source, dict) and source.get("job_id") and source.get("experiment"):
                key = (source["experiment"], source.get("profile") or "default")
                wanted.setdefault(key, set()).add(source["job_id"])
    out = []
    for (experiment, profile), ids in sorted(wanted.items()):
        try:
            rows = store.metadata(experiment, profile).to_pylist()
        except (OSError, ValueError):
            continue
        out += [r for r in rows if r["job_id"] in ids]
    return out


def _made_text(records, undated: str = "no stored jobs") -> str:
    hosts, dates, commits = _made(records)
    when = f"{min(dates)} to {max(dates)}" if dates else undated
    return (
        f"made on {', '.join(sorted(hosts)) or '-'} ({when}), hebbx commit(s) "
        f"{', '.join(sorted(commits)) or '-'}"
    )


def _provenance(store, experiments: Sequence[str], profile: str, label: str | None = None) -> str:
    """Hosts, dates, commits and world presets of the profile's stored jobs, and the commits
    and dates of the evolutions their controllers came from. MARL jobs have no swarm world:
    they get their own clause, so that the presets and dates are the swarm's."""
    records, marl, presets = [], {}, set()
    for experiment in experiments:
        manifest = store.read_plan(experiment, profile) or {"jobs": []}
        configs = {j["id"]: j.get("config") or {} for j in manifest["jobs"]}
        ok = [r for r in store.metadata(experiment, profile).to_pylist() if r.get("status") == "ok"]
        if manifest.get("kind") == "marl":
            if ok:
                marl[experiment] = ok
            continue
        for rec in ok:
            records.append(rec)
            world = configs.get(rec["job_id"], {}).get("world") or {}
            if isinstance(world, str):
                world = json.loads(world)
            presets.add(world.get("preset", "paper-text"))
    clauses = []
    if records or not marl:
        clause = f"world preset {', '.join(sorted(presets)) or '-'}; {_made_text(records)}"
        sources = _referenced(store, records)
        if sources:
            plural = "s" if len(sources) != 1 else ""
            clause += (
                f"; its controllers come from {len(sources)} evolution{plural} "
                f"{_made_text(sources, 'dates not stored')}"
            )
        clauses.append(clause)
    for experiment, recs in marl.items():
        clauses.append(f"{experiment} ({len(recs)} runs) {_made_text(recs)}")
    return f"`{label or profile}`: " + "; ".join(clauses) + "."


def paper_cells(table: dict) -> dict[str, list[tuple[float, float]]]:
    """The paper's (mean, std) per method and condition, in hebbx's units: divided by the
    table's `divide_by` of the condition (the paper's MARL sums over agents -> per agent).
    A cell given as a plain number is a mean the paper prints without a STD (std NaN)."""
    divide = table.get("divide_by", {})
    out = {}
    for method, cells in table["values"].items():
        row = []
        for cond, cell in zip(table["conditions"], cells, strict=True):
            mean, std = (cell, math.nan) if isinstance(cell, int | float) else cell
            row.append((mean / divide.get(cond, 1), std / divide.get(cond, 1)))
        out[method] = row
    return out


def row_keys(table: dict) -> list[str]:
    """A table's rows: the methods the paper prints, or for a table the paper draws without
    numbers (no `values`: hebbx's cells only, as the architecture grid) its `methods`."""
    return list(table["values"]) if "values" in table else list(table["methods"])


def column_label(table: dict, condition: str) -> str:
    return table.get("condition_labels", {}).get(condition, condition)


def _header(table: dict) -> list[str]:
    words = [
        table.get("row_header", "method"),
        *map(partial(column_label, table), table["conditions"]),
    ]
    return [md_escape(w) for w in words]


def _ours_text(values, mean_f: str, std_f: str) -> str:
    if values is None or len(values) == 0:
        return "not run"
    s = describe(values)
    spread = f" ± {s.std:{std_f}}" if s.n > 1 else ""  # no sd of one
    return f"{s.mean:{mean_f}}{spread} (N={s.n})"


def _placed(table: dict, ours: dict) -> dict[str, list[tuple[str, float | None]]]:
    """{method: [(condition, the number a null section places)]}: the paper's cell means, or
    in a table without the paper's numbers hebbx's own (None where not stored)."""
    if "values" in table:
        return {
            method: [(c, mean) for c, (mean, _std) in zip(table["conditions"], cells, strict=True)]
            for method, cells in paper_cells(table).items()
        }
    out = {}
    for method in table["methods"]:
        own = [ours.get(c, {}).get(method) for c in table["conditions"]]
        means = [describe(v).mean if v is not None and len(v) else None for v in own]
        out[method] = list(zip(table["conditions"], means, strict=True))
    return out


def row_label(table: dict, method: str) -> str:
    """A paper table's row name: its own `method_labels` (a table whose rows are not methods,
    as the ratio table's start distances), else the method's paper spelling."""
    return table.get("method_labels", {}).get(method) or method_label(method)


def _formats(table: dict) -> tuple[str, str]:
    decimals = table.get("decimals")
    return (".2f", ".3f") if decimals is None else (f".{decimals}f", f".{decimals}f")


def _rms_error_rows(table: dict, ours: dict[str, dict], labels: list[str]) -> list[list[str]]:
    """Per method and over every cell: the root mean square of hebbx's cell mean less the
    paper's, over the cells stored in each column (their count in brackets)."""
    rows = []
    every: dict[str, list[float]] = {label: [] for label in labels}
    for method, cells in paper_cells(table).items():
        row = [md_escape(row_label(table, method))]
        for label in labels:
            errors = []
            for cond, (mean, _std) in zip(table["conditions"], cells, strict=True):
                values = ours[label].get(cond, {}).get(method)
                if values is not None and len(values):
                    errors.append(describe(values).mean - mean)
            every[label] += errors
            row.append(_rms(errors))
        rows.append(row)
    rows.append(["all cells", *(_rms(every[label]) for label in labels)])
    return rows


def _rms(errors: list[float]) -> str:
    if not errors:
        return "not run"
    return f"{math.sqrt(math.fsum(e * e for e in errors) / len(errors)):.3f} ({len(errors)})"


# Which null level a paper cell sits at (a table's `null_interval`):
# - "trials" (the swarm tables): inside the 95% range of the null's own trials (2.5th to
#   97.5th percentile), which for a random genome is the spread of random controllers, and
#   for the others that of the starts and the noise. A paper cell is one controller's mean,
#   and the paper's world differs from hebbx's in details that move a level by a few
#   hundredths, so a level is read as a band, not as a mean;
# - "mean" (MARL): the paper's number is the mean of its N runs (the table's `n`), each of
#   which would be one draw of the null: the 95% t-interval of a mean of N such draws,
#   mean +- t(0.975, N - 1) sd / sqrt(N).
NULL_RANGE = (2.5, 97.5)
NULL_INTERVALS = ("trials", "mean")
_INTERVAL_WORDS = {
    "trials": "95% range of its trials",
    "mean": "95% interval of a mean of the paper's N draws",
}


def _null_interval(table: dict) -> str:
    """A values table's `null_interval` ("trials" unless set); "mean" needs the paper's `n`."""
    interval = table.get("null_interval", "trials")
    if interval not in NULL_INTERVALS:
        raise ValueError(f"null_interval: {interval!r}, expected one of {NULL_INTERVALS}")
    if interval == "mean" and not isinstance(table.get("n"), int):
        raise ValueError('null_interval = "mean": the table needs n, the paper\'s N per cell')
    return interval


@dataclass(frozen=True)
class NullLevel:
    name: str  # "standing still"
    mean: float
    low: float
    high: float
    n: int

    def holds(self, value: float) -> bool:
        return self.low <= value <= self.high


def null_levels(store, table: dict, profile: str) -> dict[tuple[str, str], list[NullLevel]]:
    """{(condition, method): the stored null levels of that cell}, from the table's
    `nulls` (label -> {experiment, analysis[, method][, condition]}) in paper_values.toml:
    each method's own null in the same condition; with `method` that null method's level for
    every method of the table (a MARL policy that does nothing is no method's own); with
    `condition` that condition of the null's analysis for every condition of the table (a
    null experiment whose conditions are its null kinds, as nulls_architecture's)."""
    import numpy as np
    import scipy.stats

    interval = _null_interval(table)
    out: dict[tuple[str, str], list[NullLevel]] = {}
    for name, where in table.get("nulls", {}).items():
        cells = _cells(store, where["experiment"], profile, where["analysis"])
        if "condition" in where:  # one of the null's conditions for all the table's
            picked = cells.get(where["condition"], {})
            cells = {cond: picked for cond in table["conditions"]} if picked else {}
        for cond, methods in cells.items():
            if "method" in where:  # one null method for all the table's methods
                methods = {m: methods.get(where["method"]) for m in row_keys(table)}
            for method, values in methods.items():
                if values is None or len(values) == 0:
                    continue
                stats = describe(values)
                if interval == "trials":
                    low, high = np.percentile(np.asarray(values, dtype=float), NULL_RANGE)
                else:
                    half = scipy.stats.t.ppf(0.975, table["n"] - 1) * stats.std / table["n"] ** 0.5
                    low, high = stats.mean - half, stats.mean + half
                level = NullLevel(name, stats.mean, float(low), float(high), len(values))
                out.setdefault((cond, method), []).append(level)
    return out


def nearest_null(levels: list[NullLevel], value: float) -> NullLevel | None:
    return min(levels, key=lambda lv: abs(lv.mean - value), default=None)


def _null_section(table: dict, title: str, levels: dict, label: str, ours: dict) -> list[str]:
    """The table of each paper cell's nearest null level in one column, and the list of the
    cells at a null level. `ours`: hebbx's own cells of the column ({condition: {method:
    values}}); a null level that hebbx's working controller reaches too (its mean inside the
    range) is marked so: a paper number there tells no failure apart from the method. A
    table without the paper's numbers places hebbx's own cell means instead."""
    mean_f, _ = _formats(table)
    papers = "values" in table
    whose = "the paper's" if papers else "hebbx's"
    rows, at, telling, placed = [], [], [], 0
    for method, cells in _placed(table, ours).items():
        row = [md_escape(row_label(table, method))]
        for cond, mean in cells:
            here = levels.get((cond, method), [])
            near = nearest_null(here, mean) if mean is not None else None
            if near is None:
                row.append("not run")
                continue
            placed += 1
            inside = [lv for lv in here if lv.holds(mean)]
            own = ours.get(cond, {}).get(method) if papers else None
            own_mean = describe(own).mean if own is not None and len(own) else None
            reached = [lv.name for lv in inside if own_mean is not None and lv.holds(own_mean)]
            names = ", ".join(lv.name for lv in inside)
            if inside:
                mark = f"**at: {names}**" + (
                    f" (hebbx's method too: {own_mean:{mean_f}})" if reached else ""
                )
            elif mean > max(lv.high for lv in here):
                mark = "above"
            elif mean < min(lv.low for lv in here):
                mark = "below"
            else:  # no level's interval, but no better than the best null either
                mark = "between null levels"
            row.append(
                f"{mean:{mean_f}}: {md_escape(near.name)} {near.mean:{mean_f}} "
                f"[{near.low:{mean_f}}, {near.high:{mean_f}}] {mark}"
            )
            if inside:
                cell = (
                    f"{row_label(table, method)} at {column_label(table, cond)} ({mean:{mean_f}})"
                )
                at.append(f"{cell}: {names}")
                unreached = [lv.name for lv in inside if lv.name not in reached]
                if own_mean is not None and unreached:
                    telling.append(f"{cell}: {', '.join(unreached)}")
        rows.append(row)
    lines = [
        f"{title}: null levels (`{label}`): {whose} number, the nearest null level of the "
        f"same method and cell (mean [{_INTERVAL_WORDS[_null_interval(table)]}]"
        f"), and where {whose} number lies: at a null level (inside that interval), "
        "above or below every level, or between null levels",
        "",
        *markdown_table(_header(table), rows),
        "",
    ]
    lines.append(
        f"{title} cells at a null level (`{label}`, {placed} cells with null levels): "
        + ("; ".join(at) if at else "none")
        + "."
    )
    if at and papers:
        lines.append("")
        lines.append(
            f"Of those, at a null level that hebbx's own method (stored in that cell) does not "
            f"reach (`{label}`; the paper's number is the null's, not the working method's): "
            + ("; ".join(telling) if telling else "none")
            + "."
        )
    return [*lines, ""]


def paper_vs_hebbx(
    store,
    profiles: str | Column | Sequence[str | Column],
    values_file: Path = PAPER_VALUES,
    claims_file: Path | None = PAPER_CLAIMS,
    readme: Path | None = None,
) -> str:
    """The report for these columns (a profile name, or a Column reading some tables from a
    sensitivity experiment), side by side; ``readme``: the file it is for (its last line
    names the command that writes it there)."""
    profiles = [profiles] if isinstance(profiles, str | Column) else list(profiles)
    columns = [c if isinstance(c, Column) else Column(c) for c in profiles]
    labels = [c.label for c in columns]
    paper = tomllib.loads(Path(values_file).read_text())
    shown = " | ".join(f"hebbx `{label}`" for label in labels)
    lines: list[str] = []
    for name, table in paper.items():
        experiment = table["experiment"]
        ours = {
            c.label: _cells(store, c.source(experiment)[0], c.profile, c.source(experiment)[1])
            for c in columns
        }
        title = table.get("title", name.capitalize())
        mean_f, std_f = _formats(table)
        papers = paper_cells(table) if "values" in table else {}
        lines.append(
            f"**{title}** (paper | {shown}; mean ± std, N per cell)"
            if papers  # else a table the paper draws without numbers: hebbx's cells only
            else f"**{title}** (the paper prints no number; {shown}; mean ± std, N per cell)"
        )
        rows = []
        for method in row_keys(table):
            row = [md_escape(row_label(table, method))]
            for i, cond in enumerate(table["conditions"]):
                parts = []
                if papers:
                    mean, std = papers[method][i]
                    spread = "" if math.isnan(std) else f" ± {std:{std_f}}"
                    parts.append(f"{mean:{mean_f}}{spread}")
                for label in labels:
                    parts.append(_ours_text(ours[label].get(cond, {}).get(method), mean_f, std_f))
                row.append(" \\| ".join(parts))
            rows.append(row)
        lines.append("")
        lines += [*markdown_table(_header(table), rows), ""]
        for c in columns if table.get("nulls") else ():
            levels = null_levels(store, table, c.profile)
            if levels:
                lines += _null_section(table, title, levels, c.label, ours[c.label])
        if "values" in table and (len(columns) > 1 or columns[0].substitutes):
            lines.append(
                f"{title}: error to the paper (root mean square of hebbx's cell "
                "mean less the paper's, over the stored cells; their count in brackets)"
            )
            lines.append("")
            error_header = ["method", *(f"`{label}`" for label in labels)]
            lines += [*markdown_table(error_header, _rms_error_rows(table, ours, labels)), ""]
    if claims_file is not None:
        tests = load_claims(claims_file)
        outcomes = {
            c.label: check_claims(store, c.profile, tests, source=c.source) for c in columns
        }
        lines.append(
            "**The paper's claims of significance** (one-sided Student t-tests on the cells "
            "above, as the paper's df show; a - b with its 95% CI)"
        )
        lines.append("")
        lines += [*claims_markdown(outcomes), ""]
        effects = effects_markdown(outcomes)
        if effects:
            lines.append(
                "**The paper's claims with the run as the unit** (one value per run: its final "
                "performance; one-sided tests, Hedges' g of a - b)"
            )
            lines.append("")
            lines += [*effects, ""]
    lines.append("hebbx numbers:")
    lines.append("")
    for c in columns:
        experiments = list(dict.fromkeys(c.source(t["experiment"])[0] for t in paper.values()))
        lines.append(f"- {_provenance(store, experiments, c.profile, c.label)}")
    lines.append("")
    # the whole command, so that the section can be made again as written
    words = [
        f"--column {c.profile}:" + ",".join(f"{t}={src}/{n}" for t, src, n in c.substitutes)
        if c.substitutes
        else f"--profile {c.profile}"
        for c in columns
    ]
    words.append(f"--results {store.root}")
    words += [f"--values {values_file}"] if Path(values_file) != PAPER_VALUES else []
    words += [f"--claims {claims_file}"] if claims_file not in (None, PAPER_CLAIMS) else []
    words += [f"--readme {readme}"] if readme is not None else []
    lines.append(
        f"Generated {datetime.now(UTC):%Y-%m-%d} on {socket.gethostname()} by "
        f"`hebbx report {' '.join(words)}`."
    )
    return "\n".join(lines)


def update_readme(readme: Path, text: str) -> None:
    body = readme.read_text()
    if START not in body or END not in body:
        raise ValueError(f"{readme}: markers {START} ... {END} not found")
    head, rest = body.split(START, 1)
    _, tail = rest.split(END, 1)
    atomic_write_text(readme, f"{head}{START}\n{text}\n{END}{tail}")
