"""Reading a stored table: the rows of the committed jobs of the current plan, from their
per-job files and their parts, in job id order."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hebbx.store.files import present_columns
from hebbx.store.layout import LOOSE, METADATA, READ_ATTEMPTS, StoreBusy, part_name
from hebbx.store.rows import DICT_IDS, id_order


class TableReading:
    """Store mixin: read_table."""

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
        for _attempt in range(READ_ATTEMPTS):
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
                        ids_read = read.column(i).dictionary_encode().cast(DICT_IDS)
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
        else:
            raise StoreBusy(
                f"{experiment}/{profile}/{table}: its files moved under a concurrent "
                f"compaction on each of {READ_ATTEMPTS} reads; read again once it has finished"
            )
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
        with self._reading(path, jobs.to_pylist, "its jobs will rerun"):
            with pq.ParquetFile(
                path,
                read_dictionary=["job_id"] if dictionary_ids else None,
                pre_buffer=False,
                page_checksum_verification=True,
            ) as part:
                table = part.read(
                    columns=present_columns(columns, part.schema_arrow), use_threads=False
                )
            if total == len(jobs):  # every job of the part: no filter needed
                return table
            return table.filter(pc.is_in(table.column("job_id"), value_set=jobs))
        return None
