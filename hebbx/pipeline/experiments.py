"""Several specs as one pipeline: load them (following references to the specs beside them),
order them so that referenced experiments come first, tell which jobs are stored and what the
rest will cost, and run them one after another through the runner into the store.

`hebbx plan` and `hebbx run` print what these functions return; `hebbx.run` and `hebbx.plan`
call them from Python.
"""

from __future__ import annotations

import collections
import functools
import json
import tomllib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hebbx.spec import Job, Plan, Spec, SpecError, build_plan, load_spec, references, schema_for
from hebbx.store import Store


def spec_files(paths: Sequence[str | Path]) -> list[Path]:
    """Spec files, a directory standing for the *.toml files in it."""
    files: list[Path] = []
    for path in map(Path, paths):
        if path.is_dir():
            found = sorted(path.glob("*.toml"))
            if not found:
                raise SpecError(path, "file", "no *.toml specs in this directory")
            files.extend(found)
        else:
            files.append(path)
    return files


def load_specs(paths: Sequence[str | Path], profile: str, follow: bool = False) -> list[Spec]:
    """Load and check every spec; with ``follow``, add the specs their references name
    (found beside the referencing spec) and order them so that referenced ones come first.
    Raises SpecError."""

    def checked(path: Path) -> Spec:
        spec = load_spec(path)
        if profile not in spec.profile_names:
            raise spec.error(
                "profile", f"unknown profile {profile!r} (have: {', '.join(spec.profile_names)})"
            )
        return spec

    specs = [checked(path) for path in spec_files(paths)]
    seen: dict[str, Path] = {}
    for spec in specs:
        if spec.name in seen:
            raise spec.error(
                "experiment.name", f"{spec.name!r} is also the name of {seen[spec.name]}"
            )
        seen[spec.name] = spec.path
    deps = {s.name: references(s, profile) for s in specs}
    todo = list(specs)
    while follow and todo:
        spec = todo.pop()
        for name in sorted(deps[spec.name] - seen.keys()):
            found = find_spec(spec.path.parent, name)
            if found is None:
                continue  # resolved from the store, or reported when the plan is built
            extra = checked(found)
            seen[name] = extra.path
            deps[name] = references(extra, profile)
            specs.append(extra)
            todo.append(extra)
    return ordered(specs, deps)


def find_spec(directory: Path, experiment: str) -> Path | None:
    """The spec in ``directory`` naming ``experiment`` (<experiment>.toml if it does)."""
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
        raise SpecError(
            found[1], "experiment.name", f"{experiment!r} is also the name of {found[0]}"
        )
    return (preferred or found or [None])[0]


def ordered(specs: list[Spec], deps: dict[str, set[str]]) -> list[Spec]:
    """Specs that others reference first; otherwise in the order given."""
    names = {s.name for s in specs}
    pending, out, done = list(specs), [], set()
    while pending:
        ready = [s for s in pending if deps[s.name] & names <= done]
        if not ready:
            raise SpecError(
                pending[0].path,
                "matrix",
                "references form a cycle between " + ", ".join(s.name for s in pending),
            )
        out.append(ready[0])
        done.add(ready[0].name)
        pending.remove(ready[0])
    return out


# ----------------------------------------------------------------------------- plan status


@dataclass(frozen=True)
class JobStatus:
    job: Job
    status: str  # "stored", "failed", "pending" or "waiting" (for a reference)
    cost: float


@dataclass(frozen=True)
class PlanStatus:
    """A plan against a store: each job's status and cost, and the time the rest will take
    at the wall time per unit of cost of this experiment's stored jobs."""

    plan: Plan
    jobs: Sequence[JobStatus]  # JobStatuses from plan_status
    seconds_per_cost: float | None
    waiting: tuple[str, ...] = field(default=())  # why jobs wait, one line per reason
    rate_from: str = "stored jobs"  # whose wall time seconds_per_cost comes from

    @functools.cached_property
    def counts(self) -> dict[str, int]:
        out = {"stored": 0, "failed": 0, "pending": 0, "waiting": 0}
        out.update(collections.Counter(self._column("status")))
        return out

    @functools.cached_property
    def pending_cost(self) -> float:
        return sum(
            c
            for s, c in zip(self._column("status"), self._column("cost"), strict=True)
            if s != "stored"
        )

    def _column(self, name: str) -> Sequence:
        if isinstance(self.jobs, JobStatuses):  # without making a JobStatus per job
            return self.jobs.statuses if name == "status" else self.jobs.costs
        return [getattr(j, name) for j in self.jobs]

    def estimate(self, workers: int) -> tuple[float, int] | None:
        """(seconds, workers used) for the jobs not stored, or None without a rate."""
        if self.seconds_per_cost is None or not self.pending_cost:
            return None
        parallel = min(workers, max(1, len(self.jobs) - self.counts["stored"]))
        return self.seconds_per_cost * self.pending_cost / parallel, parallel

    @property
    def core_hours(self) -> float | None:
        """What the jobs not stored cost in core-hours, at the same rate; None without one."""
        if self.seconds_per_cost is None:
            return None
        return self.seconds_per_cost * self.pending_cost / 3600.0


def plan_status(
    spec: Spec, profile: str, store: Store, only: Sequence[tuple[str, Sequence[str]]] = ()
) -> PlanStatus:
    """The plan of ``spec`` (unresolved references left waiting) against ``store``; with
    ``only`` (``--where``), the jobs with those labels alone (SpecError for unknown ones)."""
    the_plan = build_plan(spec, profile, store, strict=False)
    check_only(the_plan, only)
    chosen = the_plan.chosen(only)
    # A status, not a result: a damaged job shows as one to run (`hebbx run` reruns it).
    records = store.records(spec.name, profile, ["status"], skip_damaged=True)
    done = store.completed(spec.name, profile, columns=(), skip_damaged=True)
    jobs, waiting = [], {}
    done, records = set(done), set(records)
    statuses = []
    ids = the_plan.ids
    for i in chosen:
        job_id = ids[i]
        if not job_id:
            statuses.append("waiting")
            waiting.setdefault(the_plan.jobs[i].sources["unresolved"])
        elif job_id in done:
            statuses.append("stored")
        elif job_id in records:
            statuses.append("failed")
        else:
            statuses.append("pending")
    costs = the_plan.costs()
    if only:
        jobs = JobStatuses([the_plan.jobs[i] for i in chosen], statuses, [costs[i] for i in chosen])
    else:
        jobs = JobStatuses(the_plan.jobs, statuses, costs)
    rate, rate_from = seconds_per_cost(store, spec.name), "stored jobs"
    if rate is None:  # a new experiment: its kind's jobs in the others tell the cost of a unit
        rate = seconds_per_cost(store, None, kind=spec.kind)
        rate_from = f"stored {spec.kind} jobs of other experiments"
    schema = schema_for(spec.kind)
    if rate is None and schema.rate is not None:  # none stored: the kind's benchmark
        rate, rate_from = schema.rate, schema.rate_from
    return PlanStatus(the_plan, jobs, rate, tuple(waiting), rate_from)


class JobStatuses(Sequence[JobStatus]):
    """A plan's job statuses as columns; a JobStatus (and its Job) is made when asked for."""

    def __init__(self, jobs: Sequence[Job], statuses: list[str], costs: list[float]) -> None:
        self._jobs, self.statuses, self.costs = jobs, statuses, costs

    def __len__(self) -> int:
        return len(self.statuses)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return tuple(self[j] for j in range(*i.indices(len(self))))
        return JobStatus(self._jobs[i], self.statuses[i], self.costs[i])


RATE_SAMPLE = 2000  # stored jobs per profile the time estimate looks at, at most


def seconds_per_cost(store: Store, experiment: str | None, kind: str | None = None) -> float | None:
    """Wall seconds per unit of cost over this experiment's stored jobs (any profile; of a
    large store, RATE_SAMPLE of them evenly spread in job id order). ``experiment=None``:
    over every experiment's stored jobs of ``kind`` instead."""
    wall = cost = 0.0
    for exp, prof in store.experiments():
        if experiment is not None and exp != experiment:
            continue
        done = store.completed(
            exp, prof, verify=False, columns=("kind", "config", "wall_s"), skip_damaged=True
        ).table  # an estimate: the jobs that can be read are enough
        if done.num_rows > RATE_SAMPLE:
            step = done.num_rows / RATE_SAMPLE
            done = done.take([int(i * step) for i in range(RATE_SAMPLE)])
        for rec in done.select(["kind", "config", "wall_s"]).to_pylist():
            if kind is not None and rec["kind"] != kind:
                continue
            job_cost = _record_cost(rec)
            if job_cost and rec["wall_s"]:
                wall += rec["wall_s"]
                cost += job_cost
    return wall / cost if cost else None


def _record_cost(record: dict) -> float | None:
    fn = schema_for(record["kind"]).cost
    try:
        return fn(json.loads(record["config"])) if fn else 1.0
    except Exception:  # an old record in another format: leave it out of the estimate
        return None


# ----------------------------------------------------------------------------- run


def check_only(the_plan, only) -> None:
    """RunOptions.only names axes of the plan and labels on them (a SpecError otherwise)."""
    axes = {a.name: a for a in the_plan.axes}
    for name, labels in only:
        if name not in axes:
            raise the_plan.spec.error(
                "--where",
                f"no axis {name!r} (axes: {', '.join(axes)}; to run only the given specs, "
                "not those they reference: --no-follow)",
            )
        unknown = [label for label in labels if label not in axes[name].labels]
        if unknown:
            raise the_plan.spec.error(
                "--where",
                f"{name}: no label {', '.join(map(repr, unknown))} "
                f"(labels: {', '.join(axes[name].labels)})",
            )


def run_specs(
    specs: Sequence[Spec],
    profile: str,
    store: Store,
    options=None,
    progress=None,
    ready: bool = False,
    note=None,
) -> Iterator:
    """Run each spec's plan in turn (referenced experiments first, as load_specs orders
    them), yielding each RunSummary; stops after an interrupted run, or a failed one under
    ``fail_fast``. A plan is built only when its turn comes, so it sees the references the
    runs before it stored. With ``ready``, jobs whose references do not resolve yet wait
    (``note`` says how many); without it, so do those that ``options.only`` (``--where``)
    leaves out, and a chosen one raises the SpecError naming its reference. Raises SpecError
    (an unloadable task kind too) and the runner's StoreUnwritable and PoolUnavailable."""
    from hebbx.runner import RunOptions, TaskUnavailable, run_plan

    options = options or RunOptions()
    for spec in specs:
        the_plan = build_plan(spec, profile, store, strict=False)
        check_only(the_plan, options.only)
        ids = the_plan.ids
        if not ready and not all(ids[i] for i in the_plan.chosen(options.only)):
            build_plan(spec, profile, store)  # raises the SpecError naming the reference
        if not all(ids):  # --ready, or jobs outside --where that wait: they are not run
            the_plan, waiting = the_plan.resolved_only()
            if note is not None:
                why = "--ready" if ready else "outside --where"
                note(
                    f"{spec.name}[{profile}]: {waiting} jobs wait for references that are "
                    f"not finished yet ({why})"
                )
        try:
            summary = run_plan(the_plan, store, options, progress)
        except TaskUnavailable as exc:  # the spec's kind names it: report it at that key
            raise spec.error("experiment.kind", str(exc)) from None
        yield summary
        if summary.interrupted or (options.fail_fast and summary.failed):
            return
