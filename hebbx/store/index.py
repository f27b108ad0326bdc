"""The read side of the metadata: every job's row from where it is stored now (per-job
files and compacted parts, `MetadataIndex._view`), and the cache that spares reading
100 000 per-job files each time: metadata-index.parquet and its appended segments."""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hebbx.store.files import read_parquet, write_parquet_atomic
from hebbx.store.layout import (
    INDEX_FILE,
    INDEX_SEGMENTS,
    LOOSE,
    METADATA,
    METADATA_SCHEMA,
    READ_ATTEMPTS,
    StoreBusy,
    part_name,
    part_number,
)
from hebbx.store.rows import Rows

INDEX_FLUSH = 200  # commits per appended segment (a Store keeps them until then)
INDEX_MAX_SEGMENTS = 32  # more, and refresh_index folds them into INDEX_FILE


INDEX_SCHEMA = pa.schema(
    [
        *METADATA_SCHEMA,
        pa.field("_mtime_ns", pa.int64()),
        pa.field("_size", pa.int64()),
        pa.field("_inode", pa.int64()),
    ]
)
_VIEW_SCHEMA = pa.schema([*METADATA_SCHEMA, pa.field("_part", pa.int64())])


class MetadataIndex:
    """Store mixin: the metadata rows, read through the index and the parts."""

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
        for _attempt in range(READ_ATTEMPTS):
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
        else:
            raise StoreBusy(
                f"{experiment}/{profile}/metadata: its files moved under a concurrent "
                f"compaction on each of {READ_ATTEMPTS} reads; read again once it has finished"
            )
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
