"""The commit protocol: a finished job's tables are written first, each atomically, then
its metadata row, which commits it; a job counts as stored when that row says "ok" and
every table it lists is readable (`Commits.completed`)."""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hebbx.store.files import read_parquet, write_parquet_atomic
from hebbx.store.layout import (
    LOOSE,
    METADATA,
    METADATA_SCHEMA,
    RESERVED_DIRS,
    StoreError,
    part_name,
)
from hebbx.store.rows import Rows


class Commits:
    """Store mixin: committing jobs, and which jobs are committed."""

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
