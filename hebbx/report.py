"""The README's "paper vs hebbx" table, generated from a result store - never typed by hand.

`paper_vs_hebbx(store, profile, values_file)` renders, for every table of the paper listed in
hebbx/paper_values.toml, each method x condition cell as "paper | hebbx" (mean +- std),
with where and when the hebbx numbers were made (host, dates of the jobs, profile).
`update_readme` replaces the text between the markers below.
"""

from __future__ import annotations

import socket
import tomllib
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from hebbx.atomic import atomic_write_text
from hebbx.methods import method_label
from hebbx.stats import describe
from hebbx.tables import markdown_table, md_escape

PAPER_VALUES = Path(__file__).with_name("paper_values.toml")
START = "<!-- paper-vs-hebbx:start -->"
END = "<!-- paper-vs-hebbx:end -->"


def _cells(store, experiment: str, profile: str, axis: str):
    trials = store.read_table(experiment, profile, "trials")
    if trials is None:
        return None, None
    methods = np.array(trials.column("controller").to_pylist())
    conds = np.array(trials.column(axis).to_pylist())
    fitness = trials.column("fitness").to_numpy()
    meta = store.metadata(experiment, profile).to_pylist()
    return (methods, conds, fitness), meta


def paper_vs_hebbx(store, profile: str, values_file: Path) -> str:
    paper = tomllib.loads(Path(values_file).read_text())
    lines: list[str] = []
    hosts, dates = set(), []
    for name, table in paper.items():
        data, meta = _cells(store, table["experiment"], profile, table["condition_axis"])
        lines.append(f"**{name.capitalize()}** (paper | hebbx, mean ± std, N per cell)")
        lines.append("")
        header = [md_escape(h) for h in ["method", *table["conditions"]]]
        rows = []
        for method, cells in table["values"].items():
            row = [md_escape(method_label(method))]
            for cond, (mean, std) in zip(table["conditions"], cells, strict=True):
                ours = "not run"
                if data is not None:
                    sel = (data[0] == method) & (data[1] == cond)
                    if sel.any():
                        s = describe(data[2][sel])
                        ours = f"{s.mean:.2f} ± {s.std:.3f} (N={s.n})"
                row.append(f"{mean:.2f} ± {std:.3f} \\| {ours}")
            rows.append(row)
        lines += [*markdown_table(header, rows), ""]
        for rec in meta or []:
            if rec.get("status") == "ok":
                hosts.add(rec.get("worker_host") or rec.get("host") or "?")
                if rec.get("start") is not None:
                    dates.append(str(rec["start"])[:10])
    when = f"{min(dates)} to {max(dates)}" if dates else "no stored jobs"
    lines.append(
        f"hebbx numbers: profile `{profile}`, made on {', '.join(sorted(hosts)) or '-'}"
        f" ({when}); table generated {datetime.now(UTC):%Y-%m-%d} on "
        f"{socket.gethostname()} by `hebbx report --profile {profile}`."
    )
    return "\n".join(lines)


def update_readme(readme: Path, text: str) -> None:
    body = readme.read_text()
    if START not in body or END not in body:
        raise ValueError(f"{readme}: markers {START} ... {END} not found")
    head, rest = body.split(START, 1)
    _, tail = rest.split(END, 1)
    atomic_write_text(readme, f"{head}{START}\n{text}\n{END}{tail}")
