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
counted twice. A reader that meets a damaged file raises DamagedData (hebbx.store.damage)
once its read is done, unless the Store skips damage. Nothing here imports the rest of hebbx.

One module per concern, each a mixin of `Store`:

    layout      names on disk, the metadata schema, versions, paths    (StorePaths)
    files       parquet and JSON read and written; many files as one  (FileReads)
    plans       plan.json and plan-digest.json                         (PlanFiles)
    commit      the commit protocol: tables, then the metadata row     (Commits)
    index       metadata rows through the index cache and the parts    (MetadataIndex)
    quarantine  damage recorded, refused and set aside                 (Quarantine)
    parts       compaction, slimming, a crashed compaction's tidy-up   (Compaction)
    locks       job locks, their heartbeat and take-over               (JobLocks)
    reading     read_table                                             (TableReading)
    export      export_table                                           (TableExport)
    damage      DamagedData and the checks the readers and `hebbx check` share
    check       `hebbx check`, a read-only scrub of a whole store

Mixins, not helper objects: every concern reads and writes one Store's state (its caches,
``problems``, ``damaged``) and calls the others' methods (a compaction reads the view, a
read reports damage), so each method moved unchanged, and ``Store`` stays the one object
callers hold and tests patch. The state itself is set up here, in one place.
"""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow as pa

from hebbx.store.commit import Commits
from hebbx.store.damage import Damage, DamagedData
from hebbx.store.export import EXPORT_JOBS, TableExport, UnsortedExport
from hebbx.store.files import (
    READ_BATCH,
    FileReads,
    read_parquet,
    write_json_atomic,
    write_parquet_atomic,
)
from hebbx.store.index import (
    INDEX_FLUSH,
    INDEX_MAX_SEGMENTS,
    INDEX_SCHEMA,
    MetadataIndex,
)
from hebbx.store.layout import (
    COMPACTION_LOCK,
    INDEX_FILE,
    INDEX_SEGMENTS,
    LAYOUT_ABOUT,
    LAYOUT_FILE,
    LAYOUT_VERSION,
    LOOSE,
    METADATA,
    METADATA_SCHEMA,
    PLAN_DIGEST_FILE,
    PLAN_FILE,
    RESERVED_DIRS,
    RESERVED_EXPERIMENTS,
    SCHEMA_VERSION,
    StoreBusy,
    StoreError,
    StorePaths,
    part_name,
    part_number,
)
from hebbx.store.locks import JobLock, JobLocks
from hebbx.store.parts import PART_JOBS, Compaction, CompactResult
from hebbx.store.plans import (
    PLAN_DIGEST_VERSION,
    PlanFiles,
    PlanJobs,
    manifest_digest,
    plan_digest,
)
from hebbx.store.quarantine import Quarantine
from hebbx.store.reading import TableReading
from hebbx.store.rows import Rows, id_order, job_runs, runs_to_rows

__all__ = [
    "COMPACTION_LOCK",
    "EXPORT_JOBS",
    "INDEX_FILE",
    "INDEX_FLUSH",
    "INDEX_MAX_SEGMENTS",
    "INDEX_SCHEMA",
    "INDEX_SEGMENTS",
    "LAYOUT_ABOUT",
    "LAYOUT_FILE",
    "LAYOUT_VERSION",
    "LOOSE",
    "METADATA",
    "METADATA_SCHEMA",
    "PART_JOBS",
    "PLAN_DIGEST_FILE",
    "PLAN_DIGEST_VERSION",
    "PLAN_FILE",
    "READ_BATCH",
    "RESERVED_DIRS",
    "RESERVED_EXPERIMENTS",
    "SCHEMA_VERSION",
    "CompactResult",
    "Damage",
    "DamagedData",
    "JobLock",
    "PlanJobs",
    "Rows",
    "Store",
    "StoreBusy",
    "StoreError",
    "UnsortedExport",
    "manifest_digest",
    "id_order",
    "job_runs",
    "plan_digest",
    "read_parquet",
    "runs_to_rows",
    "write_json_atomic",
    "part_name",
    "part_number",
    "write_parquet_atomic",
]


class Store(
    StorePaths,
    FileReads,
    PlanFiles,
    Commits,
    MetadataIndex,
    Quarantine,
    Compaction,
    JobLocks,
    TableReading,
    TableExport,
):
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
