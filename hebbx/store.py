"""The result store: parquet files under ``results/``, one atomic file per finished job per table.

Layout (see docs/store.md)::

    results/<experiment>/<profile>/
        plan.json                   the latest plan run here (jobs, labels, configs, analysis)
        metadata/<job_id>.parquet   one row per job; written last, it commits the job
        metadata-index.parquet      a cache of those rows (see Store.metadata)
        <table>/<job_id>.parquet    the job's records, e.g. generations/, trials/
        checkpoints/<job_id>/       private to a running job; removed once it is committed
        locks/<job_id>.lock         flock()ed by the runner that holds the job
        corrupt/...                 unreadable files moved aside by `hebbx run`

A job counts as stored when its metadata row says ``status = "ok"`` and every table it lists
is readable. Table files whose job has no such row (a crash between the table and metadata
writes) are ignored by every reader and replaced when the job runs again, so no job is ever
counted twice. A reader that meets a damaged file raises DamagedData (hebbx.store_damage)
once its read is done, unless the Store skips damage. Nothing here imports the rest of hebbx.
"""

from __future__ import annotations

import bisect
import contextlib
import errno
import fcntl
import hashlib
import itertools
import json
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hebbx.atomic import atomic_file, atomic_write, current_umask, fsync_dir
from hebbx.store_damage import (
    Damage,
    DamagedData,
    first_line,
    job_row_counts,
    listed_without_file,
    row_count_errors,
    rows_said,
)

# Part of every job id. 2: the authors' world (issue 8): bi-modal and Rosenbrock maps and
# their starts, the moved light at the corner, faulty readings exact, Baseline-A's switch.
# Jobs of a version-1 store keep their files; they no longer match any plan (`hebbx ls`
# counts them as unplanned) and the new plan's jobs run beside them.
SCHEMA_VERSION = 2
METADATA = "metadata"
RESERVED_DIRS = frozenset({METADATA, "checkpoints", "locks", "corrupt"})
# Top-level names under results/ that are not experiments.
RESERVED_EXPERIMENTS = frozenset({"tables", "exports", "adhoc"})  # adhoc: `hebbx evolve`
PLAN_FILE = "plan.json"
PLAN_DIGEST_FILE = "plan-digest.json"  # sha256 of plan.json's manifest, for plan_unchanged
INDEX_FILE = "metadata-index.parquet"  # a cache of the per-job metadata rows, beside metadata/
# Rows committed since, appended to the cache as small files (seg-*.parquet): a dot-folder,
# so that no glob and no older hebbx sees it. refresh_index folds them into INDEX_FILE.
INDEX_SEGMENTS = ".metadata-index"
INDEX_FLUSH = 200  # commits per appended segment (a Store keeps them until then)
INDEX_MAX_SEGMENTS = 32  # more, and refresh_index folds them into INDEX_FILE
# The store layout, separate from SCHEMA_VERSION (which is part of every job id): 1, per-job
# files only; 2, also compacted parts (part-N.parquet in metadata/ and in each table's
# folder). A store gets the file with its first compaction; without one it is layout 1,
# which layout 2 reads unchanged.
LAYOUT_FILE = "layout.json"
LAYOUT_VERSION = 2
LAYOUT_ABOUT = (
    "metadata/part-N.parquet commits <table>/part-N.parquet (see hebbx "
    "docs/store.md); a job's per-job file, where there is one, wins over parts"
)
PART_JOBS = 25_000  # jobs per compacted part at most
READ_BATCH = 1000  # files per dataset scan
EXPORT_JOBS = 2000  # jobs per batch of rows that export_table writes
COMPACTION_LOCK = "_compaction"  # in locks/; not a job lock (those end in .lock)
LOOSE = 2**62  # the _part of a row read from a per-job file: above every part number

METADATA_SCHEMA = pa.schema(
    [
        ("job_id", pa.string()),
        ("experiment", pa.string()),
        ("profile", pa.string()),
        ("kind", pa.string()),
        ("status", pa.string()),  # "ok" or "failed"
        ("attempt", pa.int64()),  # 1 on the first try, +1 per rerun of a failed job
        ("index", pa.int64()),  # position in the plan's job list
        ("position", pa.list_(pa.int64())),  # index of its value along each matrix axis
        ("point", pa.string()),  # JSON {axis: label}
        ("config", pa.string()),  # canonical JSON of the job config (what the id hashes)
        ("sources", pa.string()),  # JSON: resolved references (experiment, job, generation)
        ("tables", pa.list_(pa.string())),
        ("rows", pa.string()),  # JSON {table: number of rows}
        ("seed_entropy", pa.string()),  # decimal; may exceed int64
        ("spawn_key", pa.list_(pa.int64())),
        ("spec_name", pa.string()),
        ("spec_path", pa.string()),
        ("spec_hash", pa.string()),  # sha256 of the spec file's bytes
        ("schema_version", pa.int64()),
        ("hebbx_version", pa.string()),
        ("git_commit", pa.string()),
        ("python_version", pa.string()),
        ("numpy_version", pa.string()),
        ("cma_version", pa.string()),
        ("pettingzoo_version", pa.string()),
        ("torch_version", pa.string()),
        ("pyarrow_version", pa.string()),
        ("backend", pa.string()),
        ("host", pa.string()),  # where the runner ran
        ("runner_pid", pa.int64()),
        ("worker_host", pa.string()),  # where the job ran
        ("worker_pid", pa.int64()),
        ("start", pa.timestamp("us", tz="UTC")),
        ("end", pa.timestamp("us", tz="UTC")),
        ("wall_s", pa.float64()),
        ("error", pa.string()),  # traceback of a failed job
    ]
)


INDEX_SCHEMA = pa.schema(
    [
        *METADATA_SCHEMA,
        pa.field("_mtime_ns", pa.int64()),
        pa.field("_size", pa.int64()),
        pa.field("_inode", pa.int64()),
    ]
)
_VIEW_SCHEMA = pa.schema([*METADATA_SCHEMA, pa.field("_part", pa.int64())])


def part_name(n: int) -> str:
    return f"part-{n:06d}.parquet"


def part_number(name: str) -> int | None:
    """N for "part-N.parquet" (a compacted part), None for a per-job file's name."""
    if name.startswith("part-") and name.endswith(".parquet"):
        digits = name[len("part-") : -len(".parquet")]
        if digits.isdigit():
            return int(digits)
    return None


class PlanJobs(Sequence[dict[str, Any]]):
    """plan.json's jobs less their configs, from plan-digest.json's columns (``ids``,
    ``index``, ``positions``, which column-wise readers use as they are); each job's
    dict ({id, index, position, point}) is made when asked for."""

    def __init__(self, axes: list[dict], ids: list, index: list, positions: list) -> None:
        self._names = [a["name"] for a in axes]
        self._labels = [a["labels"] for a in axes]
        self.ids, self.index, self.positions = ids, index, positions

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        pos = self.positions[i]
        point = {a: ls[p] for a, ls, p in zip(self._names, self._labels, pos, strict=True)}
        return {"id": self.ids[i], "index": self.index[i], "position": pos, "point": point}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and list(self) == list(other)


class Rows(Mapping[str, dict[str, Any]]):
    """job_id -> metadata row as a dict, made from a pyarrow table only for the rows asked
    for (a dict per row of 100 000 jobs is most of the time and memory of a listing)."""

    def __init__(self, table: pa.Table) -> None:
        self.table = table
        ids = table.column("job_id").to_pylist()
        self._pos = dict(zip(ids, range(len(ids)), strict=True))
        self._rows: dict[str, dict[str, Any]] = {}

    def __getitem__(self, job_id: str) -> dict[str, Any]:
        row = self._rows.get(job_id)
        if row is None:
            row = self._rows[job_id] = self.table.slice(self._pos[job_id], 1).to_pylist()[0]
        return row

    def __contains__(self, job_id: object) -> bool:
        return job_id in self._pos

    def __iter__(self) -> Iterator[str]:
        return iter(self._pos)

    def __len__(self) -> int:
        return len(self._pos)

    def column(self, name: str) -> dict[str, Any]:
        """job_id -> one column's value, for every row at once."""
        return dict(zip(self._pos, self.table.column(name).to_pylist(), strict=True))


@dataclass
class CompactResult:
    jobs: int = 0  # jobs moved into parts
    parts: list[str] = field(default_factory=list)  # the parts written
    tidied: int = 0  # files left by a crashed compaction, removed


class StoreError(ValueError):
    """A store problem the user must fix (bad name, missing experiment)."""


def write_parquet_atomic(path: Path, table: pa.Table) -> None:
    # Page checksums (CRC32 of every data page) let readers notice bit flips inside a file;
    # the footer alone is not enough (see docs/store.md, "Damaged files").
    atomic_write(path, lambda fh: pq.write_table(table, fh, write_page_checksum=True))


def read_parquet(
    path: str | os.PathLike[str],
    schema: pa.Schema | None = None,
    columns: Sequence[str] | None = None,
) -> pa.Table:
    """One parquet file, every page's checksum verified (files without checksums read as
    before); ``columns``: only these (read column by column: the others are not decoded).
    With ``schema``: its columns, cast to its types, null where the file has none (an older
    file), the file's other columns dropped. Read through ParquetFile, not pq.read_table,
    which imports pyarrow.dataset (20 ms of every command's start-up)."""
    with pq.ParquetFile(path, page_checksum_verification=True, pre_buffer=False) as file:
        have = file.schema_arrow.names
        if schema is not None:
            wanted = list(columns) if columns is not None else schema.names
        else:
            wanted = list(columns) if columns is not None else have
        # small files: threads cost more memory than they save time
        table = file.read(columns=[c for c in wanted if c in have], use_threads=False)
    if schema is None:
        return table
    target = pa.schema([schema.field(c) for c in wanted])
    return pa.Table.from_arrays(
        [
            table[f.name].cast(f.type)
            if f.name in table.column_names
            else pa.nulls(len(table), f.type)
            for f in target
        ],
        schema=target,
    )


def _verified_dataset(files: Sequence[str], schema: pa.Schema | None):
    """A dataset over ``files`` that checks every page's checksum. pyarrow.dataset is
    imported here, not at start-up: most commands never scan per-job files."""
    import pyarrow.dataset as ds

    verified = ds.ParquetFileFormat(
        default_fragment_scan_options=ds.ParquetFragmentScanOptions(page_checksum_verification=True)
    )
    return ds.dataset(list(files), format=verified, schema=schema)


# job_id read as a dictionary (read_table(dictionary_ids=True)): the files store it
# dictionary-encoded, so 2.5 M rows of 100 000 jobs then need 100 000 strings, not 2.5 M
_DICT_IDS = pa.dictionary(pa.int32(), pa.string())


def job_runs(ids: pa.ChunkedArray | pa.Array) -> tuple[np.ndarray, np.ndarray, pa.Array]:
    """(starts, lengths, job ids) of the runs of equal job_id in a column of strings or of
    dictionaries (each chunk its own): where rows of one job follow each other they are one
    run, or several in a row (at a chunk's end); no string per row is compared."""
    chunks = ids.chunks if isinstance(ids, pa.ChunkedArray) else [ids]
    starts, names, offset = [], [], 0
    for chunk in chunks:
        if not len(chunk):
            continue
        if pa.types.is_dictionary(chunk.type):
            codes = chunk.indices.to_numpy(zero_copy_only=False)
            at = np.flatnonzero(np.concatenate(([True], codes[1:] != codes[:-1])))
            names.append(chunk.dictionary.take(pa.array(codes[at])))
        else:
            change = pc.not_equal(chunk[1:], chunk[:-1]).to_numpy(zero_copy_only=False)
            at = np.flatnonzero(np.concatenate(([True], change)))
            names.append(chunk.take(pa.array(at)))
        starts.append(at + offset)
        offset += len(chunk)
    if not starts:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), pa.array([], pa.string())
    first = np.concatenate(starts)
    named = pa.concat_arrays([n.cast(pa.string()) for n in names])
    return first, np.diff(np.append(first, offset)), named


def id_order(ids: pa.ChunkedArray | pa.Array) -> pa.Array:
    """The row order that sorts a table by job_id stably (a job's rows keep their order):
    the runs are sorted, stably, not the rows (the same order; 100 000 runs instead of
    2.5 M rows when each job's rows are together, as they are in the store)."""
    starts, lengths, names = job_runs(ids)
    runs = pc.sort_indices(names).to_numpy()  # stable
    return pa.array(runs_to_rows(starts, lengths, runs))


def runs_to_rows(starts: np.ndarray, lengths: np.ndarray, runs: np.ndarray) -> np.ndarray:
    """The rows of the runs ``runs`` (indexes into starts/lengths), one run after another."""
    sorted_lengths = lengths[runs]
    offsets = np.cumsum(sorted_lengths) - sorted_lengths  # where each run lands
    n = int(sorted_lengths.sum())
    return np.repeat(starts[runs] - offsets, sorted_lengths) + np.arange(n)


_PLAN_JOB_KEYS = {"id", "index", "position", "point", "config"}
# 2: the jobs hashed as columns (ids, indexes, positions), a point only where the axes'
# labels at its position do not give it; 1 (no "version"): the manifest's canonical JSON
PLAN_DIGEST_VERSION = 2


def plan_digest(
    head: Mapping[str, Any],
    ids: list[str],
    index: list[int],
    positions: list[list[int]],
    extra: list[list[Any]],
) -> str | None:
    """sha256 of a plan: its non-job keys (``head``, canonical JSON), then its jobs as
    columns: ids, indexes, positions, and ``extra``, [i, point, config] for each job whose
    point is not the axes' labels at its position or that has no id (a job with an id
    stands for its config: the id is its content address). None when JSON cannot hold it
    exactly (NaN). Columns, because 100 000 jobs as JSON rows cost 0.7 s to hash."""
    try:
        h = hashlib.sha256(
            json.dumps(
                [head, extra], sort_keys=True, separators=(",", ":"), allow_nan=False
            ).encode()
        )
        h.update(b"\0ids\0" + "\n".join(ids).encode())
        h.update(b"\0index\0" + np.asarray(index, np.int64).tobytes())
        lengths = np.fromiter(map(len, positions), np.int64, len(positions))
        flat = np.fromiter(itertools.chain.from_iterable(positions), np.int64, int(lengths.sum()))
        h.update(b"\0positions\0" + lengths.tobytes() + flat.tobytes())
    except (TypeError, ValueError, OverflowError):
        return None
    return h.hexdigest()


def _manifest_digest(manifest: Mapping[str, Any]) -> str | None:
    """plan_digest of a manifest (plan.json's content); None for one of another shape."""
    try:
        jobs = manifest["jobs"]
        head = {k: v for k, v in manifest.items() if k != "jobs"}
        labels = [a["labels"] for a in head.get("axes") or []]
        names = [a["name"] for a in head.get("axes") or []]
        ids, index, positions, extra = [], [], [], []
        for i, j in enumerate(jobs):
            if j.keys() != _PLAN_JOB_KEYS:
                return None
            position = j["position"]
            ids.append(j["id"])
            index.append(j["index"])
            positions.append(position)
            derived = len(position) == len(labels) and all(
                type(p) is int and 0 <= p < len(ls) for p, ls in zip(position, labels, strict=True)
            )
            if derived:
                derived = j["point"] == {
                    n: ls[p] for n, ls, p in zip(names, labels, position, strict=True)
                }
            if not derived or not j["id"]:
                extra.append([i, j["point"], None if j["id"] else j["config"]])
    except (TypeError, KeyError, AttributeError):
        return None
    return plan_digest(head, ids, index, positions, extra)


def write_json_atomic(path: Path, obj: Any) -> None:
    data = json.dumps(obj, indent=1, sort_keys=True).encode()
    atomic_write(path, lambda fh: fh.write(data))


@dataclass(eq=False)
class JobLock:
    """An exclusive flock on locks/<job_id>.lock; the kernel drops it if the holder dies.
    The holder touches the file (``touch``) to show it is alive; see Store.try_lock."""

    path: Path
    fd: int
    took_over: str | None = None  # whose stale lock this replaced, if it did

    def touch(self) -> None:
        if self.fd >= 0:
            try:
                os.utime(self.fd)
            except OSError:  # a heartbeat is best effort
                pass

    def release(self) -> None:
        if self.fd >= 0:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = -1


def _check_name(name: str, what: str) -> str:
    if not name or name.startswith(".") or "/" in name or "\\" in name:
        raise StoreError(f"{what}: {name!r} is not a plain directory name")
    return name


class Store:
    """A results directory. ``problems`` collects unreadable files met while reading (as
    lines), ``damaged`` the same as `Damage` records.

    The readers (read_plan, metadata, records, completed, read_table, export_table) raise
    DamagedData for the damaged or missing files they met, after reading what they could:
    a result computed without them would look right and be wrong. ``skip_damaged=True``
    leaves those files' jobs out instead (``damaged`` says which). Whatever this is, the
    runner's reads (``completed(quarantine=True)``, is_completed) and compaction never
    raise: they set damaged files aside so their jobs rerun."""

    def __init__(
        self, root: str | os.PathLike[str] = "results", skip_damaged: bool = False
    ) -> None:
        self.root = Path(root)
        self.skip_damaged = skip_damaged
        self.problems: list[str] = []
        self.damaged: list[Damage] = []
        self._parts: dict[Path, tuple[tuple[int, int, int], pa.Table]] = {}  # metadata parts
        self._part_pos: dict[tuple[Path, int], dict[str, int]] = {}
        self._known_parts: dict[Path, set[int]] = {}
        self._layouts: dict[Path, int] = {}
        self._plans: dict[Path, tuple[tuple[int, int, int], dict]] = {}  # read_plan
        self._appended: dict[Path, list[pa.Table]] = {}  # index rows not yet in a segment
        self._digests: dict[Path, tuple[tuple[int, ...], dict]] = {}  # plan-digest.json
        self._segments = 0  # segments this Store wrote (part of their names)

    # ------------------------------------------------------------------ paths

    def exp_dir(self, experiment: str, profile: str) -> Path:
        return self.root / _check_name(experiment, "experiment") / _check_name(profile, "profile")

    def table_path(self, experiment: str, profile: str, table: str, job_id: str) -> Path:
        return self.exp_dir(experiment, profile) / table / f"{job_id}.parquet"

    def checkpoint_dir(self, experiment: str, profile: str, job_id: str) -> Path:
        return self.exp_dir(experiment, profile) / "checkpoints" / job_id

    def _report(self, path: Path, exc: BaseException, jobs: Iterable[str] = ()) -> None:
        """An unreadable file met while reading (``jobs``: whose data it holds)."""
        self._damaged(path, f"unreadable ({first_line(exc)})", jobs)

    def _missing(self, path: Path, jobs: Sequence[str], consequence: str) -> None:
        """A file that a metadata row says is there and is not."""
        self.problems.append(f"{path}: missing; {consequence}")
        self.damaged.append(Damage(path, "missing", tuple(jobs)))

    def _damaged(self, path: Path, problem: str, jobs: Iterable[str] = ()) -> None:
        self.problems.append(f"{path}: {problem}; skipped")
        self.damaged.append(Damage(path, problem, tuple(jobs)))

    def _refuse(self, start: int, skip: bool | None = None) -> None:
        """Raise DamagedData for the damage met since ``damaged[start]``, unless skipping
        it (``skip``; None: as this Store does)."""
        if self.skip_damaged if skip is None else skip:
            return
        if len(self.damaged) > start:
            raise DamagedData(self.damaged[start:], self.root)

    @staticmethod
    def _file_jobs(path: Path) -> tuple[str, ...]:
        """The job a per-job file belongs to; () for a part (its rows say which)."""
        return () if part_number(path.name) is not None else (path.stem,)

    # ------------------------------------------------------------------ plans

    def write_plan(
        self,
        experiment: str,
        profile: str,
        manifest: Mapping[str, Any],
        digest: str | None = None,
    ) -> None:
        """plan.json, then plan-digest.json: the manifest's plan_digest (``digest``, when
        the caller has it already) and the inode, size and mtime of the plan.json it
        belongs to (see plan_unchanged)."""
        path = self.exp_dir(experiment, profile) / PLAN_FILE
        write_json_atomic(path, dict(manifest))
        self._write_plan_digest(path, manifest, digest)

    def _write_plan_digest(
        self, path: Path, manifest: Mapping[str, Any], digest: str | None = None
    ) -> None:
        digest = digest or _manifest_digest(manifest)
        if digest is not None:
            st = path.stat()
            write_json_atomic(
                path.with_name(PLAN_DIGEST_FILE),
                {
                    "version": PLAN_DIGEST_VERSION,
                    "sha256": digest,
                    "plan": [st.st_ino, st.st_size, st.st_mtime_ns],
                    "kind": manifest.get("kind"),
                    "ids": [j["id"] for j in manifest["jobs"]],
                    # the rest of plan.json but the configs, for read_plan(configs=False)
                    "head": {k: v for k, v in manifest.items() if k != "jobs"},
                    "index": [j["index"] for j in manifest["jobs"]],
                    "positions": [j["position"] for j in manifest["jobs"]],
                },
            )

    def _plan_digest(self, experiment: str, profile: str) -> dict[str, Any] | None:
        """plan-digest.json while it describes plan.json as it is now, else None."""
        path = self.exp_dir(experiment, profile) / PLAN_FILE
        try:
            st = path.stat()
            digest = path.with_name(PLAN_DIGEST_FILE)
            dst = digest.stat()
            key = (st.st_ino, st.st_size, st.st_mtime_ns, dst.st_ino, dst.st_size, dst.st_mtime_ns)
            cached = self._digests.get(digest)
            if cached is not None and cached[0] == key:  # parsed once per Store
                saved = cached[1]
            else:
                saved = json.loads(digest.read_text())
                self._digests[digest] = (key, saved)
            if saved["plan"] == [st.st_ino, st.st_size, st.st_mtime_ns]:
                # an older hebbx's digest hashes otherwise: compare in full once (the
                # ids it keeps are still right)
                return (
                    saved
                    if saved.get("version") == PLAN_DIGEST_VERSION
                    else dict(saved, sha256=None)
                )
        except (OSError, ValueError, TypeError, KeyError):
            pass
        return None

    def plan_unchanged(
        self,
        experiment: str,
        profile: str,
        manifest: Mapping[str, Any] | Callable[[], Mapping[str, Any]],
        digest: str | None = None,
    ) -> bool:
        """Whether plan.json holds ``manifest`` (compared as JSON): by the digest that
        write_plan left beside it when that still describes plan.json (same inode, size and
        mtime: a plan.json written by anything else has none that matches), else by reading
        it (and then the digest is noted, where the store is writable). ``digest``: the
        manifest's plan_digest, when the caller has it; then ``manifest`` may be a function
        that makes it, called only for the comparison in full."""
        saved = self._plan_digest(experiment, profile)
        if saved is not None and saved.get("sha256") is not None:
            if digest is None:
                digest = _manifest_digest(manifest() if callable(manifest) else manifest)
            return digest is not None and saved["sha256"] == digest
        manifest = manifest() if callable(manifest) else manifest
        if self.read_plan(experiment, profile) != json.loads(json.dumps(manifest)):
            return False
        with contextlib.suppress(OSError):  # a read-only store: compared in full each time
            self._write_plan_digest(self.exp_dir(experiment, profile) / PLAN_FILE, manifest, digest)
        return True

    def plan_ids(self, experiment: str, profile: str) -> tuple[str | None, list[str]] | None:
        """(kind, job ids in plan order) of plan.json, None without one: from
        plan-digest.json while it matches plan.json (a 20th of its size), else parsed."""
        saved = self._plan_digest(experiment, profile)
        if saved is not None and isinstance(saved.get("ids"), list):
            return saved.get("kind"), saved["ids"]
        plan = self.read_plan(experiment, profile)
        return None if plan is None else (plan.get("kind"), [j["id"] for j in plan["jobs"]])

    def read_plan(
        self, experiment: str, profile: str, configs: bool = True
    ) -> dict[str, Any] | None:
        """plan.json parsed, or None. Parsed once per Store while the file is unchanged
        (same inode, size and mtime): callers must not modify what it returns.

        ``configs=False``: the jobs may come without their "config" (id, index, position
        and point only), made from plan-digest.json's columns while it matches plan.json:
        a twentieth of plan.json to parse (1.2 s at 100 000 jobs)."""
        if not configs:
            light = self._plan_without_configs(experiment, profile)
            if light is not None:
                return light
        path = self.exp_dir(experiment, profile) / PLAN_FILE
        try:
            st = path.stat()
            key = (st.st_ino, st.st_size, st.st_mtime_ns)
            cached = self._plans.get(path)
            if cached is not None and cached[0] == key:
                return cached[1]
            plan = json.loads(path.read_bytes())
            st = path.stat()
            if (st.st_ino, st.st_size, st.st_mtime_ns) == key:
                self._plans[path] = (key, plan)
            return plan
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            self._report(path, exc)
            self._refuse(len(self.damaged) - 1)
            return None

    def _plan_without_configs(self, experiment: str, profile: str) -> dict[str, Any] | None:
        saved = self._plan_digest(experiment, profile)
        try:
            head, ids, index, positions = (
                saved["head"],
                saved["ids"],
                saved["index"],
                saved["positions"],
            )
            if not len(ids) == len(index) == len(positions):
                return None
            jobs = PlanJobs(head["axes"], ids, index, positions)
        except (TypeError, KeyError, IndexError, ValueError):  # no digest, or an older one
            return None
        return {**head, "jobs": jobs}

    def experiments(self) -> list[tuple[str, str]]:
        """(experiment, profile) pairs that have a plan, sorted."""
        if not self.root.is_dir():
            return []
        found = []
        for exp in sorted(self.root.iterdir()):
            if not exp.is_dir() or exp.name in RESERVED_EXPERIMENTS or exp.name.startswith("."):
                continue
            for prof in sorted(exp.iterdir()):
                if (prof / PLAN_FILE).is_file():
                    found.append((exp.name, prof.name))
        return found

    # ------------------------------------------------------------------ metadata

    def _files(self, directory: Path, job_ids: Iterable[str] | None = None) -> list[Path]:
        if job_ids is not None:
            return [p for j in job_ids if (p := directory / f"{j}.parquet").is_file()]
        if not directory.is_dir():
            return []
        return sorted(
            p
            for p in directory.glob("*.parquet")
            if not p.name.startswith((".", "_")) and part_number(p.name) is None
        )

    def _read_files(
        self,
        files: list[Path],
        schema: pa.Schema | None = None,
        gone: list[Path] | None = None,
        bad: list[Path] | None = None,
        columns: list[str] | None = None,
    ) -> pa.Table | None:
        """Read many parquet files as one table, ``READ_BATCH`` files per dataset scan (so
        memory does not grow with the file count beyond the rows themselves); unreadable
        files are reported and left out. Files that vanished meanwhile (a compaction moved
        them into a part) go to ``gone`` when it is given, unreported. ``columns``: only
        those of them that the files have."""
        if not files:
            return None
        parts: list[pa.Table] = []
        for start in range(0, len(files), READ_BATCH):
            batch = files[start : start + READ_BATCH]
            try:
                dataset = _verified_dataset([str(f) for f in batch], schema)
                parts.append(dataset.to_table(columns=_present(columns, dataset.schema)))
                continue
            except (OSError, pa.ArrowException):
                pass
            for f in batch:
                try:
                    table = read_parquet(f, schema=schema)
                    cols = _present(columns, table.schema)
                    parts.append(table if cols is None else table.select(cols))
                except FileNotFoundError:
                    if gone is None:
                        self._missing(f, self._file_jobs(f), "its job will rerun")
                    else:
                        gone.append(f)
                except (OSError, pa.ArrowException) as exc:
                    self._report(f, exc, self._file_jobs(f))
                    if bad is not None:
                        bad.append(f)
        parts = [p for p in parts if p.num_rows or len(parts) == 1]
        if not parts:
            return None
        return pa.concat_tables(parts, promote_options="default") if len(parts) > 1 else parts[0]

    def _scan_metadata(
        self, experiment: str, profile: str
    ) -> tuple[dict[str, tuple[int, int, int]], dict[int, tuple[int, int, int]]]:
        """(per-job files: job -> (mtime, size, inode), parts: number -> the same)."""
        directory = self.exp_dir(experiment, profile) / METADATA
        try:
            entries = list(os.scandir(directory))
        except FileNotFoundError:
            return {}, {}
        loose, parts = {}, {}
        for entry in entries:
            name = entry.name
            if name.endswith(".parquet") and not name.startswith((".", "_")):
                try:
                    st = entry.stat()
                except FileNotFoundError:  # compacted meanwhile
                    continue
                key = (st.st_mtime_ns, st.st_size, st.st_ino)
                n = part_number(name)
                if n is None:
                    loose[name[: -len(".parquet")]] = key
                else:
                    parts[n] = key
        return loose, parts

    def _metadata_stats(self, experiment: str, profile: str) -> dict[str, tuple[int, int, int]]:
        return self._scan_metadata(experiment, profile)[0]

    def _read_index(
        self, experiment: str, profile: str, segments: list[Path] | None = None
    ) -> pa.Table | None:
        """The index: INDEX_FILE and the appended segments (those read go to ``segments``).
        Rows of one job may repeat (a job rerun; a crash while folding): readers keep only
        rows whose file stats match the file as it is now, one per job."""
        base = self.exp_dir(experiment, profile)
        folder = base / INDEX_SEGMENTS
        try:
            names = sorted(p for p in folder.iterdir() if p.name.startswith("seg-"))
        except OSError:
            names = []
        pieces = []
        for path in [base / INDEX_FILE, *names]:
            try:
                pieces.append(read_parquet(path, schema=INDEX_SCHEMA))
            except (OSError, pa.ArrowException):  # missing or damaged: it is only a cache
                continue
            if segments is not None and path.parent == folder:
                segments.append(path)
        pieces = [p for p in pieces if p.num_rows]
        if not pieces:
            return None
        return pa.concat_tables(pieces) if len(pieces) > 1 else pieces[0]

    def _index_fresh(
        self, index: pa.Table, stats: Mapping[str, tuple[int, int, int]]
    ) -> np.ndarray:
        """Which index rows describe the per-job file as it is now (first one per job)."""
        keys = zip(
            index["job_id"].to_pylist(),
            index["_mtime_ns"].to_pylist(),
            index["_size"].to_pylist(),
            index["_inode"].to_pylist(),
            strict=True,
        )
        fresh = np.zeros(index.num_rows, bool)
        seen: set[str] = set()
        for i, (job, mtime, size, inode) in enumerate(keys):
            if job not in seen and stats.get(job) == (mtime, size, inode):
                fresh[i] = True
                seen.add(job)
        return fresh

    def _append_index(self, experiment: str, profile: str, path: Path, row: pa.Table) -> None:
        """Note a metadata file just written, for the next appended segment (a cache: a
        crash before it is written only means the file is read the next time)."""
        try:
            st = path.stat()
        except OSError:
            return
        for name, value in zip(
            ("_mtime_ns", "_size", "_inode"), (st.st_mtime_ns, st.st_size, st.st_ino), strict=True
        ):
            row = row.append_column(name, pa.array([value], pa.int64()))
        pending = self._appended.setdefault(self.exp_dir(experiment, profile), [])
        pending.append(row)
        if len(pending) >= INDEX_FLUSH:
            self.flush_index(experiment, profile)

    def flush_index(self, experiment: str, profile: str) -> None:
        """Write the index rows of this Store's commits since the last flush as one new
        segment (atomically; never rewriting what is there). A failure only drops them."""
        base = self.exp_dir(experiment, profile)
        pending = self._appended.pop(base, None)
        if not pending:
            return
        self._segments += 1
        name = f"seg-{time.time_ns():020d}-{os.getpid()}-{self._segments}.parquet"
        with contextlib.suppress(OSError):
            write_parquet_atomic(base / INDEX_SEGMENTS / name, pa.concat_tables(pending))

    def _loose_rows(
        self, experiment: str, profile: str, stats: Mapping[str, tuple[int, int, int]]
    ) -> tuple[pa.Table, bool]:
        """The rows of the per-job metadata files in ``stats``, sorted by job id; the index
        caches them with each file's (mtime, size, inode), and only files that changed
        since are opened. Also whether some file vanished while it was read."""
        index = self._read_index(experiment, profile) if stats else None
        parts, stale = [], dict(stats)
        if index is not None:
            fresh = self._index_fresh(index, stats)
            kept = index.filter(pa.array(fresh)).select(METADATA_SCHEMA.names)
            for job in kept["job_id"].to_pylist():
                stale.pop(job, None)
            parts.append(kept)
        directory = self.exp_dir(experiment, profile) / METADATA
        gone: list[Path] = []
        read = self._read_files(
            [directory / f"{j}.parquet" for j in sorted(stale)], METADATA_SCHEMA, gone=gone
        )
        if read is not None:
            parts.append(read)
        if not parts:
            return METADATA_SCHEMA.empty_table(), bool(gone)
        table = pa.concat_tables(parts) if len(parts) > 1 else parts[0]
        return table.sort_by("job_id") if len(parts) > 1 else table, bool(gone)

    def _part_meta(
        self,
        experiment: str,
        profile: str,
        n: int,
        key: tuple[int, int, int] | None,
        columns: Sequence[str] | None = None,
    ) -> pa.Table | None:
        """The rows of metadata part ``n`` (cached while the file is unchanged); with
        ``columns``, only those are read (and cached: a later call for more reads them)."""
        path = self.exp_dir(experiment, profile) / METADATA / part_name(n)
        wanted = None if columns is None else list(columns)
        cached = self._parts.get(path)
        if cached is not None and (key is None or cached[0] == key):
            have = cached[1].column_names
            if wanted is None and len(have) == len(METADATA_SCHEMA):
                return cached[1]
            if wanted is not None and all(c in have for c in wanted):
                return cached[1].select(wanted)
            if wanted is not None:  # read what was cached and what is asked for
                columns = [c for c in METADATA_SCHEMA.names if c in have or c in wanted]
        try:
            table = read_parquet(path, schema=METADATA_SCHEMA, columns=columns)
            if key is None:
                st = path.stat()
                key = (st.st_mtime_ns, st.st_size, st.st_ino)
        except FileNotFoundError:
            return None
        except (OSError, pa.ArrowException) as exc:
            self._report(path, exc)  # which jobs it commits, no reader can tell now
            return None
        self._parts[path] = (key, table)
        return table if wanted is None else table.select(wanted)

    def _view(
        self,
        experiment: str,
        profile: str,
        ordered: bool = True,
        columns: Sequence[str] | None = None,
    ) -> pa.Table:
        """Every job's row from where it is stored now, sorted by job id: METADATA_SCHEMA
        plus ``_part``, the part number holding it or LOOSE for a per-job file. A per-job
        file wins over any part (it is newer: a job rerun after its part was damaged), a
        later part over an earlier one. ``ordered=False``: in no particular order when no
        job is in two places (sorting 100 000 ids costs more than the check). ``columns``:
        only these of METADATA_SCHEMA (and job_id, _part); the parts are read by column."""
        self._check_layout(experiment, profile)
        if columns is not None:
            columns = ["job_id", *(c for c in METADATA_SCHEMA.names[1:] if c in columns)]
        for _attempt in range(5):
            loose, parts = self._scan_metadata(experiment, profile)
            pieces = []
            for n in sorted(parts):
                table = self._part_meta(experiment, profile, n, parts[n], columns)
                if table is not None and table.num_rows:
                    pieces.append(
                        table.append_column("_part", pa.array(np.full(table.num_rows, n, np.int64)))
                    )
            rows, vanished = self._loose_rows(experiment, profile, loose)
            if not vanished:
                break  # else a compaction ran meanwhile: look again
        if rows.num_rows:
            if columns is not None:
                rows = rows.select(columns)
            pieces.append(
                rows.append_column("_part", pa.array(np.full(rows.num_rows, LOOSE, np.int64)))
            )
        if not pieces:
            empty = _VIEW_SCHEMA.empty_table()
            return empty if columns is None else empty.select([*columns, "_part"])
        if len(pieces) == 1:
            return pieces[0]
        table = pa.concat_tables(pieces)
        if not ordered and pc.count_distinct(table["job_id"]).as_py() == table.num_rows:
            return table
        table = table.sort_by([("job_id", "ascending"), ("_part", "descending")])
        ids = table["job_id"].combine_chunks()
        first = pc.not_equal(ids.slice(1), ids.slice(0, len(ids) - 1))
        keep = pa.concat_arrays([pa.array([True]), first.fill_null(True)])
        return table.filter(keep)

    def metadata(
        self,
        experiment: str,
        profile: str,
        columns: Sequence[str] | None = None,
        skip_damaged: bool | None = None,
    ) -> pa.Table:
        """Every readable metadata row of an experiment/profile (failed jobs included), one
        per job, sorted by job id, from the per-job files and the compacted parts.
        ``columns``: only these (and job_id); the parts are then read by column.
        ``skip_damaged``: whether unreadable metadata files raise DamagedData (False) or
        leave their jobs out (True); None: as the Store does."""
        start = len(self.damaged)
        view = self._view(experiment, profile, columns=columns)
        self._refuse(start, skip_damaged)
        return view.drop_columns(["_part"])

    def refresh_index(self, experiment: str, profile: str) -> None:
        """Bring the cache of the per-job metadata files up to date (the runner does, before
        and after a run and after compacting): this Store's commits go out as a segment,
        files no segment knows (written by another writer) as one more; only when the
        segments are many, or mostly stale (their jobs were compacted into parts), are they
        folded into INDEX_FILE, which then holds just the current files' rows. So memory
        and the rows written stay bounded by the per-job files, not the jobs stored."""
        self.flush_index(experiment, profile)
        base = self.exp_dir(experiment, profile)
        stats = self._metadata_stats(experiment, profile)  # before reading: see _loose_rows
        segments: list[Path] = []
        index = self._read_index(experiment, profile, segments)
        if index is None:
            index = INDEX_SCHEMA.empty_table()
        fresh = self._index_fresh(index, stats)
        known = set(index.filter(pa.array(fresh))["job_id"].to_pylist())
        new = [j for j in stats if j not in known]
        rows = None
        if new:
            rows = self._read_files(
                [base / METADATA / f"{j}.parquet" for j in sorted(new)], METADATA_SCHEMA, gone=[]
            )
        if rows is not None and rows.num_rows:
            jobs = rows["job_id"].to_pylist()
            rows = rows.filter(pa.array([j in stats for j in jobs], pa.bool_()))
            jobs = rows["job_id"].to_pylist()
            for i, name in enumerate(("_mtime_ns", "_size", "_inode")):
                rows = rows.append_column(name, pa.array([stats[j][i] for j in jobs], pa.int64()))
        stale = index.num_rows - int(fresh.sum())
        if len(segments) < INDEX_MAX_SEGMENTS and stale <= max(int(fresh.sum()), INDEX_FLUSH):
            if rows is not None and rows.num_rows:  # appended, nothing rewritten
                self._appended.setdefault(base, []).append(rows)
                self.flush_index(experiment, profile)
            return
        # Fold: INDEX_FILE first (atomic), then the segments it holds go; a crash between
        # leaves rows twice, which readers take once.
        table = index.filter(pa.array(fresh))
        if rows is not None and rows.num_rows:
            table = pa.concat_tables([table, rows.cast(INDEX_SCHEMA)])
        write_parquet_atomic(base / INDEX_FILE, table.sort_by("job_id"))
        for path in segments:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()

    def records(
        self,
        experiment: str,
        profile: str,
        columns: Sequence[str] | None = None,
        skip_damaged: bool | None = None,
    ) -> Rows:
        """job_id -> metadata row as a dict (built when asked for); ``columns``: only these
        (and job_id); ``skip_damaged`` as for metadata."""
        return Rows(self.metadata(experiment, profile, columns, skip_damaged))

    def _tables_readable(
        self,
        experiment: str,
        profile: str,
        record: Mapping[str, Any],
        quarantine: bool,
        deep: bool = False,
    ) -> bool:
        """Whether every table file of a per-job record is whole (``deep``: every page reads
        and it holds the rows its ``rows`` says)."""
        ok = True
        job = record["job_id"]
        for table in record["tables"] or []:
            path = self.table_path(experiment, profile, table, job)
            try:
                if deep:
                    said = {job: rows_said(record.get("rows"), table)}
                    wrong = row_count_errors(job_row_counts(path), said)
                    if wrong:
                        self._damaged(path, f"row counts differ ({wrong})", [job])
                else:
                    _check_parquet_ends(path)
                    wrong = None
            except FileNotFoundError:
                self._missing(path, [job], f"job {job} will rerun")
                ok = False
                continue
            except (OSError, pa.ArrowException) as exc:
                self._report(path, exc, [job])
                wrong = "unreadable"
            if wrong:
                ok = False
                if quarantine:
                    self.quarantine(experiment, profile, path)
        return ok

    def _lost_files(
        self, experiment: str, profile: str, view: pa.Table, table: str, files: Sequence[Path]
    ) -> bool:
        """Report as missing the per-job table files that ``view``'s loose rows (job_id,
        tables, _part) list and ``files`` lacks; False instead when a compaction moved
        them meanwhile (their per-job metadata files went first): the caller looks again."""
        lost = listed_without_file(view.filter(pc.equal(view["_part"], LOOSE)), table, files)
        if not lost:
            return True
        loose, _parts = self._scan_metadata(experiment, profile)
        if any(job not in loose for job in lost):
            return False
        directory = self.exp_dir(experiment, profile) / table
        for job in lost:
            self._missing(directory / f"{job}.parquet", [job], "its job will rerun")
        return True

    def _part_readable(
        self,
        experiment: str,
        profile: str,
        n: int,
        tables: Iterable[str],
        quarantine: bool,
        deep: bool,
        jobs: Sequence[str],
        rows: Sequence[str | None] | None = None,
    ) -> bool:
        """Whether every table file of part ``n`` is whole (``deep``: every page reads
        and holds the rows that ``rows``, the jobs' metadata, says). A damaged part is
        moved aside whole (``quarantine``), so its jobs rerun and no reader, hebbx or a
        glob, sees their rows twice."""
        base = self.exp_dir(experiment, profile)
        for table in sorted(tables):
            path = base / table / part_name(n)
            wrong = None
            try:
                if deep:
                    said = {j: rows_said(r, table) for j, r in zip(jobs, rows or [], strict=False)}
                    wrong = row_count_errors(job_row_counts(path), said)
                    if wrong:
                        self._damaged(path, f"row counts differ ({wrong})", jobs)
                else:
                    _check_parquet_ends(path)
            except (OSError, pa.ArrowException) as exc:
                if isinstance(exc, FileNotFoundError):
                    self._missing(path, jobs, f"its {len(jobs)} jobs will rerun")
                else:
                    self._report(path, exc, jobs)
                wrong = "unreadable"
            if wrong:
                if quarantine:
                    self._quarantine_part(experiment, profile, n)
                return False
        return True

    def _quarantine_part(self, experiment: str, profile: str, n: int) -> None:
        base = self.exp_dir(experiment, profile)
        # the metadata part first: from then on no table file of the part counts
        for directory in [
            base / METADATA,
            *(base / t for t in self.table_names(experiment, profile)),
        ]:
            path = directory / part_name(n)
            if path.is_file():
                self.quarantine(experiment, profile, path)

    def _completed_view(
        self,
        experiment: str,
        profile: str,
        *,
        verify: bool = True,
        quarantine: bool = False,
        deep: bool = False,
        ordered: bool = True,
        columns: Sequence[str] | None = None,
    ) -> pa.Table:
        """The view's ok rows (see completed); ``columns``: only these (job_id, status,
        tables always)."""
        if quarantine:
            self._quarantine_bad_metadata(experiment, profile)
        if columns is not None:  # deep: the row counts are checked too
            columns = ["job_id", "status", "tables", *(["rows"] if deep else []), *columns]
        view = self._view(experiment, profile, ordered, columns)
        view = view.filter(pc.fill_null(pc.equal(view["status"], "ok"), False))
        if not verify or not view.num_rows:
            return view
        part = view["_part"].to_numpy()
        keep = np.ones(len(part), bool)
        for n in np.unique(part):
            rows = np.flatnonzero(part == n)
            sub = view.take(pa.array(rows))
            said = sub["rows"].to_pylist() if deep else [None] * len(rows)
            if n == LOOSE:
                for i, job, tables, counts in zip(
                    rows, sub["job_id"].to_pylist(), sub["tables"].to_pylist(), said, strict=True
                ):
                    record = {"job_id": job, "tables": tables, "rows": counts}
                    keep[i] = self._tables_readable(experiment, profile, record, quarantine, deep)
            else:
                names = pc.unique(pc.list_flatten(sub["tables"])).to_pylist()
                jobs = sub["job_id"].to_pylist()
                if not self._part_readable(
                    experiment, profile, int(n), names, quarantine, deep, jobs, said
                ):
                    keep[rows] = False
        return view.filter(pa.array(keep))

    def completed(
        self,
        experiment: str,
        profile: str,
        *,
        verify: bool = True,
        quarantine: bool = False,
        deep: bool = False,
        columns: Sequence[str] | None = None,
        skip_damaged: bool | None = None,
    ) -> Rows:
        """Jobs stored with status ok (and, with ``verify``, readable table footers).

        ``quarantine`` moves unreadable files aside so the job reruns (used by `hebbx run`).
        ``deep`` reads every page of every table file (checksums included) instead of only
        checking that each file is whole (`hebbx run --verify`). ``columns``: the rows hold
        only these (and job_id, status, tables): what a membership test needs is read by
        column, not every column of every part. Damaged files raise DamagedData unless
        ``skip_damaged`` (None: as the Store does) or ``quarantine`` (which sets them aside)
        leave their jobs out.
        """
        start = len(self.damaged)
        view = self._completed_view(
            experiment, profile, verify=verify, quarantine=quarantine, deep=deep, columns=columns
        )
        self._refuse(start, True if quarantine else skip_damaged)
        return Rows(view.drop_columns(["_part"]))

    def is_completed(self, experiment: str, profile: str, job_id: str) -> bool:
        path = self.exp_dir(experiment, profile) / METADATA / f"{job_id}.parquet"
        try:
            rows = read_parquet(path, schema=METADATA_SCHEMA).to_pylist()
        except FileNotFoundError:
            return self._part_completed(experiment, profile, job_id)
        except (OSError, pa.ArrowException) as exc:
            self._report(path, exc, [job_id])
            return False
        return (
            bool(rows)
            and rows[0]["status"] == "ok"
            and self._tables_readable(experiment, profile, rows[0], quarantine=False)
        )

    def _part_completed(self, experiment: str, profile: str, job_id: str) -> bool:
        """is_completed for a job with no per-job file: is it in a (whole) part? Parts are
        numbered in order, so new ones are found by looking for the next numbers."""
        directory = self.exp_dir(experiment, profile) / METADATA
        known = self._known_parts.get(directory)
        if known is None:
            known = self._known_parts[directory] = set(self._scan_metadata(experiment, profile)[1])
        n = max(known, default=0) + 1
        while (directory / part_name(n)).is_file():
            known.add(n)
            n += 1
        for n in sorted(known, reverse=True):
            table = self._part_meta(experiment, profile, n, None, ("job_id", "status", "tables"))
            if table is None:
                continue
            where = self._part_pos.get((directory, n))
            if where is None:
                where = self._part_pos[(directory, n)] = {
                    j: i for i, j in enumerate(table["job_id"].to_pylist())
                }
            i = where.get(job_id)
            if i is None:
                continue
            row = table.slice(i, 1).to_pylist()[0]
            return row["status"] == "ok" and self._part_readable(
                experiment, profile, n, row["tables"] or [], False, False, [job_id]
            )
        return False

    def _quarantine_bad_metadata(self, experiment: str, profile: str) -> None:
        directory = self.exp_dir(experiment, profile) / METADATA
        if not directory.is_dir():
            return
        for path in sorted(directory.glob("*.parquet")):
            if path.name.startswith((".", "_")):
                continue
            try:
                _check_parquet_ends(path)
            except FileNotFoundError:
                continue
            except (OSError, pa.ArrowException) as exc:
                self._report(path, exc, self._file_jobs(path))
                n = part_number(path.name)
                if n is None:
                    self.quarantine(experiment, profile, path)
                else:
                    self._quarantine_part(experiment, profile, n)

    def quarantine(self, experiment: str, profile: str, path: Path) -> Path:
        """Move an unreadable file to corrupt/<table>/ so a rerun replaces it."""
        base = self.exp_dir(experiment, profile)
        target = base / "corrupt" / path.parent.name / path.name
        target.parent.mkdir(parents=True, exist_ok=True)
        n = 1
        while target.exists():
            target = target.with_name(f"{path.name}.{n}")
            n += 1
        os.replace(path, target)
        self.problems.append(f"{path}: moved aside to {target}")
        return target

    # ------------------------------------------------------------------ layout

    def _check_layout(self, experiment: str, profile: str) -> None:
        path = self.exp_dir(experiment, profile) / LAYOUT_FILE
        if path in self._layouts:
            return
        try:
            version = int(json.loads(path.read_text())["layout"])
        except FileNotFoundError:
            version = 1
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise StoreError(
                f"{path}: unreadable ({exc}); it says how the store is laid "
                "out, so it must be repaired by hand"
            ) from None
        if version > LAYOUT_VERSION:
            raise StoreError(
                f"{path}: store layout {version} was written by a newer hebbx "
                f"(this one reads up to {LAYOUT_VERSION}); upgrade hebbx"
            )
        self._layouts[path] = version

    # ------------------------------------------------------------------ writing

    def commit(
        self,
        experiment: str,
        profile: str,
        job_id: str,
        tables: Mapping[str, pa.Table],
        meta: Mapping[str, Any],
        label_columns: Mapping[str, str] | None = None,
    ) -> None:
        """Store a finished job: each table atomically, then its metadata row (the commit).

        ``label_columns`` (axis -> label) are added to every table as string columns beside
        ``job_id`` so the files are self-describing for pandas / polars / DuckDB.
        """
        for name in tables:
            if name in RESERVED_DIRS or name.startswith((".", "_")) or "/" in name:
                raise StoreError(f"table name {name!r} is reserved or not a plain name")
        for name, table in tables.items():
            write_parquet_atomic(
                self.table_path(experiment, profile, name, job_id),
                _with_labels(table, job_id, label_columns or {}),
            )
        row = dict(
            meta,
            job_id=job_id,
            status="ok",
            tables=sorted(tables),
            rows=json.dumps({k: t.num_rows for k, t in sorted(tables.items())}),
        )
        self._write_metadata(experiment, profile, row)

    def record_failure(
        self, experiment: str, profile: str, job_id: str, meta: Mapping[str, Any]
    ) -> None:
        row = dict(meta, job_id=job_id, status="failed", tables=[], rows="{}")
        self._write_metadata(experiment, profile, row)

    def _write_metadata(self, experiment: str, profile: str, row: Mapping[str, Any]) -> None:
        full = {f.name: row.get(f.name) for f in METADATA_SCHEMA}
        table = pa.Table.from_pylist([full], schema=METADATA_SCHEMA)
        path = self.exp_dir(experiment, profile) / METADATA / f"{row['job_id']}.parquet"
        write_parquet_atomic(path, table)
        self._append_index(experiment, profile, path, table)

    def clear_checkpoint(self, experiment: str, profile: str, job_id: str) -> None:
        shutil.rmtree(self.checkpoint_dir(experiment, profile, job_id), ignore_errors=True)

    # ------------------------------------------------------------------ compaction

    def compact(
        self,
        experiment: str,
        profile: str,
        *,
        part_jobs: int = PART_JOBS,
        batch_jobs: int = READ_BATCH,
        min_jobs: int = 1,
        step: Callable[[str], None] | None = None,
    ) -> CompactResult | None:
        """Move the stored (ok) jobs' per-job files into parts: ``metadata/part-N.parquet``
        with their rows and ``<table>/part-N.parquet`` with their records, at most
        ``part_jobs`` jobs a part. None when another process is compacting this store.

        Each part's table files are written atomically first, then its metadata file — the
        commit of the part, as a metadata row is a job's — and only then are the per-job
        files it replaces removed, metadata first. A crash at any point leaves each job
        readable exactly once: before the commit the part is an orphan no reader counts;
        after it a job still holding a per-job metadata file is read from that file, the
        others from the part. ``step`` (for tests) is called at each stage."""
        step = step or (lambda _what: None)
        base = self.exp_dir(experiment, profile)
        if not base.is_dir():
            return CompactResult()
        with _try_flock(base / "locks" / COMPACTION_LOCK) as held:
            if not held:
                return None
            result = CompactResult()
            self._tidy(experiment, profile, self._view(experiment, profile), result)
            loose, _parts = self._scan_metadata(experiment, profile)
            view = self._completed_view(experiment, profile)
            # in job id order (the view may come unsorted from the index): export_table
            # merges the parts as it reads them
            view = view.filter(pc.equal(view["_part"], LOOSE)).sort_by("job_id")
            if view.num_rows < max(1, min_jobs):
                return result
            self._write_layout(experiment, profile)
            n = self._next_part(experiment, profile)
            for start in range(0, view.num_rows, part_jobs):
                rows = view.slice(start, part_jobs).select(METADATA_SCHEMA.names)
                done = self._write_part(experiment, profile, n, rows, batch_jobs, step)
                if done is not None:
                    step("committed")
                    result.parts.append(part_name(n))
                    result.jobs += done.num_rows
                    self._remove_loose(experiment, profile, done, loose, step)
                    n += 1
            return result

    def slim(
        self, experiment: str, profile: str, table: str, fitness: str, genome: str
    ) -> list[str] | None:
        """Keep ``genome`` only in each job's best row (first of its highest ``fitness``) in
        every compacted part of ``table`` (hebbx/slim.py); per-job files are left as they
        are, so compact first. Returns the parts rewritten; None when another process is
        compacting this store."""
        from hebbx.slim import slim_part

        base = self.exp_dir(experiment, profile)
        if not (base / table).is_dir():
            return []
        with _try_flock(base / "locks" / COMPACTION_LOCK) as held:
            if not held:
                return None
            done = []
            for path in sorted((base / table).glob("part-*.parquet")):
                if part_number(path.name) is None:
                    continue
                try:
                    if slim_part(path, fitness, genome):
                        done.append(path.name)
                except (OSError, pa.ArrowException) as exc:
                    self._report(path, exc)
            return done

    def _write_layout(self, experiment: str, profile: str) -> None:
        path = self.exp_dir(experiment, profile) / LAYOUT_FILE
        if not path.is_file():
            write_json_atomic(path, {"layout": LAYOUT_VERSION, "about": LAYOUT_ABOUT})
        self._layouts.pop(path, None)

    def _next_part(self, experiment: str, profile: str) -> int:
        """One more than any part number in use, in any table or corrupt/, so that an
        orphan of a crashed compaction is never taken for a new part."""
        base = self.exp_dir(experiment, profile)
        top = 0
        for directory in [
            base / METADATA,
            *(base / t for t in self.table_names(experiment, profile)),
            *sorted((base / "corrupt").glob("*")),
        ]:
            for path in directory.glob("part-*.parquet*") if directory.is_dir() else []:
                top = max(top, part_number(path.name.split(".parquet")[0] + ".parquet") or 0)
        return top + 1

    def _write_part(
        self,
        experiment: str,
        profile: str,
        n: int,
        rows: pa.Table,
        batch_jobs: int,
        step: Callable[[str], None],
    ) -> pa.Table | None:
        """Write part ``n`` from the per-job files of the jobs in ``rows``; returns the
        rows it committed (jobs whose files could not be read stay per-job files)."""
        base = self.exp_dir(experiment, profile)
        jobs = rows["job_id"].to_pylist()
        listed = rows["tables"].to_pylist()
        names = sorted({t for ts in listed for t in ts or []})
        left_out: set[str] = set()
        writers: dict[str, pq.ParquetWriter] = {}
        with contextlib.ExitStack() as stack:
            handles = {t: stack.enter_context(atomic_file(base / t / part_name(n))) for t in names}
            for start in range(0, len(jobs), batch_jobs):
                batch = list(
                    zip(
                        jobs[start : start + batch_jobs],
                        listed[start : start + batch_jobs],
                        strict=True,
                    )
                )
                data: dict[str, pa.Table] = {}
                for t in names:
                    files = [base / t / f"{j}.parquet" for j, ts in batch if t in (ts or [])]
                    bad: list[Path] = []
                    table = self._read_files(files, bad=bad, gone=bad)
                    left_out.update(p.stem for p in bad)
                    if table is not None and t in writers:
                        table = _cast_rows(table, writers[t].schema, left_out)
                    if table is not None:
                        data[t] = table
                for t, table in data.items():
                    if left_out:
                        table = table.filter(
                            pc.invert(
                                pc.is_in(table["job_id"], pa.array(sorted(left_out), pa.string()))
                            )
                        )
                    if t not in writers:
                        writers[t] = stack.enter_context(
                            pq.ParquetWriter(handles[t], table.schema, write_page_checksum=True)
                        )
                    writers[t].write_table(table)
                step("batch")
            for t in names:  # a table no job of the part has rows in: an empty file
                if t not in writers:
                    schema = pa.schema([("job_id", pa.string())])
                    stack.enter_context(
                        pq.ParquetWriter(handles[t], schema, write_page_checksum=True)
                    )
        step("tables")
        if left_out:
            for job in sorted(left_out):
                self.problems.append(
                    f"{base}: job {job}: a file could not be read; left out of the compaction"
                )
            rows = rows.filter(
                pc.invert(pc.is_in(rows["job_id"], pa.array(sorted(left_out), pa.string())))
            )
        if not rows.num_rows:
            for t in names:
                (base / t / part_name(n)).unlink(missing_ok=True)
            return None
        write_parquet_atomic(base / METADATA / part_name(n), rows)  # the commit
        return rows

    def _remove_loose(
        self,
        experiment: str,
        profile: str,
        rows: pa.Table,
        loose: Mapping[str, tuple[int, int, int]],
        step: Callable[[str], None],
    ) -> None:
        """The per-job files of jobs now in a part: metadata first (unless it changed since
        it was read: a runner stored the job again meanwhile), then their tables."""
        base = self.exp_dir(experiment, profile)
        jobs = rows["job_id"].to_pylist()
        removed = []
        for job in jobs:
            path = base / METADATA / f"{job}.parquet"
            try:
                st = path.stat()
            except FileNotFoundError:
                continue
            if loose.get(job) == (st.st_mtime_ns, st.st_size, st.st_ino):
                path.unlink(missing_ok=True)
                removed.append(job)
                step("metadata removed")
        fsync_dir(base / METADATA)
        for job, tables in zip(removed, _rows_tables(rows, removed), strict=True):
            for t in tables:
                (base / t / f"{job}.parquet").unlink(missing_ok=True)
            step("table removed")
            self._drop_lock(experiment, profile, job)
        for t in {t for ts in rows["tables"].to_pylist() for t in ts or []}:
            fsync_dir(base / t)

    def _tidy(self, experiment: str, profile: str, view: pa.Table, result: CompactResult) -> None:
        """What a crashed compaction left: table parts without a metadata part (written
        before its commit) and per-job table files of jobs that are in a part now."""
        base = self.exp_dir(experiment, profile)
        loose, parts = self._scan_metadata(experiment, profile)
        # A per-job file whose row a part holds unchanged (same attempt, start and end): a
        # compaction died between its commit and removing it. The part has the job now.
        in_part: dict[str, tuple] = {}
        for n in sorted(parts):
            table = self._part_meta(experiment, profile, n, parts[n])
            if table is not None:
                in_part.update(
                    zip(
                        table["job_id"].to_pylist(),
                        zip(
                            table["attempt"].to_pylist(),
                            table["start"].to_pylist(),
                            table["end"].to_pylist(),
                            table["status"].to_pylist(),
                            strict=True,
                        ),
                        strict=True,
                    )
                )
        mine = view.filter(pc.equal(view["_part"], LOOSE))
        left = [
            j
            for j, *row in zip(
                mine["job_id"].to_pylist(),
                mine["attempt"].to_pylist(),
                mine["start"].to_pylist(),
                mine["end"].to_pylist(),
                mine["status"].to_pylist(),
                strict=True,
            )
            if in_part.get(j) == tuple(row)
        ]
        if left:
            self._remove_loose(
                experiment,
                profile,
                mine.filter(pc.is_in(mine["job_id"], pa.array(left, pa.string()))),
                loose,
                lambda _what: None,
            )
            result.tidied += len(left)
        in_parts = set(view.filter(pc.not_equal(view["_part"], LOOSE))["job_id"].to_pylist())
        in_parts.update(left)
        for directory in [
            base / METADATA,
            *(base / t for t in self.table_names(experiment, profile)),
        ]:  # temp files of a killed compaction (we hold its lock)
            for path in directory.glob(".part-*.tmp") if directory.is_dir() else []:
                path.unlink(missing_ok=True)
                result.tidied += 1
        for t in self.table_names(experiment, profile):
            for path in (base / t).glob("*.parquet"):
                n = part_number(path.name)
                if n is not None and n not in parts:
                    path.unlink(missing_ok=True)
                    result.tidied += 1
                elif n is None and path.stem in in_parts:
                    path.unlink(missing_ok=True)
                    result.tidied += 1

    # ------------------------------------------------------------------ locks

    def try_lock(
        self, experiment: str, profile: str, job_id: str, stale_s: float | None = None
    ) -> JobLock | None:
        """Take the job's lock without waiting; None when another process holds it.

        With ``stale_s``, a lock whose file has not been touched for that long (its holder
        is stopped, frozen, or died on a host whose locks outlive it) is taken over."""
        path = self.exp_dir(experiment, profile) / "locks" / f"{job_id}.lock"
        path.parent.mkdir(parents=True, exist_ok=True)
        # Lock files are never unlinked: removing one while another process opens it would
        # let two processes lock different inodes under the same name. A take-over renames
        # a new, locked file over it, so a lock counts only if its inode is still the name's.
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                return None if stale_s is None else self._take_over(path, stale_s)
            if _names(fd, path):
                break
            os.close(fd)  # taken over meanwhile: try the new file
        _stamp(fd)
        return JobLock(path, fd)

    def _take_over(self, path: Path, stale_s: float) -> JobLock | None:
        # One take-over at a time per folder, so two runners cannot both replace one lock.
        mutex = os.open(path.parent / ".takeover", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        try:
            fcntl.flock(mutex, fcntl.LOCK_EX)
            try:
                age = time.time() - path.stat().st_mtime
                holder = path.read_text(errors="replace").strip() or "an unknown process"
            except FileNotFoundError:
                return None
            if age <= stale_s:
                return None
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a new file: no one else has it
            os.fchmod(fd, 0o666 & ~current_umask())
            _stamp(fd)
            os.replace(tmp, path)
            return JobLock(
                path, fd, took_over=f"pid/host {holder} (no sign of life for {age:.0f} s)"
            )
        finally:
            os.close(mutex)

    def _drop_lock(self, experiment: str, profile: str, job_id: str) -> None:
        """Remove a stored job's lock file, so that locks/ does not grow with the store.
        Only while holding it, and only if it is still the file the name points to: a
        runner that opened it before the unlink finds, once it holds it, that the name is
        no longer its file (try_lock checks) and makes a new one."""
        path = self.exp_dir(experiment, profile) / "locks" / f"{job_id}.lock"
        try:
            fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
        except OSError:
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if _names(fd, path):
                path.unlink()
        except OSError:
            pass  # held: someone is at it; leave it
        finally:
            os.close(fd)

    def running(self, experiment: str, profile: str) -> set[str]:
        """Job ids whose lock some process holds right now."""
        locks = self.exp_dir(experiment, profile) / "locks"
        held = set()
        for path in locks.glob("*.lock") if locks.is_dir() else []:
            fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
                fcntl.flock(fd, fcntl.LOCK_UN)
            except OSError:
                held.add(path.stem)
            finally:
                os.close(fd)
        return held

    # ------------------------------------------------------------------ reading

    def table_names(self, experiment: str, profile: str) -> list[str]:
        base = self.exp_dir(experiment, profile)
        if not base.is_dir():
            return []
        return sorted(
            p.name
            for p in base.iterdir()
            if p.is_dir() and p.name not in RESERVED_DIRS and not p.name.startswith(".")
        )

    def planned_ids(self, experiment: str, profile: str) -> set[str] | None:
        found = self.plan_ids(experiment, profile)
        return None if found is None else set(found[1])

    def read_table(
        self,
        experiment: str,
        profile: str,
        table: str,
        job_ids: Iterable[str] | None = None,
        all_jobs: bool = False,
        ordered: bool = True,
        columns: list[str] | None = None,
        dictionary_ids: bool = False,
    ) -> pa.Table | None:
        """The rows of ``table`` from committed ok jobs of the current plan, in job id order.

        ``job_ids``: only these among them. ``all_jobs``: also jobs of earlier versions of the
        spec that are still stored (their ids are no longer planned). ``ordered=False``:
        the jobs in no particular order, each job's rows still together and in their
        order (saves sorting millions of rows). ``columns``: only these (those the files
        have) and job_id. ``dictionary_ids``: job_id as dictionary<int32, string> (as the
        files hold it: no string per row is made; chunks may have different
        dictionaries). Unreadable and missing files raise DamagedData once the rest is read
        (or, with the Store's ``skip_damaged``, are left out; ``problems`` and ``damaged``
        name them). None when there are no rows."""
        if columns is not None:
            columns = ["job_id", *(c for c in columns if c != "job_id")]
        found = None if all_jobs else self.plan_ids(experiment, profile)
        planned = None if found is None else found[1]
        if job_ids is not None:
            job_ids = list(job_ids)
        if table == METADATA:
            meta = self.metadata(experiment, profile)
            if planned is not None:
                meta = meta.filter(pc.is_in(meta["job_id"], pa.array(planned, pa.string())))
            return meta if meta.num_rows else None
        start = len(self.damaged)
        for _attempt in range(5):
            # read_table orders the rows itself (by part, then job id)
            view = self._completed_view(
                experiment, profile, verify=False, ordered=False, columns=()
            )
            for wanted in (planned, job_ids):
                if wanted is not None:
                    view = view.filter(pc.is_in(view["job_id"], pa.array(wanted, pa.string())))
            directory = self.exp_dir(experiment, profile) / table
            part = view["_part"].to_numpy()
            ids = view["job_id"]
            pieces: list[pa.Table] = []
            gone: list[Path] = []
            for n in np.unique(part):
                sub = ids.take(pa.array(np.flatnonzero(part == n)))
                if n == LOOSE:
                    files = self._files(directory, sorted(sub.to_pylist()))  # id order
                    if not self._lost_files(experiment, profile, view, table, files):
                        gone.append(directory)  # moved meanwhile: look again
                        break
                    read = self._read_files(files, gone=gone, columns=columns)
                    if read is not None and dictionary_ids:
                        i = read.schema.get_field_index("job_id")
                        ids_read = read.column(i).dictionary_encode().cast(_DICT_IDS)
                        read = read.set_column(i, "job_id", ids_read)
                else:
                    meta = self._parts.get(directory.parent / METADATA / part_name(int(n)))
                    read = self._read_part(
                        directory / part_name(int(n)),
                        sub,
                        None if meta is None else meta[1].num_rows,
                        columns,
                        dictionary_ids,
                    )
                if read is not None:
                    pieces.append(read)
            if not gone:
                break  # else a compaction moved files meanwhile: look again
        self._refuse(start)
        pieces = [p for p in pieces if p.num_rows]
        if not pieces:
            return None
        if len(pieces) == 1:
            return pieces[0]
        out = pa.concat_tables(pieces, promote_options="default")
        if not ordered:  # the caller orders the rows itself (a job's rows stay in order)
            return out
        return out.take(id_order(out.column("job_id")))

    def export_table(
        self,
        experiment: str,
        profile: str,
        table: str,
        path: Path,
        format: str = "parquet",
        batch_jobs: int = EXPORT_JOBS,
    ) -> int | None:
        """Write the rows ``read_table`` gives for ``table`` (``metadata``: ``metadata``'s rows
        of the planned jobs), in its order, with its columns and types, to ``path`` as parquet
        or CSV (list and struct columns as JSON text), atomically; returns the row count,
        or None (nothing written) when there are no rows. Written ``batch_jobs`` jobs at a
        time: memory is bounded by a batch and the job ids, not by the rows. The table
        parts are merged as they are read (each holds its jobs in job id order); a part
        that does not (written by hand) makes this read the table whole instead. Damaged
        files raise DamagedData before anything is written (with the Store's
        ``skip_damaged``: their jobs are left out)."""
        start, start_damage = len(self.problems), len(self.damaged)
        skip: dict[int, tuple[Path, BaseException, list[str]]] = {}  # damaged parts
        for _attempt in range(5):
            del self.problems[start:]
            del self.damaged[start_damage:]
            for path_, exc, jobs in skip.values():
                self._report(path_, exc, jobs)
            self._refuse(start_damage)
            try:
                if table == METADATA:
                    stream = self._metadata_stream(experiment, profile, batch_jobs)
                else:
                    stream = self._table_stream(experiment, profile, table, batch_jobs, skip)
            except _Unsorted:
                data = self.read_table(experiment, profile, table)
                stream = None if data is None else (data.schema, iter([data]))
            except _Retry:  # compacted while it was looked at
                continue
            if stream is None:
                self._refuse(start_damage)
                return None
            try:
                with atomic_file(path) as fh:
                    rows = _write_batches(fh, *stream, format)
                    self._refuse(start_damage)  # inside: the file is not written
                    if not rows:
                        raise _NoRows
                return rows
            except _NoRows:
                return None
            except _Retry as retry:  # files moved meanwhile, or a part turned out damaged
                skip.update(retry.parts)
        raise StoreError(f"{self.exp_dir(experiment, profile)}: the store kept changing")

    def _metadata_stream(
        self, experiment: str, profile: str, batch_jobs: int
    ) -> tuple[pa.Schema, Iterator[pa.Table]] | None:
        """``metadata``'s rows of the planned jobs in job id order, taken batch by batch
        from the unsorted view (no sorted copy of every row is made)."""
        found = self.plan_ids(experiment, profile)
        view = self._view(experiment, profile, ordered=False).drop_columns(["_part"])
        rows = np.arange(view.num_rows)
        if found is not None:
            planned = pc.is_in(view["job_id"], pa.array(found[1], pa.string()))
            rows = np.flatnonzero(planned.to_numpy(zero_copy_only=False))
        if not len(rows):
            return None
        ids = view["job_id"].take(pa.array(rows))
        rows = rows[pc.sort_indices(ids).to_numpy()]
        batches = (
            view.take(pa.array(rows[i : i + batch_jobs])) for i in range(0, len(rows), batch_jobs)
        )
        return view.schema, batches

    def _table_stream(
        self, experiment: str, profile: str, table: str, batch_jobs: int, skip: Iterable[int]
    ) -> tuple[pa.Schema, Iterator[pa.Table]] | None:
        """``read_table``'s rows (its schema, its order) in batches of ``batch_jobs`` jobs
        by job id: each part's rows are read in order as the batches reach them (its
        job_id column first, as a dictionary, to find where each job's rows lie), each
        batch's per-job files read when it is written. Parts in ``skip`` are left out."""
        found = self.plan_ids(experiment, profile)
        view = self._completed_view(experiment, profile, verify=False, columns=())
        if found is not None:
            view = view.filter(pc.is_in(view["job_id"], pa.array(found[1], pa.string())))
        if not view.num_rows:
            return None
        view = view.sort_by("job_id")  # small: job_id, status, tables, _part
        directory = self.exp_dir(experiment, profile) / table
        part = view["_part"].to_numpy()
        ids = view["job_id"]
        streams: list[_PartStream] = []
        schemas: list[pa.Schema] = []
        for n in np.unique(part):
            if n == LOOSE or int(n) in skip:
                continue
            path = directory / part_name(int(n))
            jobs = ids.filter(pa.array(part == n))
            try:
                stream = _PartStream(path, jobs, int(n))
            except FileNotFoundError:
                self._missing(path, jobs.to_pylist(), "its jobs will rerun")
                continue
            except (OSError, pa.ArrowException) as exc:
                self._report(path, exc, jobs.to_pylist())
                continue
            if stream.rows:
                streams.append(stream)
                schemas.append(stream.schema)
        loose = part == LOOSE
        loose_ids = ids.filter(pa.array(loose)).to_pylist()
        files = self._files(directory, loose_ids)
        if not self._lost_files(experiment, profile, view.filter(pa.array(loose)), table, files):
            for s in streams:
                s.close()
            raise _Retry()
        for first in files[::READ_BATCH]:  # read_table takes each scan's first file's schema
            try:
                schemas.append(pq.read_schema(first))
            except (OSError, pa.ArrowException):
                pass  # reported when it is read
        if not schemas:
            return None
        schema = pa.unify_schemas(schemas, promote_options="default")
        return schema, self._table_batches(
            directory, ids.to_pylist(), loose, streams, schema, batch_jobs
        )

    def _table_batches(
        self,
        directory: Path,
        ids: list[str],
        loose: np.ndarray,
        streams: list[_PartStream],
        schema: pa.Schema,
        batch_jobs: int,
    ) -> Iterator[pa.Table]:
        try:
            for start in range(0, len(ids), batch_jobs):
                end = min(start + batch_jobs, len(ids))
                pieces = [
                    _conform(t, schema) for s in streams if (t := s.until(ids[end - 1])) is not None
                ]
                jobs = [ids[i] for i in np.flatnonzero(loose[start:end]) + start]
                gone: list[Path] = []
                read = self._read_files(self._files(directory, jobs), schema, gone=gone)
                if gone:
                    raise _Retry()
                if read is not None:
                    pieces.append(_conform(read, schema))
                pieces = [p for p in pieces if p.num_rows]
                if not pieces:
                    continue
                out = pa.concat_tables(pieces) if len(pieces) > 1 else pieces[0]
                yield out.take(id_order(out.column("job_id"))) if len(pieces) > 1 else out
        finally:
            for s in streams:
                s.close()

    def _read_part(
        self,
        path: Path,
        jobs: pa.Array,
        total: int | None,
        columns: list[str] | None = None,
        dictionary_ids: bool = False,
    ) -> pa.Table | None:
        """The rows of ``jobs`` in one table part (the part may hold rows of jobs stored
        elsewhere since: those are not its rows any more). Read in this thread, without
        pre-buffering: a part is one sequential read, and the reader's buffers and
        threads cost more memory than they save time."""
        try:
            with pq.ParquetFile(
                path,
                read_dictionary=["job_id"] if dictionary_ids else None,
                pre_buffer=False,
                page_checksum_verification=True,
            ) as part:
                table = part.read(columns=_present(columns, part.schema_arrow), use_threads=False)
            if total == len(jobs):  # every job of the part: no filter needed
                return table
            return table.filter(pc.is_in(table.column("job_id"), value_set=jobs))
        except FileNotFoundError:
            self._missing(path, jobs.to_pylist(), "its jobs will rerun")
        except (OSError, pa.ArrowException) as exc:
            self._report(path, exc, jobs.to_pylist())
        return None


class _Retry(Exception):
    """export_table: start again (leaving out the damaged ``parts``)."""

    def __init__(
        self, parts: Mapping[int, tuple[Path, BaseException, list[str]]] | None = None
    ) -> None:
        super().__init__()
        self.parts = dict(parts or {})


class _Unsorted(Exception):
    """export_table: a part does not hold its jobs in job id order."""


class _NoRows(Exception):
    """export_table: nothing to write."""


class _PartStream:
    """One table part's rows of the jobs ``jobs`` (the jobs it commits), read in order,
    batch by batch; the part's other rows (jobs stored elsewhere since) are dropped."""

    def __init__(self, path: Path, jobs: pa.Array, n: int) -> None:
        self.path, self.n, self.jobs = path, n, jobs
        self.file = pq.ParquetFile(
            path, read_dictionary=["job_id"], pre_buffer=False, page_checksum_verification=True
        )
        try:
            ids = self.file.read(columns=["job_id"], use_threads=False).column("job_id")
            starts, lengths, names = job_runs(ids)
            self.names = names.to_pylist()
            if any(a > b for a, b in itertools.pairwise(self.names)):
                raise _Unsorted
            keep = pc.is_in(names, value_set=jobs).to_numpy(zero_copy_only=False)
            self.keep = np.repeat(keep, lengths)
            self.starts = starts
            self.rows = int(lengths[keep].sum())
            fields = self.file.schema_arrow
            i = fields.get_field_index("job_id")
            self.schema = fields.set(i, fields.field(i).with_type(pa.string()))
        except BaseException:
            self.file.close()
            raise
        self.run = 0  # the first run not yet taken
        self.row = 0  # its first row
        self.pending: list[pa.RecordBatch] = []
        self.batches: Iterator[pa.RecordBatch] | None = None

    def until(self, last: str) -> pa.Table | None:
        """The rows, kept, of the runs up to job id ``last`` (included) not taken yet."""
        cut = bisect.bisect_right(self.names, last, lo=self.run)
        if cut == self.run:
            return None
        stop = int(self.starts[cut]) if cut < len(self.starts) else len(self.keep)
        want, got = stop - self.row, sum(len(b) for b in self.pending)
        try:
            if self.batches is None:
                self.batches = self.file.iter_batches(batch_size=65_536, use_threads=False)
            while got < want:
                batch = next(self.batches)
                self.pending.append(batch)
                got += len(batch)
        except StopIteration:  # fewer rows than its job_id column said
            lost = pa.ArrowInvalid("rows missing")
            raise _Retry({self.n: (self.path, lost, self.jobs.to_pylist())}) from None
        except (OSError, pa.ArrowException) as exc:
            raise _Retry({self.n: (self.path, exc, self.jobs.to_pylist())}) from exc
        table = pa.Table.from_batches(self.pending, self.file.schema_arrow)
        self.pending = table.slice(want).to_batches()
        table = table.slice(0, want)
        keep = self.keep[self.row : stop]
        self.run, self.row = cut, stop
        return table if keep.all() else table.filter(pa.array(keep))

    def close(self) -> None:
        self.file.close()


def _conform(table: pa.Table, schema: pa.Schema) -> pa.Table:
    """``table`` with ``schema``'s columns (missing ones null) and types."""
    if table.schema.equals(schema):
        return table
    columns = [
        table.column(f.name).cast(f.type)
        if f.name in table.column_names
        else pa.nulls(table.num_rows, f.type)
        for f in schema
    ]
    return pa.Table.from_arrays(columns, schema=schema)


def _write_batches(fh: Any, schema: pa.Schema, batches: Iterator[pa.Table], format: str) -> int:
    """Write ``batches`` as one parquet or CSV file; returns the row count."""
    rows = 0
    if format == "parquet":
        with pq.ParquetWriter(fh, schema, write_page_checksum=True) as writer:
            for batch in batches:
                writer.write_table(_conform(batch, schema))
                rows += batch.num_rows
        return rows
    writer = None
    for batch in batches:
        text = _json_columns(_conform(batch, schema))
        if writer is None:
            import pyarrow.csv as pacsv

            writer = pacsv.CSVWriter(fh, text.schema)
        writer.write_table(text)
        rows += batch.num_rows
    if writer is not None:
        writer.close()
    return rows


def _json_columns(table: pa.Table) -> pa.Table:
    """List and struct columns as JSON text (for CSV)."""
    for i, f in enumerate(table.schema):
        if pa.types.is_list(f.type) or pa.types.is_large_list(f.type) or pa.types.is_struct(f.type):
            text = pa.array(
                [None if v is None else json.dumps(v) for v in table.column(i).to_pylist()],
                pa.string(),
            )
            table = table.set_column(i, f.name, text)
    return table


def _present(columns: list[str] | None, schema: pa.Schema) -> list[str] | None:
    return None if columns is None else [c for c in columns if c in schema.names]


def _names(fd: int, path: Path) -> bool:
    try:
        return os.fstat(fd).st_ino == os.stat(path).st_ino
    except FileNotFoundError:
        return False


def _stamp(fd: int) -> None:
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)


def _check_parquet_ends(path: Path) -> None:
    """A cheap test that catches truncated and foreign files: parquet starts and ends with
    b"PAR1". (Damage inside a file is found, and reported, when it is read.)"""
    with open(path, "rb") as fh:
        head = fh.read(4)
        fh.seek(0, os.SEEK_END)
        if fh.tell() < 12:
            raise pa.ArrowInvalid("file too short to be parquet")
        fh.seek(-4, os.SEEK_END)
        tail = fh.read(4)
    if head != b"PAR1" or tail != b"PAR1":
        raise pa.ArrowInvalid("not a complete parquet file (no PAR1 magic bytes)")


def _with_labels(table: pa.Table, job_id: str, labels: Mapping[str, str]) -> pa.Table:
    n = table.num_rows
    if "job_id" in table.column_names:
        raise StoreError("a task table may not have its own 'job_id' column")
    columns = {"job_id": pa.array([job_id] * n, pa.string())}
    for axis, label in labels.items():
        name = axis if axis not in table.column_names else f"matrix_{axis}"
        columns[name] = pa.array([label] * n, pa.string())
    out = table
    for i, (name, col) in enumerate(columns.items()):
        out = out.add_column(i, name, col)
    return out


def _rows_tables(rows: pa.Table, jobs: list[str]) -> list[list[str]]:
    tables = dict(zip(rows["job_id"].to_pylist(), rows["tables"].to_pylist(), strict=True))
    return [tables[j] or [] for j in jobs]


def _cast_rows(table: pa.Table, schema: pa.Schema, left_out: set[str]) -> pa.Table | None:
    """``table`` in the part's ``schema``; when it cannot be, its jobs stay per-job files."""
    if table.schema.equals(schema):
        return table
    try:
        return table.select(schema.names).cast(schema)
    except (KeyError, ValueError, pa.ArrowException):
        left_out.update(table["job_id"].to_pylist())
        return None


@contextlib.contextmanager
def _try_flock(path: Path) -> Iterator[bool]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            yield False
            return
        yield True
    finally:
        os.close(fd)
