"""Damage met while reading, and setting damaged files aside: a Store records each
unreadable or missing file it meets (``problems``, ``damaged``), raises DamagedData for
them once a read is done (hebbx.store.damage), and, for the runner, moves them to
corrupt/ so that their jobs rerun."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from hebbx.store.damage import (
    Damage,
    DamagedData,
    first_line,
    job_row_counts,
    listed_without_file,
    row_count_errors,
    rows_said,
)
from hebbx.store.files import check_parquet_ends
from hebbx.store.layout import LOOSE, METADATA, part_name, part_number


class Outcome:
    """What became of one read under ``Quarantine._reading``: "ok", "missing", "damaged"."""

    state = "ok"


class Quarantine:
    """Store mixin: damage recorded, refused, checked for and set aside."""

    @contextlib.contextmanager
    def _reading(
        self,
        path: Path,
        jobs: Sequence[str] | Callable[[], Sequence[str]],
        rerun: str,
        report_missing: bool = True,
    ) -> Iterator[Outcome]:
        """The one rule for a stored file read in the with-block: vanished is "missing"
        (reported, naming ``rerun``, unless ``report_missing`` is False: a caller that knows
        why it can vanish), any other read error "damaged" (reported); either ends the
        block, and the caller reads the outcome's ``state``. ``jobs``: whose data the file
        holds (a callable: worked out only when something went wrong)."""
        outcome = Outcome()
        try:
            yield outcome
        except FileNotFoundError:
            outcome.state = "missing"
            if report_missing:
                self._missing(path, list(jobs() if callable(jobs) else jobs), rerun)
        except (OSError, pa.ArrowException) as exc:
            outcome.state = "damaged"
            self._report(path, exc, list(jobs() if callable(jobs) else jobs))

    def _report(self, path: Path, exc: BaseException, jobs: Iterable[str] = ()) -> None:
        """An unreadable file met while reading (``jobs``: whose data it holds)."""
        self._damaged(path, f"unreadable ({first_line(exc)})", jobs)

    def _missing(self, path: Path, jobs: Sequence[str], consequence: str) -> None:
        """A file that a metadata row says is there and is not."""
        self.problems.append(f"{path}: missing; {consequence}")
        self.damaged.append(Damage(path, "missing", tuple(jobs)))

    def _damaged(self, path: Path, problem: str, jobs: Iterable[str] = ()) -> None:
        self.problems.append(f"{path}: {problem}; skipped")
        self.damaged.append(Damage(path, problem, tuple(jobs)))

    def _refuse(self, start: int, skip: bool | None = None) -> None:
        """Raise DamagedData for the damage met since ``damaged[start]``, unless skipping
        it (``skip``; None: as this Store does)."""
        if self.skip_damaged if skip is None else skip:
            return
        if len(self.damaged) > start:
            raise DamagedData(self.damaged[start:], self.root)

    @staticmethod
    def _file_jobs(path: Path) -> tuple[str, ...]:
        """The job a per-job file belongs to; () for a part (its rows say which)."""
        return () if part_number(path.name) is not None else (path.stem,)

    def _tables_readable(
        self,
        experiment: str,
        profile: str,
        record: Mapping[str, Any],
        quarantine: bool,
        deep: bool = False,
    ) -> bool:
        """Whether every table file of a per-job record is whole (``deep``: every page reads
        and it holds the rows its ``rows`` says)."""
        ok = True
        job = record["job_id"]
        for table in record["tables"] or []:
            path = self.table_path(experiment, profile, table, job)
            said = {job: rows_said(record.get("rows"), table)} if deep else {}
            state = self._file_state(path, [job], said, deep, f"job {job} will rerun")
            if state != "ok":
                ok = False
                if state == "damaged" and quarantine:
                    self.quarantine(experiment, profile, path)
        return ok

    def _file_state(
        self, path: Path, jobs: Sequence[str], said: dict, deep: bool, rerun: str
    ) -> str:
        """ "ok", or "missing" / "damaged" (reported, naming ``rerun``) for one stored table
        file: whole (its last page), or with ``deep`` every page read and the rows that
        ``said`` (job -> rows its metadata says) counted."""
        with self._reading(path, jobs, rerun) as read:
            if deep:
                wrong = row_count_errors(job_row_counts(path), said)
                if wrong:
                    self._damaged(path, f"row counts differ ({wrong})", list(jobs))
                    read.state = "damaged"
            else:
                check_parquet_ends(path)
        return read.state

    def _lost_files(
        self, experiment: str, profile: str, view: pa.Table, table: str, files: Sequence[Path]
    ) -> bool:
        """Report as missing the per-job table files that ``view``'s loose rows (job_id,
        tables, _part) list and ``files`` lacks; False instead when a compaction moved
        them meanwhile (their per-job metadata files went first): the caller looks again."""
        lost = listed_without_file(view.filter(pc.equal(view["_part"], LOOSE)), table, files)
        if not lost:
            return True
        loose, _parts = self._scan_metadata(experiment, profile)
        if any(job not in loose for job in lost):
            return False
        directory = self.exp_dir(experiment, profile) / table
        for job in lost:
            self._missing(directory / f"{job}.parquet", [job], "its job will rerun")
        return True

    def _part_readable(
        self,
        experiment: str,
        profile: str,
        n: int,
        tables: Iterable[str],
        quarantine: bool,
        deep: bool,
        jobs: Sequence[str],
        rows: Sequence[str | None] | None = None,
    ) -> bool:
        """Whether every table file of part ``n`` is whole (``deep``: every page reads
        and holds the rows that ``rows``, the jobs' metadata, says). A damaged part is
        moved aside whole (``quarantine``), so its jobs rerun and no reader, hebbx or a
        glob, sees their rows twice."""
        base = self.exp_dir(experiment, profile)
        for table in sorted(tables):
            path = base / table / part_name(n)
            said = {j: rows_said(r, table) for j, r in zip(jobs, rows or [], strict=False)}
            rerun = f"its {len(jobs)} jobs will rerun"
            if self._file_state(path, jobs, said if deep else {}, deep, rerun) != "ok":
                if quarantine:
                    self._quarantine_part(experiment, profile, n)
                return False
        return True

    def _quarantine_part(self, experiment: str, profile: str, n: int) -> None:
        base = self.exp_dir(experiment, profile)
        # the metadata part first: from then on no table file of the part counts
        for directory in [
            base / METADATA,
            *(base / t for t in self.table_names(experiment, profile)),
        ]:
            path = directory / part_name(n)
            if path.is_file():
                self.quarantine(experiment, profile, path)

    def _quarantine_bad_metadata(self, experiment: str, profile: str) -> None:
        directory = self.exp_dir(experiment, profile) / METADATA
        if not directory.is_dir():
            return
        for path in sorted(directory.glob("*.parquet")):
            if path.name.startswith((".", "_")):
                continue
            with self._reading(path, self._file_jobs(path), "", report_missing=False) as read:
                check_parquet_ends(path)
            if read.state == "damaged":
                n = part_number(path.name)
                if n is None:
                    self.quarantine(experiment, profile, path)
                else:
                    self._quarantine_part(experiment, profile, n)

    def quarantine(self, experiment: str, profile: str, path: Path) -> Path:
        """Move an unreadable file to corrupt/<table>/ so a rerun replaces it."""
        base = self.exp_dir(experiment, profile)
        target = base / "corrupt" / path.parent.name / path.name
        target.parent.mkdir(parents=True, exist_ok=True)
        n = 1
        while target.exists():
            target = target.with_name(f"{path.name}.{n}")
            n += 1
        os.replace(path, target)
        self.problems.append(f"{path}: moved aside to {target}")
        return target
