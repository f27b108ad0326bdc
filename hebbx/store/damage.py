"""Damaged stored files, as the store's readers meet them, and how each is repaired.

A reader that meets an unreadable or missing file records a `Damage` (``Store.damaged``)
and, unless the store skips damage (``Store(root, skip_damaged=True)``), raises
`DamagedData` once the read is done: a table computed without that file would look right
and be wrong. `hebbx run SPEC --verify` is the repair: it moves the damaged files aside
and reruns their jobs (to the same numbers). Also the checks the store's readers, `hebbx
run --verify` and `hebbx check` share: rows per job of a file, those a metadata row says,
the files a metadata row names and that are not there. Nothing here imports the rest of
hebbx.
"""

from __future__ import annotations

import json
import os
import shlex
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq


@dataclass(frozen=True)
class Damage:
    """One stored file a reader could not use: its path, what is wrong with it and the
    jobs whose data it holds (empty where no reader can tell: a damaged metadata part)."""

    path: Path
    problem: str  # "unreadable (<the reader's first line>)" or "missing"
    jobs: tuple[str, ...] = ()


class DamagedData(Exception):
    """Stored data that cannot be read: one line per damaged file, each naming the file,
    what is wrong and the command that repairs it (``lines``)."""

    def __init__(self, damage: Sequence[Damage], root: Path) -> None:
        self.damage = tuple(dict.fromkeys(damage))  # a file met twice is one line
        self.lines = [describe(d, root) for d in self.damage]
        super().__init__("\n".join(self.lines))


def first_line(exc: BaseException) -> str:
    """A reader's error in one line (pyarrow's run to several)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def describe(damage: Damage, root: Path) -> str:
    """'<path>: <problem>; repair: hebbx run <spec> --profile <p> --verify'."""
    return f"{damage.path}: {damage.problem}; repair: {repair_command(damage.path, root)}"


def repair_command(path: Path, root: Path) -> str:
    """The `hebbx run --verify` that rewrites the experiment holding ``path`` (a file under
    ROOT/EXPERIMENT/PROFILE/), with the spec path the experiment was last run from."""
    try:
        experiment, profile = Path(path).relative_to(root).parts[:2]
    except ValueError:  # not under the store (cannot happen for a reader's damage)
        return "hebbx run SPEC --verify"
    spec = _spec_path(Path(root) / experiment / profile)
    if spec is not None and spec.startswith("<hebbx evolve"):  # its one-job spec is no file
        return f"remove {Path(root) / experiment / profile} and run that hebbx evolve again"
    spec = f"SPEC (the spec of {experiment})" if spec is None else shlex.quote(spec)
    words = [f"hebbx run {spec}", f"--profile {shlex.quote(profile)}"]
    if Path(root) != Path("results"):
        words.append(f"--results {shlex.quote(str(root))}")
    return " ".join([*words, "--verify"])


def _spec_path(exp_dir: Path) -> str | None:
    """plan.json's spec_path (the digest's copy first: plan.json may be the damaged file);
    None when neither can be read. Read here without the store: a repair hint must not
    itself raise for the damage it describes."""
    for name, keys in (("plan-digest.json", ("head", "spec_path")), ("plan.json", ("spec_path",))):
        try:
            value = json.loads((exp_dir / name).read_bytes())
            for key in keys:
                value = value[key]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if isinstance(value, str):
            return value
    return None


def left_out_note(damage: Iterable[Damage], root: Path) -> str | None:
    """What a read with skip_damaged says of the damage it left out, or None: how many
    jobs, and each file with its problem and repair."""
    damage = tuple(dict.fromkeys(damage))
    if not damage:
        return None
    jobs = {j for d in damage for j in d.jobs}
    unknown = sum(1 for d in damage if not d.jobs)
    count = f"{len(jobs)} job{'s' * (len(jobs) != 1)}"
    if unknown:
        count += f" and those of {unknown} damaged metadata part{'s' * (unknown != 1)}"
    return f"{count} left out (--skip-damaged): " + "; ".join(describe(d, root) for d in damage)


def job_row_counts(path: str | os.PathLike[str]) -> Counter:
    """Rows per job_id of a table file, read to its last page (every checksum verified);
    raises as the readers do for a damaged file."""
    counts: Counter = Counter()
    with pq.ParquetFile(path, page_checksum_verification=True, pre_buffer=False) as file:
        has_ids = "job_id" in file.schema_arrow.names
        for batch in file.iter_batches(batch_size=65_536, use_threads=False):
            if has_ids:
                found = batch.column("job_id").value_counts()
                names, ns = found.field(0).to_pylist(), found.field(1).to_pylist()
                counts.update(dict(zip(names, ns, strict=True)))
    return counts


def rows_said(rows: str | None, table: str) -> int | None:
    """A metadata row's count of its rows in ``table`` (its ``rows`` JSON); None: unknown."""
    try:
        value = json.loads(rows or "{}").get(table)
    except (ValueError, AttributeError):
        return None
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def row_count_errors(counts: Mapping[str, int], said: Mapping[str, int | None]) -> str | None:
    """'job X has 33 rows, its metadata row says 36; ...' for each job whose count differs
    (the first few), or None."""
    wrong = [
        f"job {job} has {counts.get(job, 0)} rows, its metadata row says {n}"
        for job, n in sorted(said.items())
        if n is not None and counts.get(job, 0) != n
    ]
    if not wrong:
        return None
    more = f"; and {len(wrong) - 3} more jobs" if len(wrong) > 3 else ""
    return "; ".join(wrong[:3]) + more


def listed_without_file(view: pa.Table, table: str, files: Sequence[Path]) -> list[str]:
    """The jobs of ``view`` (job_id, tables) whose metadata lists ``table`` but that have
    no file among ``files``: a file deleted or lost, which a reader must not pass over."""
    lists = view["tables"].combine_chunks() if view.num_rows else None
    if lists is None or not len(lists):
        return []
    listed = pc.fill_null(pc.equal(pc.list_flatten(lists), table), False)
    listed = listed.to_numpy(zero_copy_only=False)
    rows = np.unique(pc.list_parent_indices(lists).to_numpy()[listed])
    have = {f.stem for f in files}
    return [j for j in view["job_id"].take(pa.array(rows)).to_pylist() if j not in have]
