"""Slimming a store for publishing: keep each job's genome only in its best row.

An evolution's ``generations`` table holds the best genome of every generation (about
0.6 MB for a paper-budget Hebbian run); the analyses, figures and store references read
only the genome of each job's best generation. ``slim_part`` rewrites one compacted part
so that the genome column is null in every other row; nothing else changes (every row,
every other column, the rows' order). A store reference resolves to the same genome and
record afterwards, since it already picks, per job, the first row of the highest fitness
among the rows that hold a genome (hebbx/spec/references.py).

The rewrite is atomic (a reader sees the old part or the new one, each with the same
rows) and recorded in the part's schema metadata, so a second pass skips it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hebbx.core.atomic import atomic_file

SLIM_KEY = b"hebbx.slim"


def slim_rule(fitness: str, genome: str) -> bytes:
    return json.dumps(
        {"column": genome, "kept_in": f"each job's first row of its highest {fitness}"},
        sort_keys=True,
    ).encode()


def best_rows(job_ids: pa.ChunkedArray | pa.Array, fitness: np.ndarray) -> np.ndarray:
    """Boolean mask: for each job (rows of one job may be anywhere), its first row of the
    highest non-NaN ``fitness``; a job without any fitness keeps none."""
    if isinstance(job_ids, pa.ChunkedArray):
        job_ids = job_ids.combine_chunks()
    codes = pc.dictionary_encode(job_ids).indices.to_numpy()
    keep = np.zeros(len(codes), dtype=bool)
    valid = ~np.isnan(fitness)
    if not valid.any():
        return keep
    # sort valid rows by (job, -fitness, row): the first of each job is its best
    rows = np.flatnonzero(valid)
    order = np.lexsort((rows, -fitness[rows], codes[rows]))
    ordered = rows[order]
    first = np.ones(len(ordered), dtype=bool)
    first[1:] = codes[ordered[1:]] != codes[ordered[:-1]]
    keep[ordered[first]] = True
    return keep


def slim_part(path: Path, fitness: str, genome: str) -> bool:
    """Null ``genome`` in every row of the part at ``path`` but each job's best (see
    best_rows); False if the part is already slim or lacks the columns."""
    rule = slim_rule(fitness, genome)
    with pq.ParquetFile(path, page_checksum_verification=True) as part:
        schema = part.schema_arrow
        if (schema.metadata or {}).get(SLIM_KEY) == rule:
            return False
        if not {"job_id", fitness, genome} <= set(schema.names):
            return False
        head = part.read(columns=["job_id", fitness], use_threads=False)
        values = head.column(fitness).to_numpy(zero_copy_only=False).astype(np.float64)
        keep = best_rows(head.column("job_id"), values)
        out_schema = schema.with_metadata({**(schema.metadata or {}), SLIM_KEY: rule})
        with (
            atomic_file(path) as fh,
            pq.ParquetWriter(fh, out_schema, write_page_checksum=True) as writer,
        ):
            start = 0
            for batch in part.iter_batches(batch_size=4096, use_threads=False):
                mask = pa.array(keep[start : start + batch.num_rows])
                start += batch.num_rows
                column = batch.schema.get_field_index(genome)
                slimmed = pc.if_else(
                    mask, batch.column(column), pa.nulls(batch.num_rows, batch.schema[column].type)
                )
                writer.write_batch(
                    pa.RecordBatch.from_arrays(
                        [slimmed if i == column else c for i, c in enumerate(batch.columns)],
                        schema=out_schema,
                    )
                )
    return True


def slim_genomes(store, experiment: str, profile: str) -> list[str] | None:
    """Slim the table where this experiment's kind keeps genomes (the store references'
    source: an evolution's generations); [] for kinds that keep none. See Store.slim."""
    from hebbx.spec.references import REFERENCE_SOURCES

    plan = store.read_plan(experiment, profile, configs=False)
    source = REFERENCE_SOURCES.get(plan.get("kind")) if plan else None
    if source is None:
        return []
    return store.slim(experiment, profile, source.table, source.fitness, source.genome)
