"""The plan: a spec's jobs in one profile, each with its config (references resolved
against the store), its seed (experiment seed + spawn key = the job's position in the
matrix, so seeds never depend on scheduling or workers) and its content-addressed id."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from hebbx.core import switching
from hebbx.spec.errors import Problem
from hebbx.spec.expansion import Expanded, expand, merge, origin_of
from hebbx.spec.identity import JobIds
from hebbx.spec.models import DEFAULT_PROFILE, Axis, Spec
from hebbx.spec.references import parse_reference, resolve_initial, resolve_reference
from hebbx.spec.schemas import schema_for
from hebbx.store import SCHEMA_VERSION, PlanJobs, Store, plan_digest
from hebbx.tasks import ConfigSchema


@dataclass(frozen=True)
class Job:
    experiment: str
    profile: str
    kind: str
    index: int  # position in the plan's job list (axis order, first axis outermost)
    position: tuple[int, ...]  # index of its value along each axis
    point: tuple[tuple[str, str], ...]  # (axis, label) in axis order
    config: dict
    entropy: int
    spawn_key: tuple[int, ...]
    id: str
    sources: dict = field(default_factory=dict)  # resolved references, by config key

    @property
    def labels(self) -> dict[str, str]:
        return dict(self.point)

    def seed_sequence(self) -> np.random.SeedSequence:
        return np.random.SeedSequence(self.entropy, spawn_key=self.spawn_key)

    def describe(self) -> str:
        return " ".join(f"{a}={lab}" for a, lab in self.point) or self.id


@dataclass(frozen=True)
class Plan:
    spec: Spec
    profile: str
    axes: tuple[Axis, ...]
    jobs: Sequence[Job]  # Jobs from build_plan; a tuple of Job from resolved_only

    @property
    def ids(self) -> list[str]:
        """Every job's id, in job order, without making the jobs."""
        return self.jobs.ids if isinstance(self.jobs, Jobs) else [j.id for j in self.jobs]

    def manifest(self) -> dict:
        """What the store keeps in plan.json: enough to list, reference and analyse."""
        return {
            **self._head(),
            "jobs": [
                {
                    "id": j.id,
                    "index": j.index,
                    "position": list(j.position),
                    "point": j.labels,
                    "config": j.config,
                }
                for j in self.jobs
            ],
        }

    def columns_manifest(self) -> dict:
        """manifest() without the jobs' configs, its jobs as columns (hebbx.store.PlanJobs,
        what store.read_plan(configs=False) gives): what the analyses read, without one dict
        per job (2 s at 100 000 jobs)."""
        head = self._head()
        jobs = self.jobs
        if isinstance(jobs, Jobs):
            index, positions = range(len(jobs)), [list(p) for p in jobs.positions()]
        else:
            index, positions = [j.index for j in jobs], [list(j.position) for j in jobs]
        return {**head, "jobs": PlanJobs(head["axes"], self.ids, index, positions)}

    def digest(self) -> str | None:
        """``hebbx.store.plan_digest`` of ``manifest()``, without building it: a job's
        point is always the axes' labels at its position."""
        jobs, ids = self.jobs, self.ids
        columnar = isinstance(jobs, Jobs)
        return plan_digest(
            self._head(),
            ids,
            range(len(ids)) if columnar else [j.index for j in jobs],
            list(jobs.positions()) if columnar else [j.position for j in jobs],
            [[i, jobs[i].labels, jobs[i].config] for i, id_ in enumerate(ids) if not id_],
        )

    def _head(self) -> dict:
        return {
            "experiment": self.spec.name,
            "profile": self.profile,
            "kind": self.spec.kind,
            "schema_version": SCHEMA_VERSION,
            "spec_path": self.spec.recorded_path,
            "spec_hash": self.spec.spec_hash,
            "seed": self.spec.seed,
            "axes": [
                {"name": a.name, "labels": list(a.labels), "replicate": a.replicate}
                for a in self.axes
            ],
            "analysis": [a.model_dump() for a in self.spec.analyses],
        }

    def resolved_only(self) -> tuple[Plan, int]:
        """This plan without the jobs whose references do not resolve yet (strict=False
        plans give them an empty id), and how many those were."""
        jobs = tuple(j for j in self.jobs if j.id)
        return dataclasses.replace(self, jobs=jobs), len(self.jobs) - len(jobs)

    def chosen(self, only: Sequence[tuple[str, Sequence[str]]]) -> list[int]:
        """Indices of the jobs whose label on each named axis is one of the given ones
        (``RunOptions.only``, ``--where``); every index when ``only`` is empty. The names
        must be axes and labels of this plan (``hebbx.pipeline.experiments.check_only``)."""
        if not only:
            return list(range(len(self.jobs)))
        names = [a.name for a in self.axes]
        allowed = []
        for name, labels in only:
            k = names.index(name)
            allowed.append((k, {self.axes[k].labels.index(label) for label in labels}))
        return [
            i
            for i, position in enumerate(self.jobs.positions() if isinstance(self.jobs, Jobs)
                                         else (j.position for j in self.jobs))
            if all(position[k] in ok for k, ok in allowed)
        ]  # fmt: skip

    def cost(self, job: Job) -> float:
        fn = schema_for(job.kind).cost
        return fn(job.config) if fn is not None else 1.0

    def costs(self) -> list[float]:
        """``cost(job)`` of every job, worked out once per config (replicates share one)."""
        fn = schema_for(self.spec.kind).cost
        if fn is None:
            return [1.0] * len(self.jobs)
        configs = (
            self.jobs.configs() if isinstance(self.jobs, Jobs) else (j.config for j in self.jobs)
        )
        seen: dict[int, float] = {}
        out = []
        for config in configs:
            c = seen.get(id(config))
            if c is None:
                c = seen[id(config)] = fn(config)
            out.append(c)
        return out

    @property
    def cost_unit(self) -> str:
        schema = schema_for(self.spec.kind)
        return schema.cost_unit if schema.cost is not None else "jobs"


def references(spec: Spec, profile: str) -> set[str]:
    """Experiments this spec's jobs reference (for ordering several specs)."""
    found = set()
    for config in expand(spec, profile).configs.values():  # one per point
        ref = config.get("controller", {})
        if isinstance(ref, dict) and "ref" in ref:
            found.add(parse_reference(ref["ref"]).experiment)
        if isinstance(ref, dict) and isinstance(ref.get("switch_probs"), str):
            found.add(switching.parse(ref["switch_probs"]))
    return found


def _resolve_switch_table(
    config: dict, profile: str, store: Store | None, schema: ConfigSchema
) -> tuple[dict, dict | None]:
    """A controller's `switch_probs = "from:EXP"` -> the probabilities and green set derived
    from that ratio experiment's stored trials (hebbx.pipeline.switch_tables)."""
    ctrl = config.get("controller")
    if not (isinstance(ctrl, dict) and isinstance(ctrl.get("switch_probs"), str)):
        return config, None
    from hebbx.control.registry import Controller

    if store is None:
        raise Problem(("controller", "switch_probs"), "a switch table needs a store")
    thresholds = tuple(ctrl.get("switch_thresholds", Controller.switch_thresholds))
    try:
        from hebbx.pipeline.switch_tables import from_store  # reads the store: lazily

        probs, green, record = from_store(
            store, switching.parse(ctrl["switch_probs"]), profile, thresholds
        )
    except switching.SwitchTableError as exc:
        raise Problem(("controller", "switch_probs"), str(exc)) from None
    config = dict(config, controller=dict(ctrl, switch_probs=list(probs), green_set=green))
    return schema.validate(config), record


class Jobs(Sequence[Job]):
    """A plan's jobs as columns: the expansion (positions by index, one config per point),
    each point's resolved config and sources, and the ids. A `Job` is made when asked for,
    so that a plan of 100 000 jobs holds 100 000 ids rather than 100 000 objects."""

    def __init__(
        self,
        spec: Spec,
        profile: str,
        expanded: Expanded,
        points: dict[tuple[int, ...], tuple[dict, dict]],
        ids: list[str],
    ) -> None:
        self._spec, self._profile, self._expanded = spec, profile, expanded
        self._points, self.ids = points, ids

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return tuple(self[j] for j in range(*i.indices(len(self))))
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        index = i % len(self)
        ex = self._expanded
        position = ex.position(index)
        config, sources = self._points[ex.key(position)]
        # Job(...) field by field, without the frozen dataclass's per-field setattr; the
        # Job is as frozen as any other.
        job = object.__new__(Job)
        job.__dict__.update(
            experiment=self._spec.name,
            profile=self._profile,
            kind=self._spec.kind,
            index=index,
            position=position,
            point=tuple((a.name, a.labels[p]) for a, p in zip(ex.axes, position, strict=True)),
            config=config,
            entropy=self._spec.seed,
            spawn_key=position,
            id=self.ids[index],
            sources=sources,
        )
        return job

    def __iter__(self) -> Iterator[Job]:
        return (self[i] for i in range(len(self)))

    def positions(self) -> Iterator[tuple[int, ...]]:
        return self._expanded.positions()

    def configs(self) -> Iterator[dict]:
        """Each job's config (one dict per point, shared by its replicates)."""
        ex = self._expanded
        return (self._points[ex.key(p)][0] for p in ex.positions())


def build_plan(
    spec: Spec, profile: str = DEFAULT_PROFILE, store: Store | None = None, strict: bool = True
) -> Plan:
    """The jobs of ``spec`` in ``profile``, references resolved against ``store``.

    With ``strict=False`` a job whose reference cannot be resolved yet gets an empty id and
    ``sources["unresolved"]`` says why (for `hebbx plan`); `hebbx run` is strict.

    Replicates of one point share their draft's config (hebbx.spec.expansion.expand), so
    its references, its switch table and the hash of everything in its id but the seed
    are worked out once per point (`JobIds`; the ids are exactly `job_id`'s)."""
    expanded = expand(spec, profile)
    schema = schema_for(spec.kind)
    cache: dict[str, tuple[dict, list, dict]] = {}
    points: dict[tuple[int, ...], tuple[dict, dict]] = {}  # key -> (config, sources)
    id_of: dict[tuple[int, ...], JobIds | None] = {}
    for key, draft_config in expanded.configs.items():  # in job order of their first jobs
        config, sources, problem, ids = _resolve(draft_config, spec, profile, store, schema, cache)
        if problem is not None:
            if strict:
                first = next(p for p in expanded.positions() if expanded.key(p) == key)
                d = expanded.draft(expanded.index_of(first))
                where = origin_of(problem.key, d, expanded.axes, profile, expanded.overrides)
                raise spec.error(where, problem.message) from None
            sources = {"unresolved": problem.message}
        points[key], id_of[key] = (config, sources), ids
    entropy, key_of = spec.seed, expanded.key
    ids = ["" if (of := id_of[key_of(p)]) is None else of(entropy, p) for p in expanded.positions()]
    return Plan(spec, profile, expanded.axes, Jobs(spec, profile, expanded, points, ids))


def _resolve(
    config: dict,
    spec: Spec,
    profile: str,
    store: Store | None,
    schema: ConfigSchema,
    cache: dict[str, tuple[dict, list, dict]],
) -> tuple[dict, dict, Problem | None, JobIds | None]:
    """One draft config with its references and switch table resolved and its files located
    (ConfigSchema.locate): (config, sources, None, its JobIds), or (the config so far, {},
    the problem, None)."""
    sources: dict = {}
    ctrl = config.get("controller")
    if schema.references and isinstance(ctrl, dict) and "ref" in ctrl:
        try:
            ref = parse_reference(ctrl["ref"])
            if store is None:
                raise Problem(("controller",), f"reference {ref.text!r} needs a store")
            # genome_draw "x0": the genomes the referenced runs started from, not their best;
            # "uniform": only their controller (read from their plan: no run need be done)
            draw = config.get("genome_draw", "stored")
            resolve = resolve_reference if draw == "stored" else resolve_initial
            key = ("" if draw == "stored" else "start ") + ref.text
            if key not in cache:
                try:
                    cache[key] = resolve(ref, profile, store)
                except Problem as p:
                    raise Problem(("controller", *p.key), p.message) from None
            controller, genome, record = cache[key]
            overrides = {k: v for k, v in ctrl.items() if k != "ref"}
            config = dict(config, controller=merge(controller, overrides))
            if draw == "stored":
                config["genome"] = genome
            elif draw == "x0":
                config["genome_pool"] = genome
            if draw != "stored":
                record = {**record, "genome_draw": draw}
            config = schema.validate(config)
        except Problem as p:
            return config, {}, p, None
        sources = {"controller": record}
    try:
        config, table_record = _resolve_switch_table(config, profile, store, schema)
    except Problem as p:
        return config, {}, p, None
    if table_record is not None:
        sources = {**sources, "switch_probs": table_record}
    if schema.locate is not None:
        config, places = schema.locate(config)
        sources = {**sources, **places}
    return config, sources, None, JobIds(spec.kind, config)
