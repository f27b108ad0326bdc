"""Experiment commands: plan, run, ls, export, stats, tables.

Exit codes: 0 everything stored; 1 some job failed or is still pending; 2 bad input (a spec
error, printed as ``file: key: problem``, before anything is written); 130 interrupted.
"""

from __future__ import annotations

import json
import re
import signal
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer

from hebbx.cli import app

RESULTS_HELP = "The results store (a directory)."
ProfileOpt = Annotated[str, typer.Option("--profile", "-p", help="Profile to use: a "
                                         "[profiles.NAME] table of the spec, or 'default' "
                                         "for the spec as written.")]
ResultsOpt = Annotated[Path, typer.Option("--results", help=RESULTS_HELP)]


def _fail(message: str, code: int = 2) -> None:
    typer.echo(message, err=True)
    raise typer.Exit(code)


def _check_results_dir(results: Path) -> None:
    if results.exists() and not results.is_dir():
        _fail(f"--results: {results} is not a directory")


def _check_out_dir(out: Path | None, option: str = "--out") -> None:
    if out is not None and out.exists() and not out.is_dir():
        _fail(f"{option}: {out} exists and is not a directory")


def _spec_files(paths: Sequence[Path]) -> list[Path]:
    files: list[Path] = []
    for path in paths:
        if path.is_dir():
            found = sorted(path.glob("*.toml"))
            if not found:
                _fail(f"{path}: file: no *.toml specs in this directory")
            files.extend(found)
        else:
            files.append(path)
    return files


def _load_specs(paths: Sequence[Path], profile: str, follow: bool = False) -> list:
    """Load and check every spec; with ``follow``, add the specs their references name
    (found beside the referencing spec) and order them so that referenced ones come first."""
    from hebbx.spec import SpecError, load_spec, references

    def checked(path: Path):
        spec = load_spec(path)
        if profile not in spec.profile_names:
            raise spec.error("profile", f"unknown profile {profile!r} (have: "
                                        f"{', '.join(spec.profile_names)})")
        return spec

    try:
        specs = [checked(path) for path in _spec_files(paths)]
        seen: dict[str, Path] = {}
        for spec in specs:
            if spec.name in seen:
                raise spec.error("experiment.name", f"{spec.name!r} is also the name of "
                                                    f"{seen[spec.name]}")
            seen[spec.name] = spec.path
        deps = {s.name: references(s, profile) for s in specs}
        todo = list(specs)
        while follow and todo:
            spec = todo.pop()
            for name in sorted(deps[spec.name] - seen.keys()):
                found = _find_spec(spec.path.parent, name)
                if found is None:
                    continue  # resolved from the store, or reported when the plan is built
                extra = checked(found)
                seen[name] = extra.path
                deps[name] = references(extra, profile)
                specs.append(extra)
                todo.append(extra)
        return _ordered(specs, deps)
    except SpecError as exc:
        _fail(str(exc))
    raise AssertionError("unreachable")


def _find_spec(directory: Path, experiment: str) -> Path | None:
    """The spec in ``directory`` naming ``experiment`` (<experiment>.toml if it does)."""
    import tomllib

    from hebbx.spec import SpecError

    found = []
    for path in sorted(directory.glob("*.toml")):
        try:
            name = tomllib.loads(path.read_text()).get("experiment", {}).get("name")
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, AttributeError):
            continue
        if name == experiment:
            found.append(path)
    preferred = [p for p in found if p.stem == experiment]
    if len(found) > 1 and not preferred:
        raise SpecError(found[1], "experiment.name", f"{experiment!r} is also the name of "
                                                     f"{found[0]}")
    return (preferred or found or [None])[0]


def _ordered(specs: list, deps: dict[str, set[str]]) -> list:
    """Specs that others reference first; otherwise in the order given."""
    from hebbx.spec import SpecError

    names = {s.name for s in specs}
    pending, out, done = list(specs), [], set()
    while pending:
        ready = [s for s in pending if deps[s.name] & names <= done]
        if not ready:
            raise SpecError(pending[0].path, "matrix", "references form a cycle between "
                            + ", ".join(s.name for s in pending))
        out.append(ready[0])
        done.add(ready[0].name)
        pending.remove(ready[0])
    return out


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
    workers: Annotated[int | None, typer.Option(help="Workers assumed for the time "
                                                     "estimate (default: cores).")] = None,
    all_jobs: Annotated[bool, typer.Option("--all", help="List every job, not only the "
                                                         "first 40.")] = False,
) -> None:
    """Show the jobs of each spec, which are stored already, and what the rest will cost.

    Nothing is written. Cost is in robot-steps for evolve and retest (robots x control
    steps x trials); the time estimate uses the wall time per unit of cost of this
    experiment's jobs stored so far (any profile)."""
    from rich.console import Console
    from rich.table import Table

    from hebbx.runner import cores
    from hebbx.spec import SpecError, build_plan
    from hebbx.store import Store

    if workers is not None and workers < 1:
        _fail(f"--workers: must be at least 1, not {workers}")
    _check_results_dir(results)
    store = Store(results)
    console = Console()
    n_workers = workers or cores()
    for spec in _load_specs(specs, profile, follow=True):
        try:
            the_plan = build_plan(spec, profile, store, strict=False)
        except SpecError as exc:
            _fail(str(exc))
        records = store.records(spec.name, profile)
        done = store.completed(spec.name, profile)
        rate = _seconds_per_cost(store, spec.name)
        table = Table(title=f"{spec.name} [{profile}] ({spec.path})")
        for col in ("#", "job id", *[a.name for a in the_plan.axes], "status", "cost"):
            table.add_column(col, no_wrap=col == "job id")
        unresolved: dict[str, None] = {}
        pending_cost, counts = 0.0, {"stored": 0, "failed": 0, "pending": 0, "waiting": 0}
        for job in the_plan.jobs:
            if not job.id:
                status = "waiting for a reference"
                unresolved.setdefault(job.sources["unresolved"])
                counts["waiting"] += 1
            elif job.id in done:
                status = "stored"
                counts["stored"] += 1
            elif job.id in records:
                status = "failed (will retry)"
                counts["failed"] += 1
            else:
                status = "pending"
                counts["pending"] += 1
            cost = the_plan.cost(job)
            if status != "stored":
                pending_cost += cost
            if all_jobs or len(table.rows) < 40:
                table.add_row(str(job.index), job.id or "?", *[lab for _, lab in job.point],
                              status, f"{cost:.3g}")
        console.print(table)
        if len(the_plan.jobs) > len(table.rows):
            console.print(f"... {len(the_plan.jobs) - len(table.rows)} more jobs (--all)")
        for message in unresolved:
            console.print(f"waiting: {message}")
        summary = ", ".join(f"{n} {k}" for k, n in counts.items() if n)
        line = (f"{len(the_plan.jobs)} jobs: {summary}; to run: {pending_cost:.3g} "
                f"{the_plan.cost_unit}")
        if rate is not None and pending_cost:
            parallel = min(n_workers, max(1, len(the_plan.jobs) - counts["stored"]))
            line += (f", about {_human(rate * pending_cost / parallel)} on {parallel} "
                     "workers (from the wall time of stored jobs)")
        elif pending_cost:
            line += " (no stored jobs yet to estimate time from)"
        console.print(line)


def _human(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


RATE_SAMPLE = 2000  # stored jobs per profile the time estimate looks at, at most


def _seconds_per_cost(store, experiment: str) -> float | None:
    """Wall seconds per unit of cost over this experiment's stored jobs (any profile; of a
    large store, RATE_SAMPLE of them evenly spread in job id order)."""
    wall = cost = 0.0
    for exp, prof in store.experiments():
        if exp != experiment:
            continue
        done = store.completed(exp, prof, verify=False).table
        if done.num_rows > RATE_SAMPLE:
            step = done.num_rows / RATE_SAMPLE
            done = done.take([int(i * step) for i in range(RATE_SAMPLE)])
        for rec in done.select(["kind", "config", "wall_s"]).to_pylist():
            job_cost = _config_cost(rec)
            if job_cost and rec["wall_s"]:
                wall += rec["wall_s"]
                cost += job_cost
    return wall / cost if cost else None


def _config_cost(record: dict) -> float | None:
    from hebbx.spec import schema_for

    fn = schema_for(record["kind"]).cost
    try:
        return fn(json.loads(record["config"])) if fn else 1.0
    except Exception:  # an old record in another format: leave it out of the estimate
        return None


# ----------------------------------------------------------------------------- run


@app.command(epilog="Example: hebbx run experiments/scalability.toml --profile ci --workers 2"
                    "\n\nOn a dask cluster: hebbx run SPEC --backend dask --scheduler "
                    "tcp://host:8786")
def run(
    specs: Annotated[list[Path], typer.Argument(help="Spec files (or directories of them). "
                                                     "The specs of referenced experiments "
                                                     "(found beside them) run first.")],
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    workers: Annotated[int | None, typer.Option(
        "--workers", "-j", min=0, help="Local worker processes (default: cores; 0: run in "
                                       "this process). With dask and no --scheduler: the "
                                       "LocalCluster's size.")] = None,
    backend: Annotated[str, typer.Option(help="process (local workers) or dask.")] = "process",
    scheduler: Annotated[str | None, typer.Option(help="dask scheduler address, e.g. "
                                                       "tcp://10.0.0.1:8786.")] = None,
    fail_fast: Annotated[bool, typer.Option("--fail-fast", help="Stop at the first failed "
                                                               "job.")] = False,
    restart: Annotated[bool, typer.Option("--restart", help="Discard the checkpoints of the "
                                                           "jobs that run.")] = False,
    threads_per_worker: Annotated[int | None, typer.Option(
        min=1, help="numba threads per worker (default: cores // workers).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
    timeout: Annotated[float | None, typer.Option(
        "--timeout", help="Stop a job that runs longer than this many seconds and record it "
                          "as failed (default: the spec's experiment.timeout_s, or none).")
    ] = None,
    stale_lock_s: Annotated[float, typer.Option(
        help="Take over a job lock whose holder (a stopped or frozen runner) has shown no "
             "sign of life for this many seconds.")] = 120.0,
    verify: Annotated[bool, typer.Option(
        "--verify", help="Read every stored table page (checksums) first; damaged files are "
                         "moved aside and their jobs rerun.")] = False,
    ready: Annotated[bool, typer.Option(
        "--ready", help="Run only the jobs whose references resolve now (e.g. the retests of "
                        "the evolution runs that have finished); the others wait.")] = False,
    compact_every: Annotated[int, typer.Option(
        min=0, help="Compact the stored jobs' per-job files into a few part files whenever "
                    "this many are loose, during the run and at its end (0: never; see "
                    "`hebbx compact`).")] = 1000,
) -> None:
    """Run every job of the specs that is not stored yet, and store the results.

    A rerun skips stored jobs and retries failed and missing ones; an interrupted job
    resumes from its checkpoint. Jobs that fail are recorded with their traceback (see
    `hebbx ls EXPERIMENT --errors`) and make the exit code 1."""
    from hebbx.progress import make_progress
    from hebbx.runner import (
        PoolUnavailable,
        RunOptions,
        StoreUnwritable,
        TaskUnavailable,
        run_plan,
    )
    from hebbx.spec import SpecError, build_plan
    from hebbx.store import Store

    if backend not in ("process", "dask"):
        _fail(f"--backend: unknown backend {backend!r} (use process or dask)")
    if scheduler and backend != "dask":
        _fail("--scheduler: needs --backend dask")
    if timeout is not None and not 0 < timeout < float("inf"):
        _fail(f"--timeout: must be a positive number of seconds, not {timeout}")
    if not 3 <= stale_lock_s < float("inf"):
        _fail(f"--stale-lock-s: must be at least 3 s (locks are touched every second), "
              f"not {stale_lock_s}")
    _check_results_dir(results)
    loaded = _load_specs(specs, profile, follow=True)
    store = Store(results)
    options = RunOptions(workers=workers, backend=backend, scheduler=scheduler,  # type: ignore[arg-type]
                         fail_fast=fail_fast, restart=restart,
                         threads_per_worker=threads_per_worker, timeout_s=timeout,
                         lock_stale_s=stale_lock_s, verify=verify,
                         compact_every=compact_every)
    summaries = []
    try:
        with _sigterm_as_interrupt():
            for spec in loaded:
                try:
                    the_plan = build_plan(spec, profile, store, strict=not ready)
                except SpecError as exc:
                    _report(summaries)
                    _fail(str(exc))
                if ready:
                    the_plan, waiting = the_plan.resolved_only()
                    if waiting:
                        typer.echo(f"{spec.name}[{profile}]: {waiting} jobs wait for "
                                   "references that are not finished yet (--ready)")
                try:
                    summary = run_plan(the_plan, store, options, make_progress(quiet))
                except TaskUnavailable as exc:
                    _report(summaries)
                    _fail(f"{spec.path}: experiment.kind: {exc}")
                except (StoreUnwritable, PoolUnavailable) as exc:
                    _report(summaries)
                    _fail(str(exc), 1)
                summaries.append(summary)
                if summary.interrupted or (fail_fast and summary.failed):
                    break
    except KeyboardInterrupt:  # between jobs (while planning): nothing is half-done
        _report(summaries)
        _fail("interrupted; rerun to resume", 130)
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
            typer.echo(f"  tracebacks: hebbx ls {s.experiment} --profile {s.profile} --errors",
                       err=True)


# ----------------------------------------------------------------------------- ls


@app.command(name="ls", epilog="Example: hebbx ls   |   hebbx ls evolution --profile ci "
                               "--errors")
def ls(
    experiment: Annotated[str | None, typer.Argument(help="Show this experiment's jobs.")] = None,
    profile: Annotated[str | None, typer.Option("--profile", "-p", help="Only this profile.")
                       ] = None,
    results: ResultsOpt = Path("results"),
    errors: Annotated[bool, typer.Option("--errors", help="Print the tracebacks of failed "
                                                         "jobs.")] = False,
) -> None:
    """List experiments (jobs stored, failed, running, pending) or one experiment's jobs."""
    from rich.console import Console
    from rich.table import Table

    from hebbx.store import Store

    _check_results_dir(results)
    store = Store(results)
    console = Console()
    pairs = [(e, p) for e, p in store.experiments()
             if (experiment is None or e == experiment) and (profile is None or p == profile)]
    if experiment is not None and not pairs:
        _fail(f"{results}: {experiment}: no such experiment"
              + (f" in profile {profile!r}" if profile else ""))
    if experiment is None:
        table = Table(title=f"experiments in {results}")
        for col in ("experiment", "profile", "kind", "jobs", "stored", "failed", "running",
                    "pending", "unplanned"):
            table.add_column(col)
        for exp, prof in pairs:
            counts = _counts(store, exp, prof)
            table.add_row(exp, prof, counts["kind"], *(str(counts[k]) for k in
                          ("jobs", "stored", "failed", "running", "pending", "unplanned")))
        console.print(table)
        console.print("unplanned: stored jobs of an earlier version of the spec, left out of "
                      "stats and exports")
    for exp, prof in pairs if experiment is not None else []:
        manifest = store.read_plan(exp, prof) or {"jobs": [], "axes": []}
        records = store.records(exp, prof)
        done = store.completed(exp, prof)
        running = store.running(exp, prof)
        status_of, attempt, wall = (records.column(c) for c in ("status", "attempt", "wall_s"))
        table = Table(title=f"{exp} [{prof}]")
        for col in ("#", "job id", *[a["name"] for a in manifest["axes"]], "status",
                    "attempt", "wall s"):
            table.add_column(col, no_wrap=col == "job id")
        for job in manifest["jobs"]:
            known = job["id"] in records
            status = ("running" if job["id"] in running else "stored" if job["id"] in done
                      else status_of[job["id"]] if known else "pending")
            table.add_row(str(job["index"]), job["id"], *job["point"].values(), status,
                          str(attempt[job["id"]]) if known else "",
                          f"{wall[job['id']]:.1f}" if known and wall[job["id"]] else "")
        console.print(table)
        if errors:
            for job in manifest["jobs"]:
                if status_of.get(job["id"]) == "failed":
                    rec = records[job["id"]]
                    typer.echo(f"--- {exp}[{prof}] {job['id']} {job['point']}")
                    typer.echo(rec["error"] or "")
    _warn(store)


def _counts(store, exp: str, prof: str) -> dict[str, Any]:
    manifest = store.read_plan(exp, prof) or {"jobs": [], "kind": "?"}
    ids = [j["id"] for j in manifest["jobs"]]
    records = store.records(exp, prof)
    done = store.completed(exp, prof)
    running = store.running(exp, prof)
    stored = sum(i in done for i in ids)
    failed = sum(i in records and i not in done and i not in running for i in ids)
    run_now = sum(i in running for i in ids)
    return {"kind": manifest.get("kind", "?"), "jobs": len(ids), "stored": stored,
            "failed": failed, "running": run_now,
            "pending": len(ids) - stored - failed - run_now,
            "unplanned": len(set(done) - set(ids))}


def _warn(store) -> None:
    for problem in dict.fromkeys(store.problems):
        typer.echo(f"warning: {problem}", err=True)


# ----------------------------------------------------------------------------- compact


@app.command(epilog="Example: hebbx compact   |   hebbx compact evolution --profile ci")
def compact(
    experiment: Annotated[str | None, typer.Argument(help="Only this experiment.")] = None,
    profile: Annotated[str | None, typer.Option("--profile", "-p", help="Only this profile.")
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
    pairs = [(e, p) for e, p in store.experiments()
             if (experiment is None or e == experiment) and (profile is None or p == profile)]
    if experiment is not None and not pairs:
        _fail(f"{results}: {experiment}: no such experiment"
              + (f" in profile {profile!r}" if profile else ""))
    for exp, prof in pairs:
        try:
            result = store.compact(exp, prof)
        except OSError as exc:
            _warn(store)
            _fail(f"{exp}[{prof}]: cannot compact ({exc}); the store is as it was", 1)
        if result is None:
            typer.echo(f"{exp}[{prof}]: another process is compacting it; skipped")
        elif result.jobs:
            typer.echo(f"{exp}[{prof}]: {result.jobs} jobs moved into "
                       f"{', '.join(result.parts)}")
        else:
            typer.echo(f"{exp}[{prof}]: nothing to compact")
    _warn(store)


# ----------------------------------------------------------------------------- export


@app.command(epilog="Example: hebbx export scalability --profile ci --format csv "
                    "--out exports/")
def export(
    experiment: Annotated[str, typer.Argument(help="Experiment name.")],
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    format: Annotated[str, typer.Option("--format", "-f", help="csv or parquet.")] = "csv",
    table: Annotated[list[str] | None, typer.Option("--table", "-t", help="Only these tables "
                                                    "(repeat; default: all + metadata).")
                     ] = None,
    out: Annotated[Path | None, typer.Option(help="Output directory (default: "
                                                  "RESULTS/exports/EXPERIMENT/PROFILE).")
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
            _fail(f"--table: {experiment}[{profile}] has no table {name!r} "
                  f"(have: {', '.join(have)})")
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
                if pa.types.is_list(field.type) or pa.types.is_large_list(field.type) \
                        or pa.types.is_struct(field.type):
                    text = pa.array([None if v is None else json.dumps(v)
                                     for v in data.column(i).to_pylist()], pa.string())
                    data = data.set_column(i, field.name, text)
            pacsv.write_csv(data, path)
        typer.echo(f"{path}: {data.num_rows} rows")
    _warn(store)


# ----------------------------------------------------------------------------- stats / tables


class AnalysisError(ValueError):
    pass


def _manifest_for(target: str, profile: str, store) -> dict:
    """A spec path -> its current plan; an experiment name -> the plan stored with it."""
    from hebbx.spec import SpecError, build_plan

    path = Path(target)
    if target.endswith(".toml") or path.is_file():
        spec = _load_specs([path], profile)[0]
        try:
            return build_plan(spec, profile, store).manifest()
        except SpecError as exc:
            _fail(str(exc))
    manifest = store.read_plan(target, profile)
    if manifest is None:
        _fail(f"{store.root}: {target}: no such experiment in profile {profile!r} (run its "
              "spec first, or pass the spec file)")
    return manifest  # type: ignore[return-value]


_REDUCERS = {
    "last": lambda v: v[-1], "max": max, "min": min,
    "mean": lambda v: sum(v) / len(v),
    "median": lambda v: sorted(v)[len(v) // 2] if len(v) % 2 else
    (sorted(v)[len(v) // 2 - 1] + sorted(v)[len(v) // 2]) / 2,
}


_RUN_SUFFIX = re.compile(r"^(?P<method>.+)\.(?P<run>\d+)$")


def _source_values(store, manifest: dict, analysis: dict, where: str, keys: tuple[str, str],
                   sources: Sequence[str | None], wanted: dict[str, list[str]]):
    """One experiment's stored rows -> ({(job_id, label0, label1): values}, jobs kept).
    A null value is refused like NaN."""
    exp, prof = manifest["experiment"], manifest["profile"]
    jobs = {j["id"]: j for j in manifest["jobs"]}
    axes = [a["name"] for a in manifest["axes"]]
    for axis in wanted:
        if axis not in axes:
            raise AnalysisError(f"{where}: where.{axis}: not a matrix axis "
                                f"({', '.join(axes)})")
    keep = {i: j for i, j in jobs.items()
            if all(j["point"][a] in allowed for a, allowed in wanted.items())}
    table = store.read_table(exp, prof, analysis["table"], job_ids=list(keep))
    if table is None:
        raise AnalysisError(f"{where}: no stored rows in table {analysis['table']!r} yet")
    if analysis["value"] not in table.column_names:
        raise AnalysisError(f"{where}: value: table {analysis['table']!r} has no column "
                            f"{analysis['value']!r} ({', '.join(table.column_names)})")
    for key, src in zip(keys, sources, strict=True):
        if src is not None and src not in axes and src not in table.column_names:
            raise AnalysisError(f"{where}: {key}: {src!r} is neither a matrix axis "
                                f"({', '.join(axes)}) nor a column of {analysis['table']!r}")
    cols = table.to_pydict()
    groups: dict[tuple[str, str, str], list[float]] = {}
    nulls: dict[str, int] = {}
    for i, job_id in enumerate(cols["job_id"]):
        point = keep[job_id]["point"]
        labels = []
        for src in sources:
            if src is None:
                labels.append("all")
            elif src in axes:
                labels.append(point[src])
            else:
                labels.append(str(cols[src][i]))
        value = cols[analysis["value"]][i]
        if value is None:
            nulls[job_id] = nulls.get(job_id, 0) + 1
            continue
        groups.setdefault((job_id, labels[0], labels[1]), []).append(float(value))
    if nulls:
        shown = ", ".join(f"{j} ({n})" for j, n in list(nulls.items())[:3])
        raise AnalysisError(f"{where}: {sum(nulls.values())} null value(s) in column "
                            f"{analysis['value']!r} of table {analysis['table']!r} (jobs: "
                            f"{shown}{', ...' if len(nulls) > 3 else ''}); refused like NaN")
    return groups, keep


def analysis_data(store, manifest: dict, analysis: dict) -> tuple[dict[str, list], list[str]]:
    """Long-form columns {"method"/"row", "condition"/"col", "value"} for one analysis,
    from the store rows of the jobs in ``manifest`` only (and, with ``pool``, of the other
    experiments it names, stored in the same profile); plus notes (missing jobs).

    ``unit = "run"``: one value per job (per_job's reduction, the mean for "all"), each
    method label without its run suffix ("text.0" -> "text") unless the experiment has a
    run axis of its own (then its jobs are the runs)."""
    exp, prof = manifest["experiment"], manifest["profile"]
    where = f"{exp}[{prof}] analysis {analysis['name']!r}"
    grid = analysis["type"] == "grid"
    keys = ("row", "col") if grid else ("method", "condition")
    by_run = analysis["unit"] == "run"
    if analysis["pool"] is None:
        parts = [(manifest, "", [analysis[k] for k in keys], analysis["where"], None, where)]
    else:
        parts = []
        for i, entry in enumerate(analysis["pool"]):
            name = entry["experiment"] or exp
            other = manifest if name == exp else store.read_plan(name, prof)
            at = f"{where}: pool[{i}]"
            if other is None:
                raise AnalysisError(f"{at}: experiment {name!r} has no stored plan in profile "
                                    f"{prof!r} (run its spec first)")
            parts.append((other, f"{name}/", [entry["method"] or analysis["method"],
                                             entry["condition"]],
                          entry["where"], entry["conditions"], at))
    reduce = _REDUCERS.get(analysis["per_job"])
    if by_run and reduce is None:
        reduce = _REDUCERS["mean"]
    out: dict[str, list] = {keys[0]: [], keys[1]: [], "value": []}
    notes: list[str] = []
    for part_manifest, prefix, sources, wanted, conditions, at in parts:
        groups, keep = _source_values(store, part_manifest, analysis, at, keys, sources, wanted)
        if conditions is not None:
            seen = {b for _j, _a, b in groups}
            missing = [c for c in conditions if c not in seen]
            if missing:
                raise AnalysisError(f"{at}: conditions {', '.join(missing)} not in the data "
                                    f"({', '.join(sorted(seen))})")
            groups = {k: v for k, v in groups.items() if k[2] in conditions}
        strip = by_run and not any(a["replicate"] for a in part_manifest["axes"])
        runs: dict[str, list[str]] = {}
        # Plan order, so that rows and columns come out in the order of the matrix axes.
        for (_job, a, b), values in sorted(groups.items(),
                                           key=lambda kv: keep[kv[0][0]]["index"]):
            if strip:
                match = _RUN_SUFFIX.match(a)
                if match is None:
                    raise AnalysisError(f"{at}: unit = 'run': method label {a!r} has no run "
                                        "suffix ('.N', as a 'run:EXP/LABEL/N' reference "
                                        "gives) and the experiment has no run axis")
                if a not in runs.setdefault(match["method"], []):
                    runs[match["method"]].append(a)
                a = match["method"]
            for v in (values if reduce is None else [reduce(values)]):
                out[keys[0]].append(a)
                out[keys[1]].append(prefix + b)
                out["value"].append(v)
        if runs:
            notes.append(f"{at}: unit = run: " + "; ".join(
                f"{m} = {', '.join(labels)}" for m, labels in runs.items()))
        stored = len({j for j, _, _ in groups})
        axes = {a["name"] for a in part_manifest["axes"]}
        expected = len(keep) if conditions is None or sources[1] not in axes else len(
            [j for j in keep.values() if j["point"][sources[1]] in conditions])
        if stored != expected:
            notes.append(f"{at}: only {stored} of {expected} jobs are stored; the table is "
                         "partial")
    return out, notes


def _normalised(analysis: dict) -> dict:
    """A stored [[analysis]] (perhaps written by an older hebbx) with every key filled in."""
    from pydantic import ValidationError

    from hebbx.spec import AnalysisModel

    try:
        return AnalysisModel.model_validate(analysis).model_dump()
    except ValidationError as exc:
        raise AnalysisError(f"analysis {analysis.get('name')!r}: {exc.errors()[0]['msg']}"
                            ) from None


def run_analysis(store, manifest: dict, analysis: dict):
    """-> (TableResult, TableFormat, notes) for one [[analysis]] of a stored experiment."""
    from hebbx.stats import analyse_family, analyse_grid
    from hebbx.tables import TableFormat

    analysis = _normalised(analysis)
    data, notes = analysis_data(store, manifest, analysis)
    name = analysis["title"] or analysis["name"]
    common = dict(higher_is_better=analysis["higher_is_better"], alpha=analysis["alpha"],
                  correction=analysis["correction"], confidence=analysis["confidence"],
                  alternative=analysis["alternative"], test=analysis["test"], name=name)
    try:
        if analysis["type"] == "grid":
            result = analyse_grid(data, row_col="row", col_col="col", rows=analysis["rows"],
                                  cols=analysis["cols"], scope=analysis["scope"],
                                  family_size=analysis["family_size"], **common)
        else:
            result = analyse_family(
                data, reference=analysis["reference"], methods=analysis["methods"],
                conditions=analysis["conditions"], others=analysis["others"],
                families=analysis["families"], family_size=analysis["family_size"],
                best_family_size=analysis["best_family_size"],
                aggregate_conditions=analysis["aggregate"],
                aggregate_family_size=analysis["aggregate_family_size"],
                aggregate_best_family_size=analysis["aggregate_best_family_size"],
                family_rule=analysis["family_rule"], **common)
    except ValueError as exc:
        raise AnalysisError(f"{manifest['experiment']}[{manifest['profile']}] analysis "
                            f"{analysis['name']!r}: {exc}") from None
    fmt = TableFormat(decimals=analysis["decimals"], method_labels=analysis["method_labels"],
                      condition_labels=analysis["condition_labels"],
                      aggregate_label=analysis["aggregate_label"],
                      show_std=analysis["show_std"], unit=_unit_word(analysis))
    return result, fmt, notes + list(result.notes)


def _unit_word(analysis: dict) -> str:
    """What one sample of the table is, for its footnote."""
    if analysis["unit"] == "run":
        how = "mean" if analysis["per_job"] == "all" else analysis["per_job"]
        return f"runs (each the {how} of its job's {analysis['table']})"
    if analysis["per_job"] != "all":
        return f"jobs ({analysis['per_job']} of each job's {analysis['table']})"
    return "trials" if analysis["table"] == "trials" else f"rows of {analysis['table']}"


def _analyses(targets: Sequence[str], profile: str, store, only: str | None = None):
    if targets:
        manifests = [_manifest_for(t, profile, store) for t in targets]
    else:
        manifests = [m for e, p in store.experiments() if p == profile
                     and (m := store.read_plan(e, p)) is not None]
    found = False
    for manifest in manifests:
        for analysis in manifest.get("analysis", []):
            if only is None or analysis["name"] == only:
                found = True
                yield manifest, analysis
    if not found:
        what = f"analysis {only!r}" if only else "[[analysis]] tables"
        _fail(f"{store.root}: no {what} in {', '.join(targets) or 'profile ' + repr(profile)}")


def _rich_section(section):
    from rich import box
    from rich.table import Table

    table = Table(title=section.title, title_justify="left", box=box.SIMPLE, pad_edge=False)
    for i, col in enumerate(section.header):
        table.add_column(col, justify="left" if i < 2 else "right")
    for row in section.rows:
        table.add_row(*row)
    return table


def tests_tables(result, fmt=None) -> list:
    """Every test behind a table, one rich table per set of tests (titled with each
    family's m), with the CIs of the mean difference and of Hedges' g."""
    from hebbx.tables import detail_sections

    return [_rich_section(sec) for sec in detail_sections(result, fmt)[1:]]


def summary_table(result, fmt=None):
    """n, mean, std and the confidence interval of every cell."""
    from hebbx.tables import detail_sections

    return _rich_section(detail_sections(result, fmt)[0])


@app.command(epilog="Example: hebbx stats experiments/scalability.toml --profile ci   |   "
                    "hebbx stats scalability -p ci --details")
def stats(
    target: Annotated[str, typer.Argument(help="A spec file, or the name of a stored "
                                               "experiment.")],
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    analysis: Annotated[str | None, typer.Option(help="Only the analysis with this name.")
                        ] = None,
    details: Annotated[bool, typer.Option("--details", help="Also every cell's n, mean, std "
                                                           "and CI, and every test: Student "
                                                           "and Welch, corrected p, Hedges "
                                                           "g.")] = False,
) -> None:
    """Print an experiment's analysis tables in the terminal.

    Per method and condition: mean ± std, Student and Welch t-tests corrected over the
    family the spec declares, the best in bold with its significance marker."""
    from rich.console import Console

    from hebbx.store import Store
    from hebbx.tables import to_rich

    _check_results_dir(results)
    store = Store(results)
    console = Console()
    for manifest, spec_analysis in _analyses([target], profile, store, analysis):
        try:
            result, fmt, notes = run_analysis(store, manifest, spec_analysis)
        except AnalysisError as exc:
            _fail(str(exc))
        console.print(to_rich(result, fmt))
        if details:
            console.print(summary_table(result, fmt))
            for table in tests_tables(result, fmt):
                console.print(table)
        for note in notes:
            console.print(f"note: {note}", markup=False)
    _warn(store)


@app.command(epilog="Example: hebbx tables --profile ci   (every stored experiment)   |   "
                    "hebbx tables experiments/scalability.toml -p ci")
def tables(
    targets: Annotated[list[str] | None, typer.Argument(help="Spec files or experiment "
                                                             "names (default: all stored).")
                       ] = None,
    profile: ProfileOpt = "default",
    results: ResultsOpt = Path("results"),
    out: Annotated[Path | None, typer.Option(help="Output directory (default: "
                                                  "RESULTS/tables/PROFILE).")] = None,
) -> None:
    """Write the analysis tables as Markdown and LaTeX files.

    One <name>.md and <name>.tex per [[analysis]], laid out like the paper's tables, and
    <name>.details.md / .tex with every cell's CI and every test (CIs of the mean difference
    and of Hedges' g). A table that cannot be computed has its old files removed."""
    from hebbx.store import Store
    from hebbx.tables import remove_tables, write_details, write_tables

    _check_results_dir(results)
    _check_out_dir(out)
    store = Store(results)
    target_dir = out or results / "tables" / profile
    failed = False
    for manifest, spec_analysis in _analyses(targets or [], profile, store):
        try:
            result, fmt, notes = run_analysis(store, manifest, spec_analysis)
        except AnalysisError as exc:
            typer.echo(str(exc), err=True)
            for stale in remove_tables(target_dir, spec_analysis["name"]):
                typer.echo(f"removed stale {stale}", err=True)
            failed = True
            continue
        md, tex = write_tables(result, target_dir, spec_analysis["name"], fmt)
        details_md, details_tex = write_details(result, target_dir, spec_analysis["name"], fmt)
        typer.echo(f"{md}\n{tex}\n{details_md}\n{details_tex}")
        for note in notes:
            typer.echo(f"note: {note}", err=True)
    _warn(store)
    if failed:
        raise typer.Exit(1)
