"""Compaction and slimming: the stored jobs' per-job files moved into parts
(``metadata/part-N.parquet`` commits ``<table>/part-N.parquet``), a crashed compaction's
leftovers tidied, and a part's genomes kept only in each job's best row (hebbx/pipeline/slim.py)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hebbx.core.atomic import atomic_file, fsync_dir
from hebbx.store.files import READ_BATCH, write_json_atomic, write_parquet_atomic
from hebbx.store.layout import (
    COMPACTION_LOCK,
    LAYOUT_ABOUT,
    LAYOUT_FILE,
    LAYOUT_VERSION,
    LOOSE,
    METADATA,
    METADATA_SCHEMA,
    part_name,
    part_number,
)
from hebbx.store.locks import try_flock

PART_JOBS = 25_000  # jobs per compacted part at most


@dataclass
class CompactResult:
    jobs: int = 0  # jobs moved into parts
    parts: list[str] = field(default_factory=list)  # the parts written
    tidied: int = 0  # files left by a crashed compaction, removed


class Compaction:
    """Store mixin: compact, slim and tidy."""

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
        with try_flock(base / "locks" / COMPACTION_LOCK) as held:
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
        every compacted part of ``table`` (hebbx/pipeline/slim.py); per-job files are left as they
        are, so compact first. Returns the parts rewritten; None when another process is
        compacting this store."""
        from hebbx.pipeline.slim import slim_part

        base = self.exp_dir(experiment, profile)
        if not (base / table).is_dir():
            return []
        with try_flock(base / "locks" / COMPACTION_LOCK) as held:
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
