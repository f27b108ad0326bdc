"""Rows of the store's tables as callers meet them: metadata rows as a lazy mapping
(`Rows`), and the runs of one job's rows in a job_id column (job_runs, id_order), which
let readers order millions of rows by job without comparing a string per row."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc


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


# job_id read as a dictionary (read_table(dictionary_ids=True)): the files store it
# dictionary-encoded, so 2.5 M rows of 100 000 jobs then need 100 000 strings, not 2.5 M
DICT_IDS = pa.dictionary(pa.int32(), pa.string())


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
