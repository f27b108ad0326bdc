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
counted twice. Nothing here imports the rest of hebbx.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from hebbx.atomic import atomic_write, current_umask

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
INDEX_FILE = "metadata-index.parquet"  # a cache of the metadata rows, beside metadata/

METADATA_SCHEMA = pa.schema([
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
])


INDEX_SCHEMA = pa.schema([*METADATA_SCHEMA, pa.field("_mtime_ns", pa.int64()),
                          pa.field("_size", pa.int64()), pa.field("_inode", pa.int64())])


class StoreError(ValueError):
    """A store problem the user must fix (bad name, missing experiment)."""


def write_parquet_atomic(path: Path, table: pa.Table) -> None:
    # Page checksums (CRC32 of every data page) let readers notice bit flips inside a file;
    # the footer alone is not enough (see docs/store.md, "Damaged files").
    atomic_write(path, lambda fh: pq.write_table(table, fh, write_page_checksum=True))


def read_parquet(path: str | os.PathLike[str], schema: pa.Schema | None = None) -> pa.Table:
    """One parquet file, every page's checksum verified (files without checksums read as
    before)."""
    return pq.read_table(path, schema=schema, page_checksum_verification=True)


_VERIFIED = ds.ParquetFileFormat(default_fragment_scan_options=ds.ParquetFragmentScanOptions(
    page_checksum_verification=True))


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
    """A results directory. ``problems`` collects unreadable files met while reading."""

    def __init__(self, root: str | os.PathLike[str] = "results") -> None:
        self.root = Path(root)
        self.problems: list[str] = []

    # ------------------------------------------------------------------ paths

    def exp_dir(self, experiment: str, profile: str) -> Path:
        return self.root / _check_name(experiment, "experiment") / _check_name(profile, "profile")

    def table_path(self, experiment: str, profile: str, table: str, job_id: str) -> Path:
        return self.exp_dir(experiment, profile) / table / f"{job_id}.parquet"

    def checkpoint_dir(self, experiment: str, profile: str, job_id: str) -> Path:
        return self.exp_dir(experiment, profile) / "checkpoints" / job_id

    def _report(self, path: Path, exc: BaseException) -> None:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        self.problems.append(f"{path}: unreadable ({first}); skipped")

    # ------------------------------------------------------------------ plans

    def write_plan(self, experiment: str, profile: str, manifest: Mapping[str, Any]) -> None:
        write_json_atomic(self.exp_dir(experiment, profile) / PLAN_FILE, dict(manifest))

    def read_plan(self, experiment: str, profile: str) -> dict[str, Any] | None:
        path = self.exp_dir(experiment, profile) / PLAN_FILE
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            self._report(path, exc)
            return None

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
        return sorted(p for p in directory.glob("*.parquet")
                      if not p.name.startswith((".", "_")))

    def _read_files(self, files: list[Path], schema: pa.Schema | None = None) -> pa.Table | None:
        """Read many parquet files as one dataset; isolate unreadable ones if that fails."""
        if not files:
            return None
        try:
            return ds.dataset([str(f) for f in files], format=_VERIFIED,
                              schema=schema).to_table()
        except (OSError, pa.ArrowException):
            pass
        good: list[pa.Table] = []
        for f in files:
            try:
                good.append(read_parquet(f, schema=schema))
            except (OSError, pa.ArrowException) as exc:
                self._report(f, exc)
        if not good:
            return None
        return pa.concat_tables(good, promote_options="default")

    def _metadata_stats(self, experiment: str, profile: str
                        ) -> dict[str, tuple[int, int, int]]:
        directory = self.exp_dir(experiment, profile) / METADATA
        try:
            entries = list(os.scandir(directory))
        except FileNotFoundError:
            return {}
        out = {}
        for entry in entries:
            name = entry.name
            if name.endswith(".parquet") and not name.startswith((".", "_")):
                st = entry.stat()
                out[name[:-len(".parquet")]] = (st.st_mtime_ns, st.st_size, st.st_ino)
        return out

    def _read_index(self, experiment: str, profile: str) -> pa.Table | None:
        path = self.exp_dir(experiment, profile) / INDEX_FILE
        try:
            return read_parquet(path, schema=INDEX_SCHEMA)
        except (OSError, pa.ArrowException):  # missing or damaged: it is only a cache
            return None

    def metadata(self, experiment: str, profile: str) -> pa.Table:
        """Every readable metadata row of an experiment/profile (failed jobs included).

        The per-job files are the truth; metadata-index.parquet caches their rows with each
        file's (mtime, size, inode), and only files that changed since are opened."""
        stats = self._metadata_stats(experiment, profile)
        index = self._read_index(experiment, profile)
        parts, stale = [], dict(stats)
        if index is not None and index.num_rows:
            keys = zip(index["job_id"].to_pylist(), index["_mtime_ns"].to_pylist(),
                       index["_size"].to_pylist(), index["_inode"].to_pylist(), strict=True)
            fresh = [stats.get(job) == (mtime, size, inode) for job, mtime, size, inode in keys]
            kept = index.filter(pa.array(fresh)).select(METADATA_SCHEMA.names)
            for job in kept["job_id"].to_pylist():
                stale.pop(job, None)
            parts.append(kept)
        directory = self.exp_dir(experiment, profile) / METADATA
        read = self._read_files([directory / f"{j}.parquet" for j in sorted(stale)],
                                METADATA_SCHEMA)
        if read is not None:
            parts.append(read)
        if not parts:
            return METADATA_SCHEMA.empty_table()
        return pa.concat_tables(parts).sort_by("job_id")

    def refresh_index(self, experiment: str, profile: str) -> None:
        """Rewrite the metadata cache (the runner does, before and after a run)."""
        stats = self._metadata_stats(experiment, profile)  # before reading: see metadata()
        table = self.metadata(experiment, profile)
        jobs = table["job_id"].to_pylist()
        known = [j in stats for j in jobs]
        table = table.filter(pa.array(known, pa.bool_())) if table.num_rows else table
        jobs = table["job_id"].to_pylist()
        for i, name in enumerate(("_mtime_ns", "_size", "_inode")):
            table = table.append_column(name, pa.array([stats[j][i] for j in jobs], pa.int64()))
        write_parquet_atomic(self.exp_dir(experiment, profile) / INDEX_FILE, table)

    def records(self, experiment: str, profile: str) -> dict[str, dict[str, Any]]:
        """job_id -> metadata row as a dict."""
        return {row["job_id"]: row for row in self.metadata(experiment, profile).to_pylist()}

    def _tables_readable(self, experiment: str, profile: str, record: Mapping[str, Any],
                         quarantine: bool, deep: bool = False) -> bool:
        ok = True
        for table in record["tables"] or []:
            path = self.table_path(experiment, profile, table, record["job_id"])
            try:
                if deep:
                    read_parquet(path)  # every page: checksums and decoding
                else:
                    _check_parquet_ends(path)
            except (OSError, pa.ArrowException) as exc:
                ok = False
                if isinstance(exc, FileNotFoundError):
                    self.problems.append(f"{path}: missing; job {record['job_id']} will rerun")
                else:
                    self._report(path, exc)
                    if quarantine:
                        self.quarantine(experiment, profile, path)
        return ok

    def completed(self, experiment: str, profile: str, *, verify: bool = True,
                  quarantine: bool = False, deep: bool = False) -> dict[str, dict[str, Any]]:
        """Jobs stored with status ok (and, with ``verify``, readable table footers).

        ``quarantine`` moves unreadable files aside so the job reruns (used by `hebbx run`).
        ``deep`` reads every page of every table file (checksums included) instead of only
        checking that each file is whole (`hebbx run --verify`).
        """
        if quarantine:
            self._quarantine_bad_metadata(experiment, profile)
        out = {}
        for job_id, rec in self.records(experiment, profile).items():
            if rec["status"] != "ok":
                continue
            if verify and not self._tables_readable(experiment, profile, rec, quarantine,
                                                    deep):
                continue
            out[job_id] = rec
        return out

    def is_completed(self, experiment: str, profile: str, job_id: str) -> bool:
        path = self.exp_dir(experiment, profile) / METADATA / f"{job_id}.parquet"
        try:
            rows = read_parquet(path, schema=METADATA_SCHEMA).to_pylist()
        except FileNotFoundError:
            return False
        except (OSError, pa.ArrowException) as exc:
            self._report(path, exc)
            return False
        return bool(rows) and rows[0]["status"] == "ok" and self._tables_readable(
            experiment, profile, rows[0], quarantine=False)

    def _quarantine_bad_metadata(self, experiment: str, profile: str) -> None:
        for path in self._files(self.exp_dir(experiment, profile) / METADATA):
            try:
                _check_parquet_ends(path)
            except (OSError, pa.ArrowException) as exc:
                self._report(path, exc)
                self.quarantine(experiment, profile, path)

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

    # ------------------------------------------------------------------ writing

    def commit(self, experiment: str, profile: str, job_id: str,
               tables: Mapping[str, pa.Table], meta: Mapping[str, Any],
               label_columns: Mapping[str, str] | None = None) -> None:
        """Store a finished job: each table atomically, then its metadata row (the commit).

        ``label_columns`` (axis -> label) are added to every table as string columns beside
        ``job_id`` so the files are self-describing for pandas / polars / DuckDB.
        """
        for name in tables:
            if name in RESERVED_DIRS or name.startswith((".", "_")) or "/" in name:
                raise StoreError(f"table name {name!r} is reserved or not a plain name")
        for name, table in tables.items():
            write_parquet_atomic(self.table_path(experiment, profile, name, job_id),
                                 _with_labels(table, job_id, label_columns or {}))
        row = dict(meta, job_id=job_id, status="ok", tables=sorted(tables),
                   rows=json.dumps({k: t.num_rows for k, t in sorted(tables.items())}))
        self._write_metadata(experiment, profile, row)

    def record_failure(self, experiment: str, profile: str, job_id: str,
                       meta: Mapping[str, Any]) -> None:
        row = dict(meta, job_id=job_id, status="failed", tables=[], rows="{}")
        self._write_metadata(experiment, profile, row)

    def _write_metadata(self, experiment: str, profile: str, row: Mapping[str, Any]) -> None:
        full = {f.name: row.get(f.name) for f in METADATA_SCHEMA}
        table = pa.Table.from_pylist([full], schema=METADATA_SCHEMA)
        write_parquet_atomic(
            self.exp_dir(experiment, profile) / METADATA / f"{row['job_id']}.parquet", table)

    def clear_checkpoint(self, experiment: str, profile: str, job_id: str) -> None:
        shutil.rmtree(self.checkpoint_dir(experiment, profile, job_id), ignore_errors=True)

    # ------------------------------------------------------------------ locks

    def try_lock(self, experiment: str, profile: str, job_id: str,
                 stale_s: float | None = None) -> JobLock | None:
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
        mutex = os.open(path.parent / ".takeover", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC,
                        0o666)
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
            return JobLock(path, fd, took_over=f"pid/host {holder} (no sign of life for "
                                               f"{age:.0f} s)")
        finally:
            os.close(mutex)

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
        return sorted(p.name for p in base.iterdir()
                      if p.is_dir() and p.name not in RESERVED_DIRS and not p.name.startswith("."))

    def planned_ids(self, experiment: str, profile: str) -> set[str] | None:
        plan = self.read_plan(experiment, profile)
        return None if plan is None else {j["id"] for j in plan["jobs"]}

    def read_table(self, experiment: str, profile: str, table: str,
                   job_ids: Iterable[str] | None = None,
                   all_jobs: bool = False) -> pa.Table | None:
        """The rows of ``table`` from committed ok jobs of the current plan.

        ``job_ids``: only these among them. ``all_jobs``: also jobs of earlier versions of the
        spec that are still stored (their ids are no longer planned). Unreadable files are
        reported in ``problems`` and skipped. None when there are no rows."""
        planned = None if all_jobs else self.planned_ids(experiment, profile)
        if table == METADATA:
            meta = self.metadata(experiment, profile)
            if planned is not None:
                meta = meta.filter(pa.array([j in planned for j in meta["job_id"].to_pylist()],
                                            pa.bool_()))
            return meta if meta.num_rows else None
        committed = self.completed(experiment, profile, verify=False)
        wanted = [j for j in (committed if job_ids is None else job_ids)
                  if j in committed and (planned is None or j in planned)]
        directory = self.exp_dir(experiment, profile) / table
        return self._read_files(self._files(directory, sorted(wanted)))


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
