"""Reading and writing the store's files: parquet with every page's checksum (written
atomically, read verified), JSON written atomically, and many per-job files read as one
table. Nothing here knows what the files mean."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from hebbx.core.atomic import atomic_write
from hebbx.store.layout import part_number

READ_BATCH = 1000  # files per dataset scan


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


def write_json_atomic(path: Path, obj: Any) -> None:
    data = json.dumps(obj, indent=1, sort_keys=True).encode()
    atomic_write(path, lambda fh: fh.write(data))


def check_parquet_ends(path: Path) -> None:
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


def present_columns(columns: list[str] | None, schema: pa.Schema) -> list[str] | None:
    return None if columns is None else [c for c in columns if c in schema.names]


class FileReads:
    """Store mixin: many per-job parquet files read as one table, damage reported."""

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
                parts.append(dataset.to_table(columns=present_columns(columns, dataset.schema)))
                continue
            except (OSError, pa.ArrowException):
                pass
            for f in batch:
                jobs = self._file_jobs(f)
                with self._reading(f, jobs, "its job will rerun", gone is None) as read:
                    table = read_parquet(f, schema=schema)
                    cols = present_columns(columns, table.schema)
                    parts.append(table if cols is None else table.select(cols))
                if read.state == "missing" and gone is not None:
                    gone.append(f)
                elif read.state == "damaged" and bad is not None:
                    bad.append(f)
        parts = [p for p in parts if p.num_rows or len(parts) == 1]
        if not parts:
            return None
        return pa.concat_tables(parts, promote_options="default") if len(parts) > 1 else parts[0]
