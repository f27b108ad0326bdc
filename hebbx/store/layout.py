"""The store's layout on disk: the names of its folders and files, the metadata row's
schema, the version numbers, and the paths a Store builds from them (docs/store.md
describes the same layout for readers outside hebbx)."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa

# Part of every job id. 2: the authors' world (issue 8): bi-modal and Rosenbrock maps and
# their starts, the moved light at the corner, faulty readings exact, Baseline-A's switch.
# Jobs of a version-1 store keep their files; they no longer match any plan (`hebbx ls`
# counts them as unplanned) and the new plan's jobs run beside them.
SCHEMA_VERSION = 2
METADATA = "metadata"
RESERVED_DIRS = frozenset({METADATA, "checkpoints", "locks", "corrupt"})
# Top-level names under results/ that are not experiments.
RESERVED_EXPERIMENTS = frozenset({"tables", "exports", "adhoc"})  # adhoc: `hebbx evolve`
# A store with this file at its root is published (results/published): the runner adds no
# job made from uncommitted code to it unless asked to (RunOptions.allow_dirty).
PUBLISHED_FILE = "PUBLISHED"
PLAN_FILE = "plan.json"
PLAN_DIGEST_FILE = "plan-digest.json"  # sha256 of plan.json's manifest, for plan_unchanged
INDEX_FILE = "metadata-index.parquet"  # a cache of the per-job metadata rows, beside metadata/
# Rows committed since, appended to the cache as small files (seg-*.parquet): a dot-folder,
# so that no glob and no older hebbx sees it. refresh_index folds them into INDEX_FILE.
INDEX_SEGMENTS = ".metadata-index"
# The store layout, separate from SCHEMA_VERSION (which is part of every job id): 1, per-job
# files only; 2, also compacted parts (part-N.parquet in metadata/ and in each table's
# folder). A store gets the file with its first compaction; without one it is layout 1,
# which layout 2 reads unchanged.
LAYOUT_FILE = "layout.json"
LAYOUT_VERSION = 2
LAYOUT_ABOUT = (
    "metadata/part-N.parquet commits <table>/part-N.parquet (see hebbx "
    "docs/store.md); a job's per-job file, where there is one, wins over parts"
)
COMPACTION_LOCK = "_compaction"  # in locks/; not a job lock (those end in .lock)
LOOSE = 2**62  # the _part of a row read from a per-job file: above every part number


METADATA_SCHEMA = pa.schema(
    [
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
        # JSON: the CPU kernels the job ran on (hebbx.core.kernels.record); null before them
        ("kernels", pa.string()),
        # true: stored in a published store from uncommitted code, by request (--allow-dirty)
        ("allow_dirty", pa.bool_()),
    ]
)


def part_name(n: int) -> str:
    return f"part-{n:06d}.parquet"


def part_number(name: str) -> int | None:
    """N for "part-N.parquet" (a compacted part), None for a per-job file's name."""
    if name.startswith("part-") and name.endswith(".parquet"):
        digits = name[len("part-") : -len(".parquet")]
        if digits.isdigit():
            return int(digits)
    return None


class StoreError(ValueError):
    """A store problem the user must fix (bad name, missing experiment)."""


class StoreBusy(StoreError):
    """A read that found its files moved by a concurrent compaction on every attempt: it
    returns nothing rather than part of the rows."""


READ_ATTEMPTS = 5  # reads of a table a compaction may move files under, before StoreBusy


def layout_version(path: Path) -> int:
    """The store layout a folder's ``layout.json`` declares (1 without one): the one rule the
    Store and ``hebbx check`` read it by. StoreError for a file that is unreadable, not
    ``{"layout": <int >= 1>, ...}``, or of a layout newer than this hebbx reads."""
    try:
        value = json.loads(path.read_text())
    except FileNotFoundError:
        return 1
    except (OSError, ValueError) as exc:
        raise StoreError(
            f"{path}: unreadable ({exc}); it says how the store is laid out, so it must be "
            "repaired by hand"
        ) from None
    version = value.get("layout") if isinstance(value, dict) else None
    if type(version) is not int or version < 1:
        raise StoreError(
            f"{path}: 'layout' must be a whole number >= 1, not {version!r}; it says how the "
            "store is laid out, so it must be repaired by hand"
        )
    if version > LAYOUT_VERSION:
        raise StoreError(
            f"{path}: store layout {version} was written by a newer hebbx "
            f"(this one reads up to {LAYOUT_VERSION}); upgrade hebbx"
        )
    return version


def _check_name(name: str, what: str) -> str:
    if not name or name.startswith(".") or "/" in name or "\\" in name:
        raise StoreError(f"{what}: {name!r} is not a plain directory name")
    return name


class StorePaths:
    """Store mixin: where an experiment's files are, and which layout they follow."""

    @property
    def published(self) -> bool:
        """A published store (its root holds PUBLISHED_FILE)."""
        return (self.root / PUBLISHED_FILE).is_file()

    def exp_dir(self, experiment: str, profile: str) -> Path:
        return self.root / _check_name(experiment, "experiment") / _check_name(profile, "profile")

    def table_path(self, experiment: str, profile: str, table: str, job_id: str) -> Path:
        return self.exp_dir(experiment, profile) / table / f"{job_id}.parquet"

    def checkpoint_dir(self, experiment: str, profile: str, job_id: str) -> Path:
        return self.exp_dir(experiment, profile) / "checkpoints" / job_id

    def table_names(self, experiment: str, profile: str) -> list[str]:
        base = self.exp_dir(experiment, profile)
        if not base.is_dir():
            return []
        return sorted(
            p.name
            for p in base.iterdir()
            if p.is_dir() and p.name not in RESERVED_DIRS and not p.name.startswith(".")
        )

    def no_results(self, experiment: str, profile: str) -> str:
        """Why ``experiment`` has nothing under ``profile``, naming the profiles it has."""
        have = [p for e, p in self.experiments() if e == experiment]
        if not have:
            return f"experiment {experiment!r} has no results in {self.root}"
        return (
            f"experiment {experiment!r} has no results in profile {profile!r}; it has "
            f"results in profile{'s' if len(have) > 1 else ''} {', '.join(have)} "
            "(--profile), or run its spec with this profile first"
        )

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

    def _check_layout(self, experiment: str, profile: str) -> None:
        path = self.exp_dir(experiment, profile) / LAYOUT_FILE
        if path not in self._layouts:
            self._layouts[path] = layout_version(path)
