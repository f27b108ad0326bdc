"""Experiment commands: plan, run.

Exit codes: 0 everything stored; 1 some job failed or is still pending; 2 bad input (a spec
error, printed as ``file: key: problem``, before anything is written); 130 interrupted.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from hebbx.cli import checks, options
from hebbx.cli.app import app
from hebbx.cli.options import (
    LISTED_JOBS,
    AllJobsOpt,
    ProfileOpt,
    ResultsOpt,
    load_specs_or_fail,
    print_store_warnings,
)


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    def handler(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# ----------------------------------------------------------------------------- plan


@app.command(epilog="Example: hebbx plan experiments/scalability.toml --profile ci")
def plan(
    specs: Annotated[list[Path], typer.Argument(help="Spec files (or directories of them).")],
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    workers: Annotated[
        int | None, typer.Option(help="Workers assumed for the time estimate (default: cores).")
    ] = None,
    all_jobs: AllJobsOpt = False,
    where: Annotated[
        list[str] | None,
        typer.Option(
            help="Only the jobs with these labels, AXIS=LABEL[,LABEL...], as `hebbx run "
            "--where` runs them; repeat for several axes."
        ),
    ] = None,
    follow: Annotated[
        bool,
        typer.Option(
            "--follow/--no-follow",
            help="Also show the specs that the given ones reference (found beside them), "
            "as `hebbx run` runs them first.",
        ),
    ] = True,
    profiles: Annotated[
        bool,
        typer.Option("--profiles", help="List each spec's profiles with their job counts, only."),
    ] = False,
) -> None:
    """Show the jobs of each spec, which are stored already, and what the rest will cost.

    Nothing is written. Cost is in robot-steps for evolve and retest (robots x control
    steps x trials); the time estimate uses the wall time per unit of cost of this
    experiment's jobs stored so far (any profile)."""
    from rich.table import Table

    from hebbx.pipeline.experiments import plan_status
    from hebbx.runner import cores
    from hebbx.spec import SpecError
    from hebbx.store import Store

    if workers is not None and workers < 1:
        checks.fail(f"--workers: must be at least 1, not {workers}")
    if profiles:
        checks.results_dir(results)
        _list_profiles(specs, Store(results))
        return
    only = _where_labels(where)
    checks.results_dir(results)
    store = Store(results)
    console = options.console()
    loaded = load_specs_or_fail(specs, profile, follow=follow)
    totals = {"jobs": 0, "pending": 0, "core_hours": 0.0, "unpriced": 0}
    for spec in loaded:
        try:
            status = plan_status(spec, profile, store, only)
        except SpecError as exc:
            checks.fail(str(exc))
        pending = len(status.jobs) - status.counts["stored"]
        totals["jobs"] += len(status.jobs)
        totals["pending"] += pending
        if status.core_hours is not None:
            totals["core_hours"] += status.core_hours
        elif status.pending_cost:
            totals["unpriced"] += 1
        the_plan = status.plan
        table = Table(title=f"{spec.name} [{profile}] ({spec.path})")
        for col in ("#", "job id", *[a.name for a in the_plan.axes], "status", "cost"):
            table.add_column(col, no_wrap=col == "job id")
        for js in status.jobs if all_jobs else status.jobs[:LISTED_JOBS]:
            table.add_row(
                str(js.job.index),
                js.job.id or "?",
                *[lab for _, lab in js.job.point],
                _STATUS_TEXT[js.status],
                f"{js.cost:.3g}",
            )
        console.print(table)
        if len(status.jobs) > len(table.rows):
            console.print(f"... {len(status.jobs) - len(table.rows)} more jobs (--all)")
        for message in status.waiting:
            console.print(f"waiting: {message}")
        summary = ", ".join(f"{n} {k}" for k, n in status.counts.items() if n)
        chosen = f" (--where) of {len(the_plan.jobs)}" if only else ""
        line = (
            f"{len(status.jobs)} jobs{chosen}: {summary}; to run: {status.pending_cost:.3g} "
            f"{the_plan.cost_unit}"
        )
        estimate = status.estimate(workers or cores())
        if estimate is not None:
            line += (
                f", {status.core_hours:.3g} core-hours: about {_human(estimate[0])} on "
                f"{estimate[1]} workers (from the wall time of {status.rate_from})"
            )
        elif status.pending_cost:
            line += " (no stored jobs yet to estimate time from)"
        console.print(line)
    if len(loaded) > 1:
        n = workers or cores()
        line = (
            f"all {len(loaded)} specs [{profile}]: {totals['jobs']} jobs, {totals['pending']} "
            f"not stored: {totals['core_hours']:.3g} core-hours, about "
            f"{_human(totals['core_hours'] * 3600 / n)} on {n} workers"
        )
        if totals["unpriced"]:
            line += f" (and {totals['unpriced']} specs with no stored jobs to price them from)"
        console.print(line, markup=False)
    print_store_warnings(store)  # damaged jobs show as to run: say which files, and why


def _list_profiles(paths: list[Path], store) -> None:
    from hebbx.spec import SpecError, build_plan

    for spec in load_specs_or_fail(paths, "default"):
        counts = []
        for name in spec.profile_names:
            try:  # references need not resolve: only the jobs are counted
                jobs = build_plan(spec, name, store, strict=False).jobs
                counts.append(f"{name} ({len(jobs)} jobs)")
            except SpecError as exc:
                checks.fail(str(exc))
        typer.echo(f"{spec.name} ({spec.path}): {', '.join(counts)}")


_STATUS_TEXT = {
    "stored": "stored",
    "failed": "failed (will retry)",
    "pending": "pending",
    "waiting": "waiting for a reference",
}


def _human(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


# ----------------------------------------------------------------------------- run


@app.command(
    epilog="Example: hebbx run experiments/scalability.toml --profile ci --workers 2"
    "\n\nOn a dask cluster: hebbx run SPEC --backend dask --scheduler "
    "tcp://host:8786"
)
def run(
    specs: Annotated[
        list[Path],
        typer.Argument(
            help="Spec files (or directories of them). "
            "The specs of referenced experiments "
            "(found beside them) run first."
        ),
    ],
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            "-j",
            min=0,
            help="Local worker processes (default: cores; 0: run in "
            "this process). With dask and no --scheduler: the "
            "LocalCluster's size.",
        ),
    ] = None,
    backend: Annotated[str, typer.Option(help="process (local workers) or dask.")] = "process",
    scheduler: Annotated[
        str | None, typer.Option(help="dask scheduler address, e.g. tcp://10.0.0.1:8786.")
    ] = None,
    fail_fast: Annotated[
        bool, typer.Option("--fail-fast", help="Stop at the first failed job.")
    ] = False,
    restart: Annotated[
        bool, typer.Option("--restart", help="Discard the checkpoints of the jobs that run.")
    ] = False,
    threads_per_worker: Annotated[
        int | None,
        typer.Option(min=1, help="numba threads per worker (default: cores // workers)."),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
    timeout: Annotated[
        float | None,
        typer.Option(
            "--timeout",
            help="Stop a job that runs longer than this many seconds and record it "
            "as failed (default: the spec's experiment.timeout_s, or none).",
        ),
    ] = None,
    stale_lock_s: Annotated[
        float,
        typer.Option(
            help="Take over a job lock whose holder (a stopped or frozen runner) has shown no "
            "sign of life for this many seconds."
        ),
    ] = 120.0,
    verify: Annotated[
        bool,
        typer.Option(
            "--verify",
            help="Read every stored table page (checksums) first; damaged files are "
            "moved aside and their jobs rerun.",
        ),
    ] = False,
    ready: Annotated[
        bool,
        typer.Option(
            "--ready",
            help="Run only the jobs whose references resolve now (e.g. the retests of "
            "the evolution runs that have finished); the others wait.",
        ),
    ] = False,
    follow: Annotated[
        bool,
        typer.Option(
            "--follow/--no-follow",
            help="Also run the specs that the given ones reference (found beside them) "
            "first; --no-follow runs only the given specs (e.g. retests with --ready beside "
            "another runner that holds the referenced evolutions).",
        ),
    ] = True,
    compact_every: Annotated[
        int,
        typer.Option(
            min=0,
            help="Compact the stored jobs' per-job files into a few part files whenever "
            "this many are loose, during the run and at its end (0: never; see "
            "`hebbx compact`).",
        ),
    ] = 1000,
    allow_dirty: Annotated[
        bool,
        typer.Option(
            "--allow-dirty",
            help="Let jobs made from uncommitted changes to hebbx/ into a published store "
            "(one with a PUBLISHED file, like results/published); each job's metadata "
            "records it (allow_dirty).",
        ),
    ] = False,
    where: Annotated[
        list[str] | None,
        typer.Option(
            help="Run only the jobs with these labels, AXIS=LABEL[,LABEL...] (e.g. "
            "env=multiwalker, run=0,1,2,3,4); repeat for several axes. The rest stay "
            "planned, unrun."
        ),
    ] = None,
) -> None:
    """Run every job of the specs that is not stored yet, and store the results.

    A rerun skips stored jobs and retries failed and missing ones; an interrupted job
    resumes from its checkpoint. Jobs that fail are recorded with their traceback (see
    `hebbx ls EXPERIMENT --errors`) and make the exit code 1."""
    from hebbx.runner import RunOptions

    _check_run_options(backend, scheduler, timeout, stale_lock_s)
    only = _where_labels(where)
    checks.results_dir(results)
    loaded = load_specs_or_fail(specs, profile, follow=follow)
    options = RunOptions(
        workers=workers,
        backend=backend,
        scheduler=scheduler,  # type: ignore[arg-type]
        fail_fast=fail_fast,
        restart=restart,
        threads_per_worker=threads_per_worker,
        timeout_s=timeout,
        lock_stale_s=stale_lock_s,
        verify=verify,
        compact_every=compact_every,
        only=tuple(only),
        allow_dirty=allow_dirty,
    )
    _run_loaded(loaded, profile, results, options, quiet, ready)


def _check_run_options(
    backend: str, scheduler: str | None, timeout: float | None, stale_lock_s: float
) -> None:
    from hebbx.runner import DASK_MISSING, dask_installed

    if backend not in ("process", "dask"):
        checks.fail(f"--backend: unknown backend {backend!r} (use process or dask)")
    if scheduler and backend != "dask":
        checks.fail("--scheduler: needs --backend dask")
    if backend == "dask" and not dask_installed():
        checks.fail(DASK_MISSING)
    if timeout is not None and not 0 < timeout < float("inf"):
        checks.fail(f"--timeout: must be a positive number of seconds, not {timeout}")
    if not 3 <= stale_lock_s < float("inf"):
        checks.fail(
            f"--stale-lock-s: must be at least 3 s (locks are touched every second), "
            f"not {stale_lock_s}"
        )


def _run_loaded(loaded, profile: str, results: Path, options, quiet: bool, ready) -> None:
    """Run the loaded specs, print each one's summary, and exit as the outcome says."""
    from hebbx.pipeline.experiments import run_specs
    from hebbx.pipeline.progress import make_progress
    from hebbx.runner import PoolUnavailable, PublishRefused, StoreUnwritable
    from hebbx.spec import SpecError
    from hebbx.store import Store
    from hebbx.store.damage import DamagedData

    summaries: list = []
    try:
        with _sigterm_as_interrupt():
            for summary in run_specs(
                loaded,
                profile,
                Store(results),
                options,
                make_progress(quiet),
                ready=ready,
                note=typer.echo,
            ):
                summaries.append(summary)
    except KeyboardInterrupt:  # between jobs (while planning): nothing is half-done
        _report(summaries)
        checks.fail("interrupted; rerun to resume", 130)
    except (SpecError, StoreUnwritable, PoolUnavailable, PublishRefused) as exc:
        _report(summaries)
        checks.fail(str(exc), 2 if isinstance(exc, (SpecError, PublishRefused)) else 1)
    except DamagedData:  # a reference read from a damaged store: its lines, exit code 1
        _report(summaries)
        raise
    _report(summaries)
    if any(s.interrupted for s in summaries):
        raise typer.Exit(130)
    if any(not s.ok for s in summaries) or len(summaries) < len(loaded):
        raise typer.Exit(1)


def _where_labels(where: list[str] | None) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """``--where AXIS=LABEL[,LABEL...]`` options as ``RunOptions.only``."""
    only = []
    for item in where or []:
        axis, eq, labels = item.partition("=")
        if not (eq and axis and labels):
            checks.fail(f"--where: {item!r}: must be AXIS=LABEL[,LABEL...], like env=multiwalker")
        only.append((axis, tuple(label.strip() for label in labels.split(","))))
    return tuple(only)


def _report(summaries: list) -> None:
    for s in summaries:
        for name, error in s.failures:
            typer.echo(f"failed: {s.experiment}[{s.profile}] {name}: {error}", err=True)
        if s.failures:
            typer.echo(
                f"  tracebacks: hebbx ls {s.experiment} --profile {s.profile} --errors", err=True
            )
