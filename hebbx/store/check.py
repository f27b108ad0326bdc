"""`hebbx check`: a read-only scrub of a whole store, as `git fsck` or a ZFS scrub is.

Every parquet file is read to its last page (each page's checksum verified, as the store's
readers verify it) and every commit is checked: each metadata row (one per per-job file,
naming its own job), each table it names (present, and holding the number of rows its
``rows`` says). A damaged file is listed with the jobs whose data it holds and the command
that repairs it (`hebbx run SPEC --verify`, which moves it aside and reruns its jobs).
Nothing is written, moved or locked; no cache is used or refreshed. Damage in what readers
ignore (a cache, an orphan table file of a crashed commit, a part's rows of jobs stored
again since) is noted, not counted.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa

from hebbx.store import Store
from hebbx.store.damage import (
    Damage,
    describe,
    first_line,
    job_row_counts,
    row_count_errors,
    rows_said,
)
from hebbx.store.files import read_parquet
from hebbx.store.layout import (
    INDEX_FILE,
    INDEX_SEGMENTS,
    LAYOUT_FILE,
    METADATA,
    PLAN_FILE,
    RESERVED_DIRS,
    RESERVED_EXPERIMENTS,
    StoreError,
    layout_version,
    part_name,
    part_number,
)

LISTED_JOBS = 5  # job ids named per damaged file; the rest counted
_ROW_COLUMNS = ("job_id", "status", "tables", "rows")  # what a commit is checked by


@dataclass
class Checked:
    """What `check_store` found in one EXPERIMENT/PROFILE folder."""

    experiment: str
    profile: str
    jobs: int = 0  # stored (ok) jobs
    files: int = 0  # parquet files read to their end
    bytes: int = 0
    damaged: list[Damage] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # harmless: caches, orphans, corrupt/


@dataclass
class StoreCheck:
    root: Path
    folders: list[Checked]
    seconds: float

    @property
    def damaged(self) -> list[Damage]:
        return [d for c in self.folders for d in c.damaged]

    def total(self) -> str:
        """The last line: what was read, how long it took, what was found."""
        jobs = {j for d in self.damaged for j in d.jobs}
        found = (
            f"{_count(len(self.damaged), 'damaged file')} ({_count(len(jobs), 'job')})"
            if self.damaged
            else "no damage"
        )
        return (
            f"checked {_count(len(self.folders), 'experiment folder')}, "
            f"{sum(c.jobs for c in self.folders)} jobs, {sum(c.files for c in self.folders)} "
            f"files ({_mb(sum(c.bytes for c in self.folders))}) in {self.seconds:.1f} s: {found}"
        )


def folder_lines(c: Checked, root: Path) -> list[str]:
    """A folder's line, then one per damaged file (its jobs, its repair) and per note."""
    state = f"{len(c.damaged)} damaged" if c.damaged else "ok"
    return [
        f"{c.experiment}[{c.profile}]: {c.jobs} jobs, {c.files} files, {_mb(c.bytes)}: {state}",
        *(f"  {_with_jobs(d, root)}" for d in c.damaged),
        *(f"  note: {n}" for n in c.notes),
    ]


def check_store(
    store: Store | str | Path,
    experiment: str | None = None,
    profile: str | None = None,
    echo: Callable[[str], None] | None = None,
) -> StoreCheck:
    """Scrub every EXPERIMENT/PROFILE folder of the store (or only those named); ``echo``
    gets each folder's lines (folder_lines) as soon as it is checked."""
    root = store.root if isinstance(store, Store) else Path(store)
    started = time.perf_counter()
    folders = []
    for e, p in _folders(root):
        if experiment in (None, e) and profile in (None, p):
            folders.append(_check_folder(root, e, p))
            for line in folder_lines(folders[-1], root) if echo else ():
                echo(line)
    return StoreCheck(root, folders, time.perf_counter() - started)


def _folders(root: Path) -> list[tuple[str, str]]:
    """Every folder holding a plan or metadata (a lost plan.json is damage to report)."""
    if not root.is_dir():
        return []
    found = []
    for exp in sorted(root.iterdir()):
        if not exp.is_dir() or exp.name in RESERVED_EXPERIMENTS or exp.name.startswith("."):
            continue
        for prof in sorted(p for p in exp.iterdir() if p.is_dir()):
            if (prof / PLAN_FILE).is_file() or (prof / METADATA).is_dir():
                found.append((exp.name, prof.name))
    return found


def _check_folder(root: Path, experiment: str, profile: str) -> Checked:
    base = root / experiment / profile
    c = Checked(experiment, profile)
    _check_json(c, base / PLAN_FILE, required=True)
    try:  # read as the Store reads it: what it refuses is damage here
        layout_version(base / LAYOUT_FILE)
    except StoreError as exc:
        c.damaged.append(Damage(base / LAYOUT_FILE, str(exc).split(": ", 1)[1]))
    rows = _metadata_rows(c, base)
    # the row that counts per job, as the readers take it: a per-job file over any part, a
    # later part over an earlier one
    winner: dict[str, tuple[int | None, dict]] = {}
    for where, row in sorted(rows, key=lambda wr: (wr[0] is None, wr[0] or 0)):
        winner[row["job_id"]] = (where, row)
    ok = {j: wr for j, wr in winner.items() if wr[1]["status"] == "ok"}
    c.jobs = len(ok)
    tables = sorted(
        p.name
        for p in base.iterdir()
        if p.is_dir() and p.name not in RESERVED_DIRS and not p.name.startswith(".")
    )
    seen: set[Path] = set()
    for table in tables:
        _check_table(c, base, table, ok, seen)
    for job, (where, row) in sorted(ok.items()):
        for table in row["tables"] or []:
            if table not in tables:
                path = base / table / (f"{job}.parquet" if where is None else part_name(where))
                if path not in seen:
                    seen.add(path)
                    c.damaged.append(Damage(path, "missing", tuple(_jobs_of(ok, where, job))))
    for cache in [base / INDEX_FILE, *sorted((base / INDEX_SEGMENTS).glob("seg-*.parquet"))]:
        if cache.is_file():
            problem = _read_all(c, cache)
            if problem is not None:
                c.notes.append(f"{cache}: {problem}: a cache, ignored (hebbx run rewrites it)")
    aside = sum(1 for p in (base / "corrupt").rglob("*") if p.is_file())
    if aside:
        c.notes.append(f"{base / 'corrupt'}: {aside} damaged files set aside by hebbx run earlier")
    return c


def _check_json(c: Checked, path: Path, required: bool):
    try:
        return json.loads(path.read_bytes())
    except FileNotFoundError:
        if required:
            c.damaged.append(Damage(path, "missing"))
    except (OSError, ValueError) as exc:
        c.damaged.append(Damage(path, f"unreadable ({first_line(exc)})"))
    return None


def _metadata_rows(c: Checked, base: Path) -> list[tuple[int | None, dict]]:
    """(part number or None for a per-job file, row) of every readable metadata row."""
    directory = base / METADATA
    out: list[tuple[int | None, dict]] = []
    if not directory.is_dir():
        return out
    for path in sorted(directory.glob("*.parquet")):
        if path.name.startswith((".", "_")):
            continue
        n = part_number(path.name)
        c.files += 1
        c.bytes += path.stat().st_size
        try:
            table = read_parquet(path)  # every column: every page's checksum
            rows = table.select([c for c in _ROW_COLUMNS if c in table.column_names]).to_pylist()
            rows = [{c: r.get(c) for c in _ROW_COLUMNS} for r in rows]
        except (OSError, pa.ArrowException) as exc:
            jobs = () if n is not None else (path.stem,)
            c.damaged.append(Damage(path, f"unreadable ({first_line(exc)})", jobs))
            continue
        if n is None and [r["job_id"] for r in rows] != [path.stem]:
            held = ", ".join(str(r["job_id"]) for r in rows) or "none"
            problem = f"holds {len(rows)} rows (jobs: {held}), not its own job's one row"
            c.damaged.append(Damage(path, problem, (path.stem,)))
            continue
        bad = [r["job_id"] for r in rows if r["status"] not in ("ok", "failed")]
        if bad:
            c.damaged.append(Damage(path, "a row with an unknown status", tuple(bad)))
        out += [(n, r) for r in rows if r["status"] in ("ok", "failed")]
    return out


def _check_table(
    c: Checked, base: Path, table: str, ok: dict[str, tuple[int | None, dict]], seen: set[Path]
) -> None:
    """Every file of one table read to its end; each ok job naming the table has its file
    and in it the rows its metadata says."""
    directory = base / table
    files = {
        p.name: p
        for p in directory.glob("*.parquet")
        if not p.name.startswith((".", "_")) and p.is_file()
    }
    expected: dict[str, dict[str, int | None]] = {}  # file name -> job -> rows said
    for job, (where, row) in ok.items():
        if table in (row["tables"] or []):
            name = f"{job}.parquet" if where is None else part_name(where)
            expected.setdefault(name, {})[job] = rows_said(row["rows"], table)
    for name in sorted(expected):
        path = directory / name
        seen.add(path)
        if name not in files:
            c.damaged.append(Damage(path, "missing", tuple(sorted(expected[name]))))
            continue
        counts: Counter = Counter()
        problem = _read_all(c, path, counts)
        jobs = expected[name]
        if problem is None and (wrong := row_count_errors(counts, jobs)):
            problem = f"row counts differ ({wrong})"
        if problem is not None:
            c.damaged.append(Damage(path, problem, tuple(sorted(jobs))))
    for name in sorted(set(files) - set(expected)):  # what no reader counts
        problem = _read_all(c, files[name])
        if problem is not None:
            c.notes.append(
                f"{files[name]}: {problem}: no stored job's rows are in it (ignored by readers)"
            )


def _read_all(c: Checked, path: Path, counts: Counter | None = None) -> str | None:
    """Read every page of ``path`` (checksums verified), counting rows per job_id into
    ``counts``; the problem in words, or None."""
    c.files += 1
    try:
        c.bytes += path.stat().st_size
        found = job_row_counts(path)
        if counts is not None:
            counts.update(found)
    except (OSError, pa.ArrowException) as exc:
        return f"unreadable ({first_line(exc)})"
    return None


def _jobs_of(ok: dict[str, tuple[int | None, dict]], where: int | None, job: str) -> list[str]:
    return [job] if where is None else sorted(j for j, (w, _r) in ok.items() if w == where)


def _with_jobs(damage: Damage, root: Path) -> str:
    """describe() with the jobs it holds: 'a, b, c and 7 more (10 jobs)'."""
    line = describe(damage, root)
    if not damage.jobs:
        return line
    named = ", ".join(damage.jobs[:LISTED_JOBS])
    if len(damage.jobs) > LISTED_JOBS:
        named += f" and {len(damage.jobs) - LISTED_JOBS} more"
    path, _sep, rest = line.partition(": ")
    return f"{path}: jobs {named} ({len(damage.jobs)}): {rest}"


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'s' * (n != 1)}"


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"
