"""Store references in specs: ``controller = "best:EXP/LABEL..."`` or
``"run:EXP/LABEL.../RUN"``, parsed when the spec is loaded and resolved against a store when
its plan is built (the genome and controller of the referenced job)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from hebbx.spec.errors import Problem
from hebbx.spec.identity import canonical_json
from hebbx.spec.models import REPLICATE_AXIS
from hebbx.spec.schemas import schema_for
from hebbx.store import Store


@dataclass(frozen=True)
class ReferenceSource:
    """Where an experiment kind keeps genomes: table, fitness column, genome column."""

    table: str
    fitness: str
    genome: str


REFERENCE_SOURCES: dict[str, ReferenceSource] = {
    "evolve": ReferenceSource("generations", "best", "best_genome"),
}


@dataclass(frozen=True)
class Reference:
    text: str
    mode: Literal["best", "run"]
    experiment: str
    labels: tuple[str, ...]
    run: int | None

    @property
    def label(self) -> str:
        """The label of a matrix value that is this reference ('hebbian', 'hebbian.3')."""
        parts = list(self.labels) + ([str(self.run)] if self.run is not None else [])
        return ".".join(parts) or self.experiment


def parse_reference(text: str) -> Reference:
    """'best:EXP/LABEL[/LABEL...]' or 'run:EXP/LABEL[/LABEL...]/RUN'."""
    mode, sep, rest = text.partition(":")
    parts = rest.split("/")
    if not sep or mode not in ("best", "run") or not parts[0] or not all(parts):
        raise Problem(
            ("ref",),
            f"bad reference {text!r}: use 'best:EXPERIMENT/LABEL...' "
            "or 'run:EXPERIMENT/LABEL.../RUN'",
        )
    if mode == "best":
        return Reference(text, "best", parts[0], tuple(parts[1:]), None)
    if len(parts) < 2 or not parts[-1].isdigit():
        raise Problem(("ref",), f"bad reference {text!r}: 'run:' ends with a run number")
    return Reference(text, "run", parts[0], tuple(parts[1:-1]), int(parts[-1]))


def _matching_jobs(ref: Reference, profile: str, store: Store) -> tuple[str, dict, list[dict]]:
    """-> (where, the referenced plan's manifest, its jobs that the reference names, in plan
    order). Raises Problem if the plan is missing or names no such job."""
    where = f"reference {ref.text!r} (profile {profile!r}, store {store.root})"
    manifest = store.read_plan(ref.experiment, profile)
    if manifest is None:
        raise Problem((), f"{where}: {store.no_results(ref.experiment, profile)}")
    if manifest["kind"] not in REFERENCE_SOURCES:
        raise Problem((), f"{where}: kind {manifest['kind']!r} stores no genomes")
    labelled = [a["name"] for a in manifest["axes"] if not a["replicate"]]
    if len(ref.labels) > len(labelled):
        raise Problem(
            (),
            f"{where}: {len(ref.labels)} labels given but the experiment has "
            f"{len(labelled)} axes ({', '.join(labelled) or 'none'})",
        )
    ambiguous = [a for a in manifest["axes"] if not a["replicate"] and len(a["labels"]) > 1]
    if not ref.labels and ambiguous:  # the best of every method is seldom what is meant
        before = []  # the labels of the axes up to the first with several (one each)
        for a in (a for a in manifest["axes"] if not a["replicate"]):
            if a is ambiguous[0]:
                break
            before.append(a["labels"][0])
        tail = "" if ref.run is None else f"/{ref.run}"
        options = [
            f"{ref.mode}:{'/'.join([ref.experiment, *before, lab])}{tail}"
            for lab in ambiguous[0]["labels"]
        ]
        shown = ", ".join(options[:8]) + (f", ... ({len(options)})" if len(options) > 8 else "")
        raise Problem(
            (),
            f"{where}: names no label, and the experiment's jobs differ in "
            f"{ambiguous[0]['name']}: name the one meant ({shown})",
        )
    has_run = any(a["replicate"] for a in manifest["axes"])
    if ref.run is not None and not has_run:
        raise Problem((), f"{where}: experiment {ref.experiment!r} has no run axis")
    wanted = dict(zip(labelled, ref.labels, strict=False))  # a prefix of the axes
    matching = [
        j
        for j in manifest["jobs"]
        if all(j["point"].get(a) == lab for a, lab in wanted.items())
        and (ref.run is None or j["point"].get(REPLICATE_AXIS) == str(ref.run))
    ]
    if not matching:
        known = sorted({"/".join(j["point"][a] for a in labelled) for j in manifest["jobs"]})
        raise Problem((), f"{where}: no job matches (known: {', '.join(known)})")
    return where, manifest, matching


def resolve_reference(ref: Reference, profile: str, store: Store) -> tuple[dict, list, dict]:
    """-> (controller config, genome, source record). Raises Problem if missing/unfinished."""
    where, manifest, matching = _matching_jobs(ref, profile, store)
    source = REFERENCE_SOURCES[manifest["kind"]]
    done = store.completed(ref.experiment, profile, columns=())
    missing = [j for j in matching if j["id"] not in done]
    if missing:
        raise Problem(
            (),
            f"{where}: {len(missing)} of {len(matching)} matching jobs are not "
            "finished; run that experiment to completion first",
        )
    order = {j["id"]: i for i, j in enumerate(matching)}
    table = store.read_table(ref.experiment, profile, source.table, job_ids=list(order))
    if table is None or table.num_rows == 0:
        raise Problem((), f"{where}: table {source.table!r} is empty or unreadable")
    rows = table.select(
        [
            c
            for c in ("job_id", "generation", source.fitness, source.genome)
            if c in table.column_names
        ]
    ).to_pylist()
    rows = [r for r in rows if r.get(source.fitness) is not None and r.get(source.genome)]
    if not rows:
        raise Problem((), f"{where}: no stored genome in {source.table!r}")
    # Best fitness; ties go to the earliest job in plan order, then the earliest row.
    best = max(
        enumerate(rows), key=lambda ir: (ir[1][source.fitness], -order[ir[1]["job_id"]], -ir[0])
    )[1]
    job = next(j for j in matching if j["id"] == best["job_id"])
    record = {
        "ref": ref.text,
        "experiment": ref.experiment,
        "profile": profile,
        "job_id": best["job_id"],
        "point": job["point"],
        "fitness": float(best[source.fitness]),
    }
    if "generation" in best:
        record["generation"] = best["generation"]
    return dict(job["config"]["controller"]), [float(g) for g in best[source.genome]], record


def resolve_initial(ref: Reference, profile: str, store: Store) -> tuple[dict, list, dict]:
    """-> (controller config, [generation 0's mean genome of every run the reference names,
    in plan order], source record): the controllers evolution started from. Computed from
    each run's config and seed, so the runs need not have finished."""
    where, manifest, matching = _matching_jobs(ref, profile, store)
    initial = schema_for(manifest["kind"]).initial_genome
    if initial is None:
        raise Problem((), f"{where}: kind {manifest['kind']!r} has no starting genome")
    entropy = manifest["seed"]
    pool = [
        initial(j["config"], np.random.SeedSequence(entropy, spawn_key=tuple(j["position"])))
        for j in matching
    ]
    controllers = {canonical_json(j["config"]["controller"]) for j in matching}
    if len(controllers) > 1:
        raise Problem((), f"{where}: the runs it names differ in their controller; name one")
    record = {
        "ref": ref.text,
        "genome_draw": "x0",
        "experiment": ref.experiment,
        "profile": profile,
        "job_ids": [j["id"] for j in matching],
    }
    return dict(matching[0]["config"]["controller"]), pool, record


def parse_ref_label(value: Any) -> str | None:
    if isinstance(value, dict) and isinstance(value.get("ref"), str):
        try:
            return parse_reference(value["ref"]).label
        except Problem:
            return None
    return None
