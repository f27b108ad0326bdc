"""The README's "paper vs hebbx" section, generated from a result store - never typed by hand.

`paper_vs_hebbx(store, profiles, values_file, claims_file)` renders, for every table of the
paper listed in hebbx/paper_values.toml, each method x condition cell as "paper | hebbx" for
each profile (mean +- std of the cell of the experiment's [[analysis]] of the same name, so
its `where` applies: sighted only in Scalability), then the paper's claims of significance
(hebbx/paper_claims.toml, hebbx.claims) with whether each reproduces, and where, when and
under which world preset each profile's numbers were made. `update_readme` replaces the text
between the markers below.
"""

from __future__ import annotations

import json
import socket
import tomllib
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

from hebbx.atomic import atomic_write_text
from hebbx.claims import PAPER_CLAIMS, check_claims, claims_markdown, load_claims
from hebbx.experiment_tables import AnalysisError, analysis_cells
from hebbx.methods import method_label
from hebbx.stats import describe
from hebbx.tables import markdown_table, md_escape

PAPER_VALUES = Path(__file__).with_name("paper_values.toml")
START = "<!-- paper-vs-hebbx:start -->"
END = "<!-- paper-vs-hebbx:end -->"


def _cells(store, experiment: str, profile: str) -> dict:
    """{condition: {method: values}} of the experiment's [[analysis]] named like it."""
    manifest = store.read_plan(experiment, profile)
    for analysis in (manifest or {}).get("analysis", []):
        if analysis.get("name") == experiment:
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


def _provenance(store, experiments: Sequence[str], profile: str) -> str:
    """Hosts, dates, commits and world presets of the profile's stored jobs, and the commits
    and dates of the evolutions their controllers came from."""
    records, presets = [], set()
    for experiment in experiments:
        manifest = store.read_plan(experiment, profile) or {"jobs": []}
        configs = {j["id"]: j.get("config") or {} for j in manifest["jobs"]}
        for rec in store.metadata(experiment, profile).to_pylist():
            if rec.get("status") != "ok":
                continue
            records.append(rec)
            world = configs.get(rec["job_id"], {}).get("world") or {}
            if isinstance(world, str):
                world = json.loads(world)
            presets.add(world.get("preset", "paper-text"))
    hosts, dates, commits = _made(records)
    when = f"{min(dates)} to {max(dates)}" if dates else "no stored jobs"
    text = (
        f"`{profile}`: world preset {', '.join(sorted(presets)) or '-'}; made on "
        f"{', '.join(sorted(hosts)) or '-'} ({when}), hebbx commit(s) "
        f"{', '.join(sorted(commits)) or '-'}"
    )
    sources = _referenced(store, records)
    if sources:
        s_hosts, s_dates, s_commits = _made(sources)
        s_when = f"{min(s_dates)} to {max(s_dates)}" if s_dates else "dates not stored"
        plural = "s" if len(sources) != 1 else ""
        text += (
            f"; its controllers come from {len(sources)} evolution{plural} made on "
            f"{', '.join(sorted(s_hosts)) or '-'} ({s_when}), hebbx commit(s) "
            f"{', '.join(sorted(s_commits)) or '-'}"
        )
    return text + "."


def paper_vs_hebbx(
    store,
    profiles: str | Sequence[str],
    values_file: Path = PAPER_VALUES,
    claims_file: Path | None = PAPER_CLAIMS,
) -> str:
    profiles = [profiles] if isinstance(profiles, str) else list(profiles)
    paper = tomllib.loads(Path(values_file).read_text())
    shown = " | ".join(f"hebbx `{p}`" for p in profiles)
    lines: list[str] = []
    for name, table in paper.items():
        experiment = table["experiment"]
        ours = {p: _cells(store, experiment, p) for p in profiles}
        lines.append(f"**{name.capitalize()}** (paper | {shown}; mean ± std, N per cell)")
        lines.append("")
        header = [md_escape(h) for h in ["method", *table["conditions"]]]
        rows = []
        for method, cells in table["values"].items():
            row = [md_escape(method_label(method))]
            for cond, (mean, std) in zip(table["conditions"], cells, strict=True):
                parts = [f"{mean:.2f} ± {std:.3f}"]
                for p in profiles:
                    values = ours[p].get(cond, {}).get(method)
                    if values is None or len(values) == 0:
                        parts.append("not run")
                    else:
                        s = describe(values)
                        parts.append(f"{s.mean:.2f} ± {s.std:.3f} (N={s.n})")
                row.append(" \\| ".join(parts))
            rows.append(row)
        lines += [*markdown_table(header, rows), ""]
    if claims_file is not None:
        tests = load_claims(claims_file)
        outcomes = {p: check_claims(store, p, tests) for p in profiles}
        lines.append(
            "**The paper's claims of significance** (one-sided Student t-tests on the cells "
            "above, as the paper's df show; a - b with its 95% CI)"
        )
        lines.append("")
        lines += [*claims_markdown(outcomes), ""]
    experiments = [t["experiment"] for t in paper.values()]
    lines.append("hebbx numbers:")
    lines.append("")
    lines += [f"- {_provenance(store, experiments, p)}" for p in profiles]
    lines.append("")
    lines.append(
        f"Generated {datetime.now(UTC):%Y-%m-%d} on {socket.gethostname()} by "
        f"`hebbx report {' '.join('--profile ' + p for p in profiles)}`."
    )
    return "\n".join(lines)


def update_readme(readme: Path, text: str) -> None:
    body = readme.read_text()
    if START not in body or END not in body:
        raise ValueError(f"{readme}: markers {START} ... {END} not found")
    head, rest = body.split(START, 1)
    _, tail = rest.split(END, 1)
    atomic_write_text(readme, f"{head}{START}\n{text}\n{END}{tail}")
