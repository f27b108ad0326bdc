"""Store commands: ls, compact, check, export."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Annotated, Any

import typer

from hebbx.cli import checks, options
from hebbx.cli.app import app
from hebbx.cli.options import (
    LISTED_JOBS,
    AllJobsOpt,
    ProfileOpt,
    ResultsOpt,
    SkipDamagedOpt,
    print_store_warnings,
)


def _stored_pairs(store, results: Path, experiment: str | None, profile: str | None) -> list:
    """The stored (experiment, profile) pairs the arguments select; a named experiment that
    is not stored is an error."""
    pairs = [
        (e, p)
        for e, p in store.experiments()
        if (experiment is None or e == experiment) and (profile is None or p == profile)
    ]
    if experiment is not None and not pairs:
        checks.fail(
            f"{results}: {experiment}: no such experiment"
            + (f" in profile {profile!r}" if profile else "")
        )
    return pairs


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
    all_jobs: AllJobsOpt = False,
) -> None:
    """List experiments (jobs stored, failed, running, pending) or one experiment's jobs."""
    from hebbx.store import Store

    checks.results_dir(results)
    store = Store(results, skip_damaged=True)  # a status: damaged jobs show, warned of
    console = options.console()
    pairs = _stored_pairs(store, results, experiment, profile)
    if experiment is None:
        _print_experiments(console, store, results, pairs)
    for exp, prof in pairs if experiment is not None else []:
        _print_jobs(console, store, exp, prof, all_jobs, errors)
    print_store_warnings(store)


def _print_experiments(console, store, results: Path, pairs) -> None:
    """One row per stored experiment and profile: its job counts."""
    from rich.table import Table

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
        "unplanned: stored jobs of an earlier version of the spec, left out of stats and exports"
    )
    adhoc = results / "adhoc"
    runs = sorted(p.name for p in (adhoc / "evolve").glob("*") if p.is_dir())
    if runs:  # `hebbx evolve` keeps its runs in a store of their own
        console.print(
            f"hebbx evolve runs ({len(runs)}) in {adhoc}: {', '.join(runs)} "
            f"(hebbx ls --results {adhoc})"
        )


def _print_jobs(console, store, exp: str, prof: str, all_jobs: bool, errors: bool) -> None:
    """One experiment's jobs with their status (the first LISTED_JOBS unless all_jobs),
    and the tracebacks of the failed ones (errors)."""
    from rich.table import Table

    from hebbx.store import PlanJobs

    manifest = store.read_plan(exp, prof, configs=False) or {"jobs": [], "axes": []}
    records = store.records(exp, prof, ["status", "attempt", "wall_s", "error"])
    done = store.completed(exp, prof, columns=())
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

    def status(job_id: str) -> str:
        if job_id in running:
            return "running"
        if job_id in done:
            return "stored"
        return status_of.get(job_id, "pending")

    jobs = manifest["jobs"]
    for job in jobs if all_jobs else jobs[:LISTED_JOBS]:
        known = job["id"] in records
        table.add_row(
            str(job["index"]),
            job["id"],
            *job["point"].values(),
            status(job["id"]),
            str(attempt[job["id"]]) if known else "",
            f"{wall[job['id']]:.1f}" if known and wall[job["id"]] else "",
        )
    console.print(table)
    if len(jobs) > len(table.rows):
        ids = jobs.ids if isinstance(jobs, PlanJobs) else [j["id"] for j in jobs]
        counts = Counter(status(i) for i in ids)
        console.print(
            f"... {len(jobs) - len(table.rows)} more jobs (--all); {len(jobs)} jobs: "
            + ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
        )
    if errors:
        for job in manifest["jobs"]:
            if status_of.get(job["id"]) == "failed":
                rec = records[job["id"]]
                typer.echo(f"--- {exp}[{prof}] {job['id']} {job['point']}")
                typer.echo(rec["error"] or "")


def _counts(store, exp: str, prof: str) -> dict[str, Any]:
    kind, ids = store.plan_ids(exp, prof) or ("?", [])
    records = store.records(exp, prof, ["status"])
    done = store.completed(exp, prof, columns=())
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


# ----------------------------------------------------------------------------- compact


@app.command(epilog="Example: hebbx compact   |   hebbx compact evolution --profile ci")
def compact(
    experiment: Annotated[str | None, typer.Argument(help="Only this experiment.")] = None,
    profile: Annotated[
        str | None, typer.Option("--profile", "-p", help="Only this profile.")
    ] = None,
    results: ResultsOpt = Path("results"),
    slim: Annotated[
        bool,
        typer.Option(
            "--slim",
            help="Also keep each evolution's genome only in its best generation (for "
            "publishing a store: about 100x smaller; what references, retests, tables and "
            "figures read is unchanged).",
        ),
    ] = False,
) -> None:
    """Move stored jobs' per-job files into a few part files per table.

    Listing, planning and reading a store of many thousand jobs then opens a few files
    instead of two per job. Safe at any time, also beside a running `hebbx run` (which
    compacts on its own every --compact-every jobs): a crash leaves every job readable
    exactly once. See docs/store.md."""
    from hebbx.store import Store

    checks.results_dir(results)
    store = Store(results)
    pairs = _stored_pairs(store, results, experiment, profile)
    for exp, prof in pairs:
        try:
            result = store.compact(exp, prof)
        except OSError as exc:
            print_store_warnings(store)
            checks.fail(f"{exp}[{prof}]: cannot compact ({exc}); the store is as it was", 1)
        if result is None:
            typer.echo(f"{exp}[{prof}]: another process is compacting it; skipped")
        elif result.jobs:
            typer.echo(f"{exp}[{prof}]: {result.jobs} jobs moved into {', '.join(result.parts)}")
        else:
            typer.echo(f"{exp}[{prof}]: nothing to compact")
        if slim and result is not None:
            _slim(store, exp, prof)
    print_store_warnings(store)


def _slim(store, exp: str, prof: str) -> None:
    from hebbx.pipeline.slim import slim_genomes

    try:
        slimmed = slim_genomes(store, exp, prof)
    except OSError as exc:
        print_store_warnings(store)
        checks.fail(f"{exp}[{prof}]: cannot slim ({exc}); the store is as it was", 1)
    if slimmed is None:
        typer.echo(f"{exp}[{prof}]: another process is compacting it; not slimmed")
    elif slimmed:
        typer.echo(
            f"{exp}[{prof}]: genomes kept only in each job's best row in {', '.join(slimmed)}"
        )


# ----------------------------------------------------------------------------- check


@app.command(epilog="Example: hebbx check   |   hebbx check evolution --profile ci")
def check(
    experiment: Annotated[str | None, typer.Argument(help="Only this experiment.")] = None,
    profile: Annotated[
        str | None, typer.Option("--profile", "-p", help="Only this profile.")
    ] = None,
    results: ResultsOpt = Path("results"),
) -> None:
    """Verify a whole store, changing nothing (like `git fsck` or a ZFS scrub).

    Reads every stored parquet file to its last page (page checksums) and checks every
    commit: each metadata row, each table it names, present and with the rows it says.
    Lists each damaged file with its jobs and the command that repairs it (`hebbx run SPEC
    --verify`). Exit code 1 when anything is damaged."""
    from hebbx.store import Store
    from hebbx.store.check import check_store

    checks.results_dir(results)
    found = check_store(Store(results), experiment, profile, echo=typer.echo)
    if experiment is not None and not found.folders:
        checks.fail(
            f"{results}: {experiment}: no such experiment"
            + (f" in profile {profile!r}" if profile else "")
        )
    typer.echo(found.total())
    if found.damaged:
        raise typer.Exit(1)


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
    skip_damaged: SkipDamagedOpt = False,
) -> None:
    """Write an experiment's stored tables as one file per table (only committed jobs).

    List columns (genomes) become JSON text in CSV. A damaged stored file stops the export
    before any file is written (exit code 1, the repair named), unless --skip-damaged."""
    from hebbx.core.atomic import staged_dir
    from hebbx.store import Store
    from hebbx.store.damage import left_out_note

    if format not in ("csv", "parquet"):
        checks.fail(f"--format: unknown format {format!r} (use csv or parquet)")
    checks.results_dir(results)
    checks.out_dir(out)
    store = Store(results, skip_damaged=skip_damaged)
    if store.plan_ids(experiment, profile) is None:  # from plan-digest.json: no configs parsed
        checks.fail(f"{results}: {experiment}: no such experiment in profile {profile!r}")
    have = [*store.table_names(experiment, profile), "metadata"]
    for name in table or []:
        if name not in have:  # also keeps names like ../../x from leaving the store
            checks.fail(
                f"--table: {experiment}[{profile}] has no table {name!r} (have: {', '.join(have)})"
            )
    names = table or have
    target = out or results / "exports" / experiment / profile
    written, notes = [], []
    with staged_dir(target) as stage:  # every file, or (refused) none
        for name in names:
            start = len(store.damaged)
            rows = store.export_table(experiment, profile, name, stage / f"{name}.{format}", format)
            note = left_out_note(store.damaged[start:], store.root)
            if note is not None:
                notes.append(f"note: {name}.{format}: {note}")
            if rows is None:
                typer.echo(f"{name}: no rows; skipped", err=True)
                continue
            written.append(f"{target / f'{name}.{format}'}: {rows} rows")
    target.mkdir(parents=True, exist_ok=True)
    for line in written:
        typer.echo(line)
    for line in notes:
        typer.echo(line, err=True)
    print_store_warnings(store)
