"""Exporting a stored table to one parquet or CSV file, batch by batch: memory bounded by
a batch and the job ids, the parts merged as they are read (each holds its jobs in job id
order)."""

from __future__ import annotations

import bisect
import itertools
import json
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hebbx.core.atomic import atomic_file
from hebbx.store.files import READ_BATCH
from hebbx.store.layout import LOOSE, METADATA, StoreError, part_name
from hebbx.store.rows import id_order, job_runs

EXPORT_JOBS = 2000  # jobs per batch of rows that export_table writes


class TableExport:
    """Store mixin: export_table."""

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
            except UnsortedExport:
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


class _Retry(Exception):
    """export_table: start again (leaving out the damaged ``parts``)."""

    def __init__(
        self, parts: Mapping[int, tuple[Path, BaseException, list[str]]] | None = None
    ) -> None:
        super().__init__()
        self.parts = dict(parts or {})


class UnsortedExport(Exception):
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
                raise UnsortedExport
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
