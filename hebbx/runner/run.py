"""One run of a plan: what is already stored, what runs (all of the plan, or RunOptions.only),
the pool it runs on, each finished job's metadata row and commit, and the maintenance around
it (plan.json, the metadata index, compaction). The loop itself is hebbx.runner.loop."""

from __future__ import annotations

import errno
import json
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pyarrow as pa

from hebbx.pipeline.progress import ProgressSink
from hebbx.runner.backends import open_pool
from hebbx.runner.errors import PublishRefused, StoreUnwritable
from hebbx.runner.loop import RunLoop
from hebbx.runner.options import RunOptions, RunSummary
from hebbx.runner.pool import Pool, cores
from hebbx.runner.processes import _refuse_in_bootstrap
from hebbx.runner.versions import provenance
from hebbx.runner.worker import JobOutcome, JobPayload, resolve_task
from hebbx.spec import Job, Plan, import_plugins
from hebbx.store import Store

WRITE_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EFBIG}
)


def _utc(t: float) -> datetime:
    return datetime.fromtimestamp(t, tz=UTC)


def _where(exc: OSError, default: Path) -> Path:
    """The file an OSError names, or its folder when it is an atomic write's temp file."""
    if not exc.filename:
        return default
    path = Path(exc.filename)
    return path.parent if path.name.startswith(".") else path


def _last_line(text: str | None) -> str:
    lines = [ln for ln in (text or "").strip().splitlines() if ln.strip()]
    return lines[-1].strip() if lines else "unknown error"


class _Run(RunLoop):
    """One plan's run: set up by ``run``, then the loop (RunLoop) until every job is done."""

    def __init__(
        self, plan: Plan, store: Store, options: RunOptions, progress: ProgressSink
    ) -> None:
        self.plan, self.store, self.options, self.progress = plan, store, options, progress
        self.exp, self.profile = plan.spec.name, plan.profile
        self.summary = RunSummary(self.exp, self.profile, len(plan.jobs))
        self.base = provenance()
        self.base["backend"] = options.backend if options.workers != 0 else "inline"
        self.attempts: dict[str, int] = {}
        dirty = str(self.base.get("git_commit") or "").endswith("+dirty")
        self.dirty_allowed = bool(dirty and options.allow_dirty and store.published)
        self.since_compact = 0  # jobs stored since the last compaction

    def meta(self, job: Job, outcome: JobOutcome) -> dict[str, Any]:
        spec = self.plan.spec
        return dict(
            self.base,
            experiment=self.exp,
            profile=self.profile,
            kind=job.kind,
            attempt=self.attempts.get(job.id, 0) + 1,
            index=job.index,
            position=list(job.position),
            point=json.dumps(job.labels),
            config=json.dumps(job.config, sort_keys=True),
            sources=json.dumps(job.sources),
            seed_entropy=str(job.entropy),
            spawn_key=list(job.spawn_key),
            spec_name=spec.path.name,
            spec_path=spec.recorded_path,
            spec_hash=spec.spec_hash,
            worker_host=outcome.host,
            worker_pid=outcome.pid,
            start=_utc(outcome.start),
            end=_utc(outcome.end),
            wall_s=outcome.end - outcome.start,
            error=outcome.error,
            kernels=outcome.kernels,
            allow_dirty=self.dirty_allowed,
        )

    def payload(self, job: Job, pool: Pool) -> JobPayload:
        ckpt = self.store.checkpoint_dir(self.exp, self.profile, job.id)
        if self.options.restart:
            self.store.clear_checkpoint(self.exp, self.profile, job.id)
        return JobPayload(
            job.id,
            job.kind,
            job.config,
            job.entropy,
            job.spawn_key,
            str(ckpt.resolve()),
            self.plan.spec.plugins,
            pool.threads,
            pool.channel,
            job.sources,
        )

    def record(self, job: Job, outcome: JobOutcome) -> bool:
        meta = self.meta(job, outcome)
        if outcome.status == "ok":
            try:
                self.store.commit(self.exp, self.profile, job.id, outcome.tables, meta, job.labels)
            except OSError as exc:
                if exc.errno in WRITE_ERRNOS:  # the store's fault, not the job's: stop
                    raise StoreUnwritable(
                        f"{_where(exc, self.store.root)}: cannot write ({exc.strerror})"
                    ) from None
                outcome.status, outcome.error = "failed", traceback.format_exc()
                meta = self.meta(job, outcome)
            except Exception:
                outcome.status, outcome.error = "failed", traceback.format_exc()
                meta = self.meta(job, outcome)
            else:
                self.store.clear_checkpoint(self.exp, self.profile, job.id)
                self.summary.completed += 1
                self.since_compact += 1
                self.progress.finished(job.id, job.describe(), "ok", meta["wall_s"])
                return True
        self._writing(
            lambda: self.store.record_failure(self.exp, self.profile, job.id, meta), self.store.root
        )
        self.summary.failed += 1
        self.summary.failures.append((job.describe(), _last_line(outcome.error)))
        self.progress.finished(
            job.id, job.describe(), "failed", meta["wall_s"], _last_line(outcome.error)
        )
        return False

    def run(self) -> RunSummary:
        resolve_task_in_parent(self.plan)
        exp, prof = self.exp, self.profile
        # Read before writing anything: a complete store (even a read-only one) needs no
        # write, and a backend that cannot start must leave the store as it was. Damaged
        # jobs count as not done: the runner is the repair (below, they are set aside).
        done = self.store.completed(
            exp, prof, deep=self.options.verify, columns=(), skip_damaged=True
        )
        jobs, ids = self.plan.jobs, self.plan.ids
        chosen = self._chosen()
        pending = [jobs[i] for i in chosen if ids[i] not in done]
        if not pending:
            self.summary.already = len(chosen)
            self.progress.begin(f"{exp}[{prof}]", len(chosen), self.summary.already, 0)
            self._write_plan_if_changed()
            for problem in dict.fromkeys(self.store.problems):
                self.progress.note(f"warning: {problem}")
            self.progress.end()
            return self.summary
        self._refuse_dirty_publish(len(pending))
        opts = self.options
        workers = cores() if opts.workers is None else opts.workers
        pool = open_pool(
            opts.backend, workers, opts.threads_per_worker or 0, opts.scheduler, len(pending)
        )
        try:
            self._writing(
                lambda: self.store.write_plan(exp, prof, self.plan.manifest(), self.plan.digest()),
                self.store.exp_dir(exp, prof),
            )
            self._refresh_index()  # first: the checks below then read one cache
            done = self.store.completed(
                exp, prof, quarantine=True, deep=self.options.verify, columns=()
            )
        except BaseException:
            pool.close(stop=True)
            raise
        attempts = self.store.records(exp, prof, ["attempt"], skip_damaged=True).column("attempt")
        self.attempts = {j: a or 0 for j, a in attempts.items()}
        todo = deque(jobs[i] for i in chosen if ids[i] not in done)
        self.summary.already = len(chosen) - len(todo)
        self.progress.begin(f"{exp}[{prof}]", len(chosen), self.summary.already, len(todo))
        for problem in dict.fromkeys(self.store.problems):
            self.progress.note(f"warning: {problem}")
        if not todo:
            pool.close(stop=False)
            self.progress.end()
            return self.summary
        return self._loop(pool, todo)

    def _refuse_dirty_publish(self, pending: int) -> None:
        commit = str(self.base.get("git_commit") or "")
        if self.store.published and commit.endswith("+dirty") and not self.options.allow_dirty:
            raise PublishRefused(
                f"{self.store.root}: a published store; {pending} job(s) of "
                f"{self.exp}[{self.profile}] would be made from uncommitted changes to hebbx/ "
                f"(commit {commit}): commit them first, or pass --allow-dirty (recorded in "
                "each job's metadata)"
            )

    def _chosen(self) -> list[int]:
        """Indices of the plan's jobs this run may run: all, or those with the labels of
        RunOptions.only (checked against the axes by hebbx.pipeline.experiments.check_only)."""
        return self.plan.chosen(self.options.only)

    def _writing(self, write: Callable[[], object], where: Path) -> None:
        try:
            write()
        except OSError as exc:
            if exc.errno in WRITE_ERRNOS:
                raise StoreUnwritable(
                    f"{_where(exc, where)}: cannot write ({exc.strerror})"
                ) from None
            raise

    def _write_plan_if_changed(self) -> None:
        digest = self.plan.digest()  # the manifest is built only when it must be written
        if self.store.plan_unchanged(self.exp, self.profile, self.plan.manifest, digest):
            return
        try:
            self.store.write_plan(self.exp, self.profile, self.plan.manifest(), digest)
        except OSError as exc:  # e.g. a read-only store: every job is stored, nothing to do
            self.progress.note(f"warning: could not update plan.json: {exc.strerror}")

    def _compact(self) -> None:
        """Move the stored jobs' per-job files into parts once ``compact_every`` of them
        are loose (a failure only leaves them loose: the store stays as it was)."""
        self.since_compact = 0
        try:
            result = self.store.compact(self.exp, self.profile, min_jobs=self.options.compact_every)
        except (OSError, pa.ArrowException) as exc:
            self.progress.note(
                f"warning: compaction of {self.exp}[{self.profile}] stopped "
                f"({exc}); the jobs stay in per-job files"
            )
            return
        if result is not None and result.jobs:
            self._refresh_index()

    def _refresh_index(self) -> None:
        try:
            self.store.refresh_index(self.exp, self.profile)
        except OSError as exc:  # a cache: readers fall back to the per-job files
            self.progress.note(f"warning: could not write the metadata index: {exc}")


def resolve_task_in_parent(plan: Plan) -> None:
    import_plugins(plan.spec.plugins)
    resolve_task(plan.spec.kind)


def run_plan(
    plan: Plan,
    store: Store,
    options: RunOptions | None = None,
    progress: ProgressSink | None = None,
) -> RunSummary:
    """Run every job of ``plan`` not yet stored; returns counts (see RunSummary)."""
    _refuse_in_bootstrap()
    return _Run(plan, store, options or RunOptions(), progress or ProgressSink()).run()


def run_plans(
    plans: Sequence[Plan],
    store: Store,
    options: RunOptions | None = None,
    progress: ProgressSink | None = None,
) -> list[RunSummary]:
    return [run_plan(p, store, options, progress) for p in plans]
