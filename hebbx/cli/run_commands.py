"""Experiment commands: plan, run, ls, export, stats, tables.

Exit codes: 0 everything stored; 1 some job failed or is still pending; 2 bad input (a spec
error, printed as ``file: key: problem``, before anything is written); 130 interrupted.
"""

from __future__ import annotations

import json
import signal
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer

from hebbx.cli import checks
from hebbx.cli.app import app

RESULTS_HELP = "The results store (a directory)."
ProfileOpt = Annotated[
    str,
    typer.Option(
        "--profile",
        "-p",
        help="Profile to use: a "
        "[profiles.NAME] table of the spec, or 'default' "
        "for the spec as written.",
    ),
]
ResultsOpt = Annotated[Path, typer.Option("--results", help=RESULTS_HELP)]


def _fail(message: str, code: int = 2) -> NoReturn:
    checks.fail(message, code)


def _check_results_dir(results: Path) -> None:
    checks.results_dir(results)


def _check_out_dir(out: Path | None, option: str = "--out") -> None:
    checks.out_dir(out, option)


def _load_specs(paths: Sequence[Path], profile: str, follow: bool = False) -> list:
    from hebbx.experiments import load_specs
    from hebbx.spec import SpecError

    try:
        return load_specs(paths, profile, follow)
    except SpecError as exc:
        _fail(str(exc))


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
    all_jobs: Annotated[
        bool, typer.Option("--all", help="List every job, not only the first 40.")
    ] = False,
) -> None:
    """Show the jobs of each spec, which are stored already, and what the rest will cost.

    Nothing is written. Cost is in robot-steps for evolve and retest (robots x control
    steps x trials); the time estimate uses the wall time per unit of cost of this
    experiment's jobs stored so far (any profile)."""
    from rich.console import Console
    from rich.table import Table

    from hebbx.experiments import plan_status
    from hebbx.runner import cores
    from hebbx.spec import SpecError
    from hebbx.store import Store

    if workers is not None and workers < 1:
        _fail(f"--workers: must be at least 1, not {workers}")
    _check_results_dir(results)
    store = Store(results)
    console = Console()
    for spec in _load_specs(specs, profile, follow=True):
        try:
            status = plan_status(spec, profile, store)
        except SpecError as exc:
            _fail(str(exc))
        the_plan = status.plan
        table = Table(title=f"{spec.name} [{profile}] ({spec.path})")
        for col in ("#", "job id", *[a.name for a in the_plan.axes], "status", "cost"):
            table.add_column(col, no_wrap=col == "job id")
        for js in status.jobs if all_jobs else status.jobs[:40]:
            table.add_row(
                str(js.job.index),
                js.job.id or "?",
                *[lab for _, lab in js.job.point],
                _STATUS_TEXT[js.status],
                f"{js.cost:.3g}",
            )
        console.print(table)
        if len(the_plan.jobs) > len(table.rows):
            console.print(f"... {len(the_plan.jobs) - len(table.rows)} more jobs (--all)")
        for message in status.waiting:
            console.print(f"waiting: {message}")
        summary = ", ".join(f"{n} {k}" for k, n in status.counts.items() if n)
        line = (
            f"{len(the_plan.jobs)} jobs: {summary}; to run: {status.pending_cost:.3g} "
            f"{the_plan.cost_unit}"
        )
        estimate = status.estimate(workers or cores())
        if estimate is not None:
            line += (
                f", about {_human(estimate[0])} on {estimate[1]} workers (from the wall "
                "time of stored jobs)"
            )
        elif status.pending_cost:
            line += " (no stored jobs yet to estimate time from)"
        console.print(line)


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
    compact_every: Annotated[
        int,
        typer.Option(
            min=0,
            help="Compact the stored jobs' per-job files into a few part files whenever "
            "this many are loose, during the run and at its end (0: never; see "
            "`hebbx compact`).",
        ),
    ] = 1000,
) -> None:
    """Run every job of the specs that is not stored yet, and store the results.

    A rerun skips stored jobs and retries failed and missing ones; an interrupted job
    resumes from its checkpoint. Jobs that fail are recorded with their traceback (see
    `hebbx ls EXPERIMENT --errors`) and make the exit code 1."""
    from hebbx.experiments import run_specs
    from hebbx.progress import make_progress
    from hebbx.runner import PoolUnavailable, RunOptions, StoreUnwritable
    from hebbx.spec import SpecError
    from hebbx.store import Store

    if backend not in ("process", "dask"):
        _fail(f"--backend: unknown backend {backend!r} (use process or dask)")
    if scheduler and backend != "dask":
        _fail("--scheduler: needs --backend dask")
    if timeout is not None and not 0 < timeout < float("inf"):
        _fail(f"--timeout: must be a positive number of seconds, not {timeout}")
    if not 3 <= stale_lock_s < float("inf"):
        _fail(
            f"--stale-lock-s: must be at least 3 s (locks are touched every second), "
            f"not {stale_lock_s}"
        )
    _check_results_dir(results)
    loaded = _load_specs(specs, profile, follow=True)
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
    )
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
        _fail("interrupted; rerun to resume", 130)
    except (SpecError, StoreUnwritable, PoolUnavailable) as exc:
        _report(summaries)
        _fail(str(exc), 2 if isinstance(exc, SpecError) else 1)
    _report(summaries)
    if any(s.interrupted for s in summaries):
        raise typer.Exit(130)
    if any(not s.ok for s in summaries) or len(summaries) < len(loaded):
        raise typer.Exit(1)


def _report(summaries: list) -> None:
    for s in summaries:
        for name, error in s.failures:
            typer.echo(f"failed: {s.experiment}[{s.profile}] {name}: {error}", err=True)
        if s.failures:
            typer.echo(
                f"  tracebacks: hebbx ls {s.experiment} --profile {s.profile} --errors", err=True
            )


# ----------------------------------------------------------------------------- ls


@app.command(name="ls", epilog="Example: hebbx ls   |   hebbx ls evolution --profile ci --errors")
def ls(
    experiment: Annotated[str | None, typer.Argument(help="Show this experiment's jobs.")] = None,
    profile: Annotated[
        str | None, typer.Option("--profile", "-p", help="Only this profile.")
    ] = None,
    results: ResultsOpt = Path("results"),
    errors: Annotated[
        bool, typer.Option("--errors", help="Print the tracebacks of failed jobs.")
    ] = False,
) -> None:
    """List experiments (jobs stored, failed, running, pending) or one experiment's jobs."""
    from rich.console import Console
    from rich.table import Table

    from hebbx.store import Store

    _check_results_dir(results)
    store = Store(results)
    console = Console()
    pairs = [
        (e, p)
        for e, p in store.experiments()
        if (experiment is None or e == experiment) and (profile is None or p == profile)
    ]
    if experiment is not None and not pairs:
        _fail(
            f"{results}: {experiment}: no such experiment"
            + (f" in profile {profile!r}" if profile else "")
        )
    if experiment is None:
        table = Table(title=f"experiments in {results}")
        for col in (
            "experiment",
            "profile",
            "kind",
            "jobs",
            "stored",
            "failed",
            "running",
            "pending",
            "unplanned",
        ):
            table.add_column(col)
        for exp, prof in pairs:
            counts = _counts(store, exp, prof)
            table.add_row(
                exp,
                prof,
                counts["kind"],
                *(
                    str(counts[k])
                    for k in ("jobs", "stored", "failed", "running", "pending", "unplanned")
                ),
            )
        console.print(table)
        console.print(
            "unplanned: stored jobs of an earlier version of the spec, left out of "
            "stats and exports"
        )
    for exp, prof in pairs if experiment is not None else []:
        manifest = store.read_plan(exp, prof, configs=False) or {"jobs": [], "axes": []}
        records = store.records(exp, prof)
        done = store.completed(exp, prof)
        running = store.running(exp, prof)
        status_of, attempt, wall = (records.column(c) for c in ("status", "attempt", "wall_s"))
        table = Table(title=f"{exp} [{prof}]")
        for col in (
            "#",
            "job id",
            *[a["name"] for a in manifest["axes"]],
            "status",
            "attempt",
            "wall s",
        ):
            table.add_column(col, no_wrap=col == "job id")
        for job in manifest["jobs"]:
            known = job["id"] in records
            status = (
                "running"
                if job["id"] in running
                else "stored"
                if job["id"] in done
                else status_of[job["id"]]
                if known
                else "pending"
            )
            table.add_row(
                str(job["index"]),
                job["id"],
                *job["point"].values(),
                status,
                str(attempt[job["id"]]) if known else "",
                f"{wall[job['id']]:.1f}" if known and wall[job["id"]] else "",
            )
        console.print(table)
        if errors:
            for job in manifest["jobs"]:
                if status_of.get(job["id"]) == "failed":
                    rec = records[job["id"]]
                    typer.echo(f"--- {exp}[{prof}] {job['id']} {job['point']}")
                    typer.echo(rec["error"] or "")
    _warn(store)


def _counts(store, exp: str, prof: str) -> dict[str, Any]:
    kind, ids = store.plan_ids(exp, prof) or ("?", [])
    records = store.records(exp, prof)
    done = store.completed(exp, prof)
    running = store.running(exp, prof)
    stored = sum(i in done for i in ids)
    failed = sum(i in records and i not in done and i not in running for i in ids)
    run_now = sum(i in running for i in ids)
    return {
        "kind": kind or "?",
        "jobs": len(ids),
        "stored": stored,
        "failed": failed,
        "running": run_now,
        "pending": len(ids) - stored - failed - run_now,
        "unplanned": len(set(done) - set(ids)),
    }


def _warn(store) -> None:
    for problem in dict.fromkeys(store.problems):
        typer.echo(f"warning: {problem}", err=True)


# ----------------------------------------------------------------------------- compact


@app.command(epilog="Example: hebbx compact   |   hebbx compact evolution --profile ci")
def compact(
    experiment: Annotated[str | None, typer.Argument(help="Only this experiment.")] = None,
    profile: Annotated[
        str | None, typer.Option("--profile", "-p", help="Only this profile.")
    ] = None,
    results: ResultsOpt = Path("results"),
) -> None:
    """Move stored jobs' per-job files into a few part files per table.

    Listing, planning and reading a store of many thousand jobs then opens a few files
    instead of two per job. Safe at any time, also beside a running `hebbx run` (which
    compacts on its own every --compact-every jobs): a crash leaves every job readable
    exactly once. See docs/store.md."""
    from hebbx.store import Store

    _check_results_dir(results)
    store = Store(results)
    pairs = [
        (e, p)
        for e, p in store.experiments()
        if (experiment is None or e == experiment) and (profile is None or p == profile)
    ]
    if experiment is not None and not pairs:
        _fail(
            f"{results}: {experiment}: no such experiment"
            + (f" in profile {profile!r}" if profile else "")
        )
    for exp, prof in pairs:
        try:
            result = store.compact(exp, prof)
        except OSError as exc:
            _warn(store)
            _fail(f"{exp}[{prof}]: cannot compact ({exc}); the store is as it was", 1)
        if result is None:
            typer.echo(f"{exp}[{prof}]: another process is compacting it; skipped")
        elif result.jobs:
            typer.echo(f"{exp}[{prof}]: {result.jobs} jobs moved into {', '.join(result.parts)}")
        else:
            typer.echo(f"{exp}[{prof}]: nothing to compact")
    _warn(store)


# ----------------------------------------------------------------------------- export


@app.command(epilog="Example: hebbx export scalability --profile ci --format csv --out exports/")
def export(
    experiment: Annotated[str, typer.Argument(help="Experiment name.")],
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    format: Annotated[str, typer.Option("--format", "-f", help="csv or parquet.")] = "csv",
    table: Annotated[
        list[str] | None,
        typer.Option("--table", "-t", help="Only these tables (repeat; default: all + metadata)."),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(help="Output directory (default: RESULTS/exports/EXPERIMENT/PROFILE)."),
    ] = None,
) -> None:
    """Write an experiment's stored tables as one file per table (only committed jobs).

    List columns (genomes) become JSON text in CSV."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    from hebbx.store import Store, write_parquet_atomic

    if format not in ("csv", "parquet"):
        _fail(f"--format: unknown format {format!r} (use csv or parquet)")
    _check_results_dir(results)
    _check_out_dir(out)
    store = Store(results)
    if store.read_plan(experiment, profile) is None:
        _fail(f"{results}: {experiment}: no such experiment in profile {profile!r}")
    have = [*store.table_names(experiment, profile), "metadata"]
    for name in table or []:
        if name not in have:  # also keeps names like ../../x from leaving the store
            _fail(
                f"--table: {experiment}[{profile}] has no table {name!r} (have: {', '.join(have)})"
            )
    names = table or have
    target = out or results / "exports" / experiment / profile
    target.mkdir(parents=True, exist_ok=True)
    for name in names:
        data = store.read_table(experiment, profile, name)
        if data is None:
            typer.echo(f"{name}: no rows; skipped", err=True)
            continue
        path = target / f"{name}.{format}"
        if format == "parquet":
            write_parquet_atomic(path, data)
        else:
            for i, field in enumerate(data.schema):
                if (
                    pa.types.is_list(field.type)
                    or pa.types.is_large_list(field.type)
                    or pa.types.is_struct(field.type)
                ):
                    text = pa.array(
                        [None if v is None else json.dumps(v) for v in data.column(i).to_pylist()],
                        pa.string(),
                    )
                    data = data.set_column(i, field.name, text)
            pacsv.write_csv(data, path)
        typer.echo(f"{path}: {data.num_rows} rows")
    _warn(store)


# ----------------------------------------------------------------------------- stats / tables


def _analyses(targets: Sequence[str], profile: str, store, only: str | None = None):
    from hebbx.experiment_tables import UnknownExperiment, analyses_of
    from hebbx.spec import SpecError

    try:
        return analyses_of(targets, profile, store, only)
    except (SpecError, UnknownExperiment) as exc:
        _fail(str(exc))


@app.command(
    epilog="Example: hebbx stats experiments/scalability.toml --profile ci   |   "
    "hebbx stats scalability -p ci --details"
)
def stats(
    target: Annotated[str, typer.Argument(help="A spec file, or the name of a stored experiment.")],
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    analysis: Annotated[str | None, typer.Option(help="Only the analysis with this name.")] = None,
    details: Annotated[
        bool,
        typer.Option(
            "--details",
            help="Also every cell's n, mean, std "
            "and CI, and every test: Student "
            "and Welch, corrected p, Hedges "
            "g.",
        ),
    ] = False,
) -> None:
    """Print an experiment's analysis tables in the terminal.

    Per method and condition: mean ± std, Student and Welch t-tests corrected over the
    family the spec declares, the best in bold with its significance marker."""
    from rich.console import Console

    from hebbx.experiment_tables import AnalysisError, table_of
    from hebbx.store import Store

    _check_results_dir(results)
    store = Store(results)
    console = Console()
    for manifest, spec_analysis in _analyses([target], profile, store, analysis):
        try:
            table = table_of(store, manifest, spec_analysis)
        except AnalysisError as exc:
            _fail(str(exc))
        console.print(table.to_rich())
        if details:
            for section in table.details_rich():
                console.print(section)
        for note in table.notes:
            console.print(f"note: {note}", markup=False)
    _warn(store)


@app.command(
    epilog="Example: hebbx tables --profile ci   (every stored experiment)   |   "
    "hebbx tables experiments/scalability.toml -p ci"
)
def tables(
    targets: Annotated[
        list[str] | None,
        typer.Argument(help="Spec files or experiment names (default: all stored)."),
    ] = None,
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    out: Annotated[
        Path | None, typer.Option(help="Output directory (default: RESULTS/tables/PROFILE).")
    ] = None,
) -> None:
    """Write the analysis tables as Markdown and LaTeX files.

    One <name>.md and <name>.tex per [[analysis]], laid out like the paper's tables, and
    <name>.details.md / .tex with every cell's CI and every test (CIs of the mean difference
    and of Hedges' g). A table that cannot be computed has its old files removed."""
    from hebbx.experiment_tables import AnalysisError, remove_stale, table_of
    from hebbx.store import Store

    _check_results_dir(results)
    _check_out_dir(out)
    store = Store(results)
    target_dir = out or results / "tables" / profile
    failed = False
    for manifest, spec_analysis in _analyses(targets or [], profile, store):
        try:
            table = table_of(store, manifest, spec_analysis)
        except AnalysisError as exc:
            typer.echo(str(exc), err=True)
            for stale in remove_stale(target_dir, spec_analysis["name"]):
                typer.echo(f"removed stale {stale}", err=True)
            failed = True
            continue
        typer.echo("\n".join(map(str, table.write(target_dir))))
        for note in table.notes:
            typer.echo(f"note: {note}", err=True)
    _warn(store)
    if failed:
        raise typer.Exit(1)
