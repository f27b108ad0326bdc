"""Experiment specs: a TOML file -> a validated `Spec` -> a `Plan` of `Job`s.

A spec names an experiment and its task kind, the fixed settings (the job config), a matrix
whose cross product gives the jobs, profiles that override settings (``--profile ci``), and
the analysis behind its tables. docs/spec-format.md documents every key.

Identity: a job's id hashes its kind, its canonical config (profile applied, references
resolved, sorted-key JSON), its seed (experiment seed + spawn key) and the store's schema
version, so an unchanged job is never run twice and a changed one never passes for the old
one. The spawn key is the job's position in the matrix (the index of its value along each
axis), so seeds do not depend on scheduling or on the number of workers.

Every problem with a spec is a `SpecError` whose text is one line, ``file: key: problem``.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import importlib
import itertools
import json
import math
import os
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from hebbx import switching
from hebbx.store import RESERVED_EXPERIMENTS, SCHEMA_VERSION, Store

REPLICATE_AXIS = "run"  # the one axis that only changes the seed, never the config
# The axis whose values each set several config paths at once (a study's arms): each value
# is a table {label = ..., "dotted.path" = value, ...}.
VARIANT_AXIS = "variant"
DEFAULT_PROFILE = "default"  # the spec as written; other profiles are declared tables
PLUGINS_ENV = "HEBBX_TASK_PLUGINS"  # comma-separated modules that register extra tasks
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]*$"
_SEGMENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class SpecError(ValueError):
    """A spec problem, printed as one line: ``file: key: problem``."""

    def __init__(self, file: str | os.PathLike[str], key: str, problem: str) -> None:
        self.file, self.key, self.problem = str(file), key, problem
        super().__init__(f"{self.file}: {key}: {problem}")


class Problem(Exception):
    """A problem at a key path inside some table; turned into a SpecError at the boundary."""

    def __init__(self, key: tuple[str | int, ...], message: str) -> None:
        super().__init__(message)
        self.key, self.message = key, message


_Problem = Problem  # the name plugins written for hebbx 0.1 raise (docs/spec-format.md then)


def format_key(key: Sequence[str | int]) -> str:
    out = ""
    for part in key:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


_BOUNDS = {"greater_than_equal": (">=", "ge"), "greater_than": (">", "gt"),
           "less_than_equal": ("<=", "le"), "less_than": ("<", "lt")}


def _from_pydantic(exc: ValidationError, prefix: tuple[str | int, ...] = ()) -> Problem:
    err = exc.errors()[0]
    kind, msg = err["type"], err["msg"]
    if kind == "extra_forbidden":
        msg = "unknown key"
    elif kind == "missing":
        msg = "required key is missing"
    elif kind in _BOUNDS:
        op, name = _BOUNDS[kind]
        msg = f"must be {op} {err['ctx'][name]} (got {_short(err['input'])})"
    elif kind == "string_pattern_mismatch":
        msg = f"must be a plain name of letters, digits, _ and - (got {_short(err['input'])})"
    else:
        msg = msg.removeprefix("Value error, ")
        msg = msg[:1].lower() + msg[1:]
        if "input" in err and not kind.startswith("value_error"):
            msg += f" (got {_short(err['input'])})"
    return Problem(prefix + tuple(err["loc"]), msg)


# ----------------------------------------------------------------------------- file models


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class ExperimentModel(_Strict):
    name: str = Field(pattern=NAME_PATTERN)
    kind: str
    seed: int = Field(ge=0)
    description: str = ""
    plugins: list[str] = []
    timeout_s: float | None = Field(default=None, gt=0, allow_inf_nan=False)  # per job

    @field_validator("name")
    @classmethod
    def _not_reserved(cls, name: str) -> str:
        if name in RESERVED_EXPERIMENTS:
            raise ValueError(f"{name!r} is reserved for the store's own folders")
        return name


class PoolSourceModel(_Strict):
    """One experiment's part of a pooled (cross-experiment) analysis: its conditions become
    columns labelled "EXPERIMENT/LABEL", pooled per method into the aggregate column."""

    experiment: str | None = Field(None, pattern=NAME_PATTERN)  # None: this experiment
    method: str | None = None  # default: the analysis' `method`
    condition: str | None = None  # an axis or column; None: one condition "all"
    conditions: list[str] | None = None  # the condition labels to take (default: all)
    where: dict[str, list[str]] = {}


class AnalysisModel(_Strict):
    """One table of the experiment: which stored metric, grouped by which matrix axes."""

    name: str = Field(pattern=NAME_PATTERN)  # file stem of results/tables/<profile>/<name>.*
    type: Literal["family", "grid"] = "family"
    table: str  # the store table holding the metric, e.g. "trials", "generations"
    value: str  # its column, e.g. "fitness", "best_so_far"
    per_job: Literal["all", "last", "max", "min", "mean", "median"] = "all"
    # "row": every row per_job leaves is a sample; "run": one sample per job (per_job's
    # reduction, the mean for "all"), methods grouped by their label without the run
    # suffix of a `run:` reference ("text.0", "text.1" -> "text")
    unit: Literal["row", "run"] = "row"
    where: dict[str, list[str]] = {}  # keep jobs whose axis label is one of these
    # several experiments' conditions pooled into one table (the paper's df = 718 test)
    pool: list[PoolSourceModel] | None = None
    # family tables: methods as rows, conditions as columns
    method: str | None = None  # a matrix axis (or a column of the table)
    condition: str | None = None  # a matrix axis or a column; None: one column
    reference: str | None = None
    methods: list[str] | None = None  # row order / subset
    conditions: list[str] | None = None  # column order / subset
    others: list[str] | None = None
    families: dict[str, str] | None = None
    family_size: int | None = Field(None, ge=1)
    best_family_size: int | None = Field(None, ge=1)
    aggregate: Literal["all"] | list[str] | None = None
    aggregate_family_size: int | None = Field(None, ge=1)
    aggregate_best_family_size: int | None = Field(None, ge=1)
    # "paper": each aggregate test adjusted alone with m = the pooled conditions
    family_rule: Literal["tests", "paper"] = "tests"
    # grid tables: two axes, best cell and the cells not significantly worse
    row: str | None = None
    col: str | None = None
    rows: list[str] | None = None
    cols: list[str] | None = None
    scope: Literal["grid", "row", "column"] = "grid"
    # tests
    higher_is_better: bool = True
    alpha: float = Field(0.05, gt=0, lt=1)
    correction: Literal["bonferroni", "holm"] = "bonferroni"
    confidence: float = Field(0.95, gt=0, lt=1)
    alternative: Literal["two-sided", "greater", "less"] = "two-sided"
    test: Literal["student", "welch"] = "student"  # whose p decides the marks
    # rendering
    title: str | None = None
    decimals: int = Field(3, ge=0, le=10)
    method_labels: dict[str, str] = {}
    condition_labels: dict[str, str] = {}
    aggregate_label: str = "Aggregate"
    show_std: bool = True

    @model_validator(mode="after")
    def _axes_given(self) -> AnalysisModel:
        if self.type == "family" and self.method is None:
            raise ValueError("a family table needs `method` (the axis whose labels are rows)")
        if self.type == "grid" and (self.row is None or self.col is None):
            raise ValueError("a grid table needs `row` and `col`")
        if self.unit == "run" and self.type != "family":
            raise ValueError("unit = 'run' is for family tables")
        if self.pool is not None:
            if self.type != "family":
                raise ValueError("pool is for family tables")
            if not self.pool:
                raise ValueError("pool: give at least one {experiment = ..., condition = ...}")
            if self.condition is not None or self.where:
                raise ValueError("with pool, give `condition` and `where` in each pool entry")
            if self.aggregate is None:
                self.aggregate = "all"
        if self.family_rule == "paper":
            if self.aggregate is None:
                raise ValueError("family_rule = 'paper' sets m of the aggregate tests: add "
                                 "`aggregate`")
            if (self.aggregate_family_size is not None
                    or self.aggregate_best_family_size is not None):
                raise ValueError("family_rule = 'paper' sets m to the number of pooled "
                                 "conditions: drop aggregate_family_size / "
                                 "aggregate_best_family_size")
        return self


class SpecModel(_Strict):
    experiment: ExperimentModel
    settings: dict[str, Any] = {}
    matrix: dict[str, Any] = {}
    profiles: dict[str, dict[str, Any]] = {}
    analysis: list[AnalysisModel] = []

    @field_validator("analysis", mode="before")
    @classmethod
    def _one_or_many(cls, value: Any) -> Any:
        return [value] if isinstance(value, dict) else value


# ----------------------------------------------------------------------------- task schemas


@dataclass(frozen=True)
class ConfigSchema:
    """How the spec layer checks and canonicalises one task kind's job config."""

    validate: Callable[[dict], dict]  # raises Problem; returns the canonical config
    shorthands: Mapping[str, Callable[[str], dict]] = field(default_factory=dict)
    cost: Callable[[dict], float] | None = None  # for `hebbx plan`; None: 1 per job
    references: bool = False  # may its controller be "best:..." / "run:..."?
    cost_unit: str = "cost units"


@dataclass(frozen=True)
class ReferenceSource:
    """Where an experiment kind keeps genomes: table, fitness column, genome column."""

    table: str
    fitness: str
    genome: str


CONFIG_SCHEMAS: dict[str, ConfigSchema] = {}
REFERENCE_SOURCES: dict[str, ReferenceSource] = {
    "evolve": ReferenceSource("generations", "best", "best_genome"),
}


def _options(ann: str) -> list[str]:
    depth, parts, cur = 0, [], ""
    for ch in ann.replace(" ", ""):
        depth += ch == "["
        depth -= ch == "]"
        if ch == "|" and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    return parts + [cur]


def _conform(ann: str, value: Any) -> tuple[bool, Any]:
    """Does ``value`` fit the annotation? Returns (ok, value with ints widened to floats)."""
    for opt in _options(ann):
        if opt == "None" and value is None:
            return True, None
        if opt == "bool" and isinstance(value, bool):
            return True, value
        if isinstance(value, bool):
            continue
        if opt == "float" and isinstance(value, int | float):
            return math.isfinite(value), float(value)
        if opt == "int" and isinstance(value, int):
            return True, value
        if opt == "str" and isinstance(value, str):
            return True, value
        if opt.startswith("tuple[") and isinstance(value, list | tuple):
            inner = opt[len("tuple["):-1]
            elems = ([inner[:-4]] * len(value) if inner.endswith(",...")
                     else _options(inner.replace(",", "|")))
            if len(elems) != len(value):
                continue
            pairs = [_conform(e, v) for e, v in zip(elems, value, strict=True)]
            if all(ok for ok, _ in pairs):
                return True, [v for _, v in pairs]
    return False, value


def _typed_options(options: dict, fields: dict[str, str], key: tuple = ()) -> dict:
    out = {}
    for name, value in options.items():
        if name in fields:
            ok, value = _conform(fields[name], value)
            if not ok:
                raise Problem(key + (name,), f"expected {fields[name]}, got {_short(value)}")
        out[name] = value
    return out


def _message_key(message: str, fields: Sequence[str]) -> tuple[tuple, str]:
    """'trial_s: must be > 0' -> (('trial_s',), 'must be > 0') when it names a field."""
    head, sep, rest = message.partition(": ")
    return ((head,), rest) if sep and head in fields else ((), message)


def _check_controller(value: Any, allow_ref: bool) -> dict:
    from hebbx.control import KINDS, make_controller
    from hebbx.control.registry import Controller

    if not isinstance(value, dict):
        raise Problem((), "must be a controller kind name or a table with `kind`")
    table_ref = value.get("switch_probs")
    if isinstance(table_ref, str):  # 'from:ratios', resolved against the store at plan time
        if not allow_ref:
            raise Problem(("switch_probs",), "a switch table reference is only allowed in "
                                              "retest specs")
        try:
            switching.parse(table_ref)
        except switching.SwitchTableError as exc:
            raise Problem(("switch_probs",), str(exc)) from None
        checked = _check_controller({k: v for k, v in value.items() if k != "switch_probs"},
                                    allow_ref)
        return {**checked, "switch_probs": table_ref}
    if "ref" in value:
        if not allow_ref:
            raise Problem(("ref",), "controller references are only allowed in retest specs")
        if "kind" in value:
            raise Problem(("kind",), "give either `kind` or `ref`, not both")
        if not isinstance(value["ref"], str):
            raise Problem(("ref",), "must be a string like 'best:evolution/hebbian'")
        parse_reference(value["ref"])
        return dict(value)
    kind = value.get("kind")
    if kind is None:
        raise Problem(("kind",), "required key is missing")
    if not isinstance(kind, str) or kind not in KINDS:
        raise Problem(("kind",), f"unknown controller kind {_short(kind)} "
                                  f"(known: {', '.join(sorted(KINDS))})")
    fields = {f.name: str(f.type) for f in dataclasses.fields(Controller) if f.name != "kind"}
    options = _typed_options({k: v for k, v in value.items() if k != "kind"}, fields)
    try:
        make_controller(kind, **options)
    except TypeError as exc:
        bad = re.search(r"unexpected keyword argument '(\w+)'", str(exc))
        if bad:
            raise Problem((bad.group(1),), f"unknown option for controller kind {kind!r}") \
                from None
        raise Problem((), f"{kind}: {exc}") from None
    except ValueError as exc:
        key, msg = _message_key(str(exc), list(fields) + ["depth", "width", "hidden", "preset"])
        raise Problem(key, msg) from None
    return {"kind": kind, **options}


def _controller_genome_size(controller: dict) -> int:
    from hebbx.control import make_controller

    options = {k: v for k, v in controller.items() if k != "kind"
               and not (k == "switch_probs" and isinstance(v, str))}  # a table, not yet read
    return make_controller(controller["kind"], **options).genome_size


def _check_world(value: Any) -> dict:
    from hebbx.sim import ARENAS, WorldConfig, preset
    from hebbx.sim.config import WORLD_PRESETS

    if not isinstance(value, dict):
        raise Problem((), "must be an arena name or a table with `arena`")
    arena = value.get("arena", "circular")
    if not isinstance(arena, str) or arena not in ARENAS:
        raise Problem(("arena",), f"unknown arena {_short(arena)} (known: {', '.join(ARENAS)})")
    world_preset = value.get("preset", "paper-text")
    if not isinstance(world_preset, str) or world_preset not in WORLD_PRESETS:
        raise Problem(("preset",), f"unknown preset {_short(world_preset)} "
                                    f"(known: {', '.join(WORLD_PRESETS)})")
    fields = {f.name: str(f.type) for f in dataclasses.fields(WorldConfig)}
    overrides = {k: v for k, v in value.items() if k not in ("arena", "preset")}
    for name in overrides:
        if name not in fields:
            raise Problem((name,), "not a WorldConfig field (see hebbx.sim.WorldConfig)")
    overrides = _typed_options(overrides, fields)
    try:
        world = preset(arena, world_preset, **overrides)
    except (TypeError, ValueError) as exc:
        key, msg = _message_key(str(exc).split("; ")[0], list(fields))
        raise Problem(key, msg) from None
    if (problem := world_problem(world)) is not None:
        raise Problem(("trial_s",), problem)
    named = {"arena": arena} if "preset" not in value else {"arena": arena,
                                                            "preset": world_preset}
    return {**named, **overrides}


def world_problem(world: Any) -> str | None:
    """Why a WorldConfig cannot make a trial (infinite, or shorter than one step), or None."""
    if not math.isfinite(world.trial_s) or not math.isfinite(world.dt):
        return f"must be a finite number of seconds, got {world.trial_s}"
    if world.n_steps < 1:
        return f"{world.trial_s} s is shorter than one control step ({world.dt} s)"
    return None


def _n_steps(world: dict) -> int:
    from hebbx.tasks.swarm import world_from

    return world_from(world).n_steps


def _nested(key: str, check: Callable[[Any], dict], value: Any) -> dict:
    try:
        return check(value)
    except Problem as p:
        raise Problem((key, *p.key), p.message) from None


class _EvolveModel(_Strict):
    controller: dict[str, Any]
    world: dict[str, Any] = {"arena": "circular"}
    swarm_size: int = Field(20, ge=1)
    repeats: int = Field(3, ge=1)
    population: int = Field(30, ge=2)
    generations: int = Field(100, ge=1)
    sigma0: float = Field(1.0, gt=0, allow_inf_nan=False)
    separable: bool = False  # diagonal CMA-ES, for genomes of thousands of dimensions


class _RetestModel(_Strict):
    controller: dict[str, Any]
    genome: list[float] | None = None
    world: dict[str, Any] = {"arena": "circular"}
    swarm_size: int = Field(20, ge=1)
    repetitions: int = Field(60, ge=1)


def _validate_evolve(config: dict) -> dict:
    try:
        out = _EvolveModel.model_validate(config).model_dump()
    except ValidationError as exc:
        raise _from_pydantic(exc) from None
    out["controller"] = _nested("controller", lambda v: _check_controller(v, False),
                                out["controller"])
    out["world"] = _nested("world", _check_world, out["world"])
    return out


def _validate_retest(config: dict) -> dict:
    try:
        out = _RetestModel.model_validate(config).model_dump()
    except ValidationError as exc:
        raise _from_pydantic(exc) from None
    out["controller"] = _nested("controller", lambda v: _check_controller(v, True),
                                out["controller"])
    out["world"] = _nested("world", _check_world, out["world"])
    genome = out["genome"]
    if "ref" in out["controller"]:
        if genome is not None:
            raise Problem(("genome",), "give either a genome or a controller reference")
        del out["genome"]
        return out
    if genome is None:
        raise Problem(("genome",), "required with an explicit controller (or use a "
                                    "reference such as controller = 'best:evolution/hebbian')")
    if not all(math.isfinite(g) for g in genome):
        raise Problem(("genome",), "has non-finite values")
    size = _controller_genome_size(out["controller"])
    if len(genome) != size:
        raise Problem(("genome",), f"has {len(genome)} values; controller "
                                    f"{out['controller']['kind']} needs {size}")
    out["genome"] = [float(g) for g in genome]
    return out


def _controller_shorthand(text: str) -> dict:
    return {"ref": text} if text.startswith(("best:", "run:")) else {"kind": text}


_SHORTHANDS = {"controller": _controller_shorthand, "world": lambda text: {"arena": text}}

CONFIG_SCHEMAS["evolve"] = ConfigSchema(
    _validate_evolve, _SHORTHANDS,
    cost=lambda c: float(c["population"] * c["generations"] * c["repeats"] * c["swarm_size"]
                         * _n_steps(c["world"])), cost_unit="robot-steps")
CONFIG_SCHEMAS["retest"] = ConfigSchema(
    _validate_retest, _SHORTHANDS,
    cost=lambda c: float(c["repetitions"] * c["swarm_size"] * _n_steps(c["world"])),
    references=True, cost_unit="robot-steps")


def _validate_plain(config: dict) -> dict:
    try:
        return json.loads(canonical_json(config))
    except (TypeError, ValueError) as exc:
        raise Problem((), f"not JSON-able: {exc}") from None


_PLAIN = ConfigSchema(_validate_plain)


def schema_for(kind: str) -> ConfigSchema:
    return CONFIG_SCHEMAS.get(kind, _PLAIN)


# ----------------------------------------------------------------------------- references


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
        raise Problem(("ref",), f"bad reference {text!r}: use 'best:EXPERIMENT/LABEL...' "
                                 "or 'run:EXPERIMENT/LABEL.../RUN'")
    if mode == "best":
        return Reference(text, "best", parts[0], tuple(parts[1:]), None)
    if len(parts) < 2 or not parts[-1].isdigit():
        raise Problem(("ref",), f"bad reference {text!r}: 'run:' ends with a run number")
    return Reference(text, "run", parts[0], tuple(parts[1:-1]), int(parts[-1]))


def resolve_reference(ref: Reference, profile: str, store: Store) -> tuple[dict, list, dict]:
    """-> (controller config, genome, source record). Raises Problem if missing/unfinished."""
    where = f"reference {ref.text!r} (profile {profile!r}, store {store.root})"
    manifest = store.read_plan(ref.experiment, profile)
    if manifest is None:
        raise Problem((), f"{where}: experiment {ref.experiment!r} has no results; run its "
                           "spec first with the same profile")
    source = REFERENCE_SOURCES.get(manifest["kind"])
    if source is None:
        raise Problem((), f"{where}: kind {manifest['kind']!r} stores no genomes")
    labelled = [a["name"] for a in manifest["axes"] if not a["replicate"]]
    if len(ref.labels) > len(labelled):
        raise Problem((), f"{where}: {len(ref.labels)} labels given but the experiment has "
                           f"{len(labelled)} axes ({', '.join(labelled) or 'none'})")
    has_run = any(a["replicate"] for a in manifest["axes"])
    if ref.run is not None and not has_run:
        raise Problem((), f"{where}: experiment {ref.experiment!r} has no run axis")
    wanted = dict(zip(labelled, ref.labels, strict=False))  # a prefix of the axes
    matching = [j for j in manifest["jobs"]
                if all(j["point"].get(a) == lab for a, lab in wanted.items())
                and (ref.run is None or j["point"].get(REPLICATE_AXIS) == str(ref.run))]
    if not matching:
        known = sorted({"/".join(j["point"][a] for a in labelled) for j in manifest["jobs"]})
        raise Problem((), f"{where}: no job matches (known: {', '.join(known)})")
    done = store.completed(ref.experiment, profile)
    missing = [j for j in matching if j["id"] not in done]
    if missing:
        raise Problem((), f"{where}: {len(missing)} of {len(matching)} matching jobs are not "
                           "finished; run that experiment to completion first")
    order = {j["id"]: i for i, j in enumerate(matching)}
    table = store.read_table(ref.experiment, profile, source.table, job_ids=list(order))
    if table is None or table.num_rows == 0:
        raise Problem((), f"{where}: table {source.table!r} is empty or unreadable")
    rows = table.select([c for c in ("job_id", "generation", source.fitness, source.genome)
                         if c in table.column_names]).to_pylist()
    rows = [r for r in rows if r.get(source.fitness) is not None and r.get(source.genome)]
    if not rows:
        raise Problem((), f"{where}: no stored genome in {source.table!r}")
    # Best fitness; ties go to the earliest job in plan order, then the earliest row.
    best = max(enumerate(rows), key=lambda ir: (ir[1][source.fitness],
                                               -order[ir[1]["job_id"]], -ir[0]))[1]
    job = next(j for j in matching if j["id"] == best["job_id"])
    record = {"ref": ref.text, "experiment": ref.experiment, "profile": profile,
              "job_id": best["job_id"], "point": job["point"],
              "fitness": float(best[source.fitness])}
    if "generation" in best:
        record["generation"] = best["generation"]
    return dict(job["config"]["controller"]), [float(g) for g in best[source.genome]], record


# ----------------------------------------------------------------------------- spec + plan


@dataclass(frozen=True)
class Axis:
    name: str  # a dotted config path, or "run"
    values: tuple[Any, ...]
    labels: tuple[str, ...]
    origin: str  # "matrix" or "profiles.<name>.matrix", for error keys

    @property
    def replicate(self) -> bool:
        return self.name == REPLICATE_AXIS

    @property
    def variant(self) -> bool:
        return self.name == VARIANT_AXIS

    @property
    def path(self) -> tuple[str, ...]:
        return tuple(self.name.split("."))

    def settings_of(self, value: Any) -> list[tuple[tuple[str, ...], Any]]:
        """(config path, value) pairs that one value of this axis sets."""
        if self.variant:
            return [(tuple(k.split(".")), v) for k, v in value.items()]
        return [(self.path, value)]


@dataclass(frozen=True)
class Spec:
    path: Path
    name: str
    kind: str
    seed: int
    description: str
    plugins: tuple[str, ...]
    settings: dict
    matrix: dict
    profiles: dict[str, dict]
    analyses: tuple[AnalysisModel, ...]
    spec_hash: str
    timeout_s: float | None = None  # per job; not part of any job id

    @property
    def profile_names(self) -> tuple[str, ...]:
        return (DEFAULT_PROFILE, *self.profiles)

    def error(self, key: str, problem: str) -> SpecError:
        return SpecError(self.path, key, problem)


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
    jobs: tuple[Job, ...]

    def manifest(self) -> dict:
        """What the store keeps in plan.json: enough to list, reference and analyse."""
        return {
            "experiment": self.spec.name, "profile": self.profile, "kind": self.spec.kind,
            "schema_version": SCHEMA_VERSION, "spec_path": str(self.spec.path),
            "spec_hash": self.spec.spec_hash, "seed": self.spec.seed,
            "axes": [{"name": a.name, "labels": list(a.labels), "replicate": a.replicate}
                     for a in self.axes],
            "analysis": [a.model_dump() for a in self.spec.analyses],
            "jobs": [{"id": j.id, "index": j.index, "position": list(j.position),
                      "point": j.labels, "config": j.config} for j in self.jobs],
        }

    def resolved_only(self) -> tuple[Plan, int]:
        """This plan without the jobs whose references do not resolve yet (strict=False
        plans give them an empty id), and how many those were."""
        jobs = tuple(j for j in self.jobs if j.id)
        return dataclasses.replace(self, jobs=jobs), len(self.jobs) - len(jobs)

    def cost(self, job: Job) -> float:
        fn = schema_for(job.kind).cost
        return fn(job.config) if fn is not None else 1.0

    @property
    def cost_unit(self) -> str:
        schema = schema_for(self.spec.kind)
        return schema.cost_unit if schema.cost is not None else "jobs"


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False,
                      ensure_ascii=True)


def job_id(kind: str, config: Mapping[str, Any], entropy: int,
           spawn_key: Sequence[int]) -> str:
    """Content address of a job: its kind, canonical config, seed and the store schema."""
    identity = {"schema": SCHEMA_VERSION, "kind": kind, "config": config,
                "seed": {"entropy": entropy, "spawn_key": list(spawn_key)}}
    return hashlib.sha256(canonical_json(identity).encode()).hexdigest()[:20]


def env_plugins() -> tuple[str, ...]:
    return tuple(p.strip() for p in os.environ.get(PLUGINS_ENV, "").split(",") if p.strip())


def import_plugins(names: Sequence[str]) -> None:
    for name in names:
        importlib.import_module(name)


def known_kinds() -> set[str]:
    from hebbx.tasks import TASKS

    return set(TASKS) | set(CONFIG_SCHEMAS)


def _task_available(kind: str) -> bool:
    from hebbx.tasks import TASKS, get_task

    if kind in TASKS or kind in CONFIG_SCHEMAS:
        return True
    try:
        get_task(kind)
    except Exception:  # the real task modules may not import yet; then the kind is unknown
        return False
    return True


def _merge(base: Any, over: Any) -> Any:
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for k, v in over.items():
            out[k] = _merge(base.get(k), v) if k in base else copy.deepcopy(v)
        return out
    return copy.deepcopy(over)


def _expand_shorthands(table: dict, shorthands: Mapping[str, Callable[[str], dict]]) -> dict:
    return {k: (shorthands[k](v) if k in shorthands and isinstance(v, str) else v)
            for k, v in table.items()}


def _label_of(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, int | float) and not isinstance(value, bool):
        return str(value)
    return json.dumps(value, separators=(",", ":"))


def _axis(name: str, raw: Any, origin: str, schema: ConfigSchema) -> Axis:
    key = (*origin.split("."), name)
    if name == REPLICATE_AXIS:
        if isinstance(raw, int) and not isinstance(raw, bool):
            if raw < 1:
                raise Problem(key, f"must be >= 1 (got {raw})")
            raw = list(range(raw))
        if (not isinstance(raw, list) or not raw
                or not all(isinstance(r, int) and not isinstance(r, bool) and r >= 0
                           for r in raw)):
            raise Problem(key, "must be a count (run = 10) or a list of run numbers >= 0")
        if len(set(raw)) != len(raw):
            raise Problem(key, "has repeated run numbers")
        return Axis(name, tuple(raw), tuple(str(r) for r in raw), origin)
    if name == VARIANT_AXIS:
        return _variant_axis(raw, key, origin)
    if not all(_SEGMENT.match(seg) for seg in name.split(".")):
        raise Problem(key, "an axis is a dotted settings path like swarm_size or world.arena")
    if not isinstance(raw, list) or not raw:
        raise Problem(key, "must be a non-empty list of values")
    top = name.split(".")[0]
    values, labels = [], []
    for i, value in enumerate(raw):
        label = None
        if isinstance(value, dict) and "label" in value:
            label = value["label"]
            if not isinstance(label, str) or not label:
                raise Problem((*key, i, "label"), "must be a non-empty string")
            value = {k: v for k, v in value.items() if k != "label"}
        if "." not in name and top in schema.shorthands and isinstance(value, str):
            expanded = schema.shorthands[top](value)
            if label is None:
                label = parse_ref_label(expanded) or value
            value = expanded
        if label is None:
            if isinstance(value, dict):
                label = parse_ref_label(value) or value.get("kind") or value.get("arena")
                if not isinstance(label, str):
                    raise Problem((*key, i), "a table value needs a `label`")
            else:
                label = _label_of(value)
        if "/" in label:
            raise Problem((*key, i), f"label {label!r} may not contain '/'")
        if label in labels:
            raise Problem((*key, i), f"label {label!r} appears twice on this axis")
        values.append(value)
        labels.append(label)
    return Axis(name, tuple(values), tuple(labels), origin)


def _variant_axis(raw: Any, key: tuple, origin: str) -> Axis:
    if not isinstance(raw, list) or not raw:
        raise Problem(key, "must be a non-empty list of tables {label = ..., "
                            "\"dotted.path\" = value, ...}")
    values, labels = [], []
    for i, value in enumerate(raw):
        if not isinstance(value, dict):
            raise Problem((*key, i), "a variant is a table {label = ..., \"path\" = value}")
        label = value.get("label")
        if not isinstance(label, str) or not label or "/" in label:
            raise Problem((*key, i, "label"), "must be a non-empty string without '/'")
        if label in labels:
            raise Problem((*key, i), f"label {label!r} appears twice on this axis")
        settings = {k: v for k, v in value.items() if k != "label"}
        for path in settings:
            if not all(_SEGMENT.match(seg) for seg in path.split(".")):
                raise Problem((*key, i, path), "a variant key is a dotted settings path")
        values.append(settings)
        labels.append(label)
    return Axis(VARIANT_AXIS, tuple(values), tuple(labels), origin)


def parse_ref_label(value: Any) -> str | None:
    if isinstance(value, dict) and isinstance(value.get("ref"), str):
        try:
            return parse_reference(value["ref"]).label
        except Problem:
            return None
    return None


def _set_path(config: dict, path: tuple[str, ...], value: Any) -> None:
    node = config
    for part in path[:-1]:
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            raise Problem(path, f"cannot set inside {part!r}, which is not a table")
        node = nxt
    last = path[-1]
    node[last] = _merge(node[last], value) if last in node else copy.deepcopy(value)


def _has_path(table: Any, path: Sequence[str | int]) -> bool:
    for part in path:
        if not isinstance(table, dict) or part not in table:
            return False
        table = table[part]
    return True


@dataclass(frozen=True)
class _Draft:
    index: int
    position: tuple[int, ...]
    point: tuple[tuple[str, str], ...]
    values: tuple[Any, ...]
    config: dict


def _origin(key: tuple, draft: _Draft, axes: Sequence[Axis], profile: str,
            overrides: dict) -> str:
    """Which spec key a problem at config path ``key`` came from."""
    for axis, pos, value in zip(axes, draft.position, draft.values, strict=True):
        if axis.replicate:
            continue
        for p, v in axis.settings_of(value):
            inside = key[len(p):]
            if key[:len(p)] == p and (not inside or _has_path(v, inside)):
                where = (axis.name, pos, ".".join(p)) if axis.variant else (axis.name, pos)
                return format_key((*axis.origin.split("."), *where, *inside))
    for n in range(len(key), 0, -1):
        if _has_path(overrides, key[:n]):
            return format_key(("profiles", profile, *key))
    return format_key(("settings", *key))


class _Expanded:
    def __init__(self, axes: tuple[Axis, ...], drafts: list[_Draft], overrides: dict) -> None:
        self.axes, self.drafts, self.overrides = axes, drafts, overrides


def _expand(spec: Spec, profile: str) -> _Expanded:
    schema = schema_for(spec.kind)
    if profile == DEFAULT_PROFILE:
        overrides, matrix_over, origin = {}, {}, "matrix"
    elif profile in spec.profiles:
        overrides = dict(spec.profiles[profile])
        matrix_over = overrides.pop("matrix", {})
        origin = f"profiles.{profile}.matrix"
        if not isinstance(matrix_over, dict):
            raise spec.error(f"profiles.{profile}.matrix", "must be a table of axes")
        for name in matrix_over:
            if name not in spec.matrix:
                raise spec.error(f"profiles.{profile}.matrix.{name}",
                                 "not an axis of [matrix] (a profile can only re-value axes)")
    else:
        raise spec.error("profile", f"unknown profile {profile!r} (have: "
                                    f"{', '.join(spec.profile_names)})")
    try:
        axes = tuple(_axis(n, matrix_over.get(n, raw), origin if n in matrix_over else "matrix",
                           schema) for n, raw in spec.matrix.items())
    except Problem as p:
        raise spec.error(format_key(p.key), p.message) from None
    base = _merge(_expand_shorthands(spec.settings, schema.shorthands),
                  _expand_shorthands(overrides, schema.shorthands))
    drafts = []
    index_ranges = [range(len(a.values)) for a in axes]
    for index, position in enumerate(itertools.product(*index_ranges)):
        config = copy.deepcopy(base)
        values = tuple(a.values[i] for a, i in zip(axes, position, strict=True))
        point = tuple((a.name, a.labels[i]) for a, i in zip(axes, position, strict=True))
        draft = _Draft(index, tuple(position), point, values, config)
        try:
            for axis, value in zip(axes, values, strict=True):
                if not axis.replicate:
                    for path, v in axis.settings_of(value):
                        _set_path(config, path, v)
            config = schema.validate(config)
        except Problem as p:
            raise spec.error(_origin(p.key, draft, axes, profile, overrides), p.message) \
                from None
        drafts.append(dataclasses.replace(draft, config=config))
    return _Expanded(axes, drafts, overrides)


def load_spec(path: str | os.PathLike[str]) -> Spec:
    """Read and fully validate a spec (every profile), without touching any store."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SpecError(path, "file", exc.strerror or str(exc)) from None
    try:
        raw = tomllib.loads(data.decode("utf-8-sig"))  # a BOM (Windows editors) is fine
    except UnicodeDecodeError:
        raise SpecError(path, "file", "not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(path, "toml", str(exc)) from None
    try:
        model = SpecModel.model_validate(raw)
    except ValidationError as exc:
        p = _from_pydantic(exc)
        raise SpecError(path, format_key(p.key), p.message) from None
    exp = model.experiment
    plugins = tuple(exp.plugins) + env_plugins()
    for i, name in enumerate(plugins):
        try:
            import_plugins([name])
        except Exception as exc:  # any import failure is the spec's problem to report
            key = f"experiment.plugins[{i}]" if i < len(exp.plugins) else PLUGINS_ENV
            raise SpecError(path, key, f"cannot import {name!r}: {exc}") from None
    if not _task_available(exp.kind):
        raise SpecError(path, "experiment.kind", f"unknown task kind {exp.kind!r} "
                                                 f"(known: {', '.join(sorted(known_kinds()))})")
    for name in model.profiles:
        if not re.match(NAME_PATTERN, name) or name == DEFAULT_PROFILE:
            raise SpecError(path, f"profiles.{name}", "profile names are plain words and "
                                                      f"{DEFAULT_PROFILE!r} is the spec itself")
    names = [a.name for a in model.analysis]
    if len(set(names)) != len(names):
        raise SpecError(path, "analysis", "two analyses share a name")
    spec = Spec(path=path, name=exp.name, kind=exp.kind, seed=exp.seed,
                description=exp.description, plugins=plugins, settings=model.settings,
                matrix=model.matrix, profiles=model.profiles, analyses=tuple(model.analysis),
                spec_hash=hashlib.sha256(data).hexdigest(), timeout_s=exp.timeout_s)
    for profile in spec.profile_names:
        _expand(spec, profile)
    return spec


def references(spec: Spec, profile: str) -> set[str]:
    """Experiments this spec's jobs reference (for ordering several specs)."""
    found = set()
    for draft in _expand(spec, profile).drafts:
        ref = draft.config.get("controller", {})
        if isinstance(ref, dict) and "ref" in ref:
            found.add(parse_reference(ref["ref"]).experiment)
        if isinstance(ref, dict) and isinstance(ref.get("switch_probs"), str):
            found.add(switching.parse(ref["switch_probs"]))
    return found


def _resolve_switch_table(config: dict, profile: str, store: Store | None,
                          schema: ConfigSchema) -> tuple[dict, dict | None]:
    """A controller's `switch_probs = "from:EXP"` -> the probabilities and green set derived
    from that ratio experiment's stored trials (hebbx.switching)."""
    ctrl = config.get("controller")
    if not (isinstance(ctrl, dict) and isinstance(ctrl.get("switch_probs"), str)):
        return config, None
    from hebbx.control.registry import Controller

    if store is None:
        raise Problem(("controller", "switch_probs"), "a switch table needs a store")
    thresholds = tuple(ctrl.get("switch_thresholds", Controller.switch_thresholds))
    try:
        probs, green, record = switching.from_store(store, switching.parse(ctrl["switch_probs"]),
                                                    profile, thresholds)
    except switching.SwitchTableError as exc:
        raise Problem(("controller", "switch_probs"), str(exc)) from None
    config = dict(config, controller=dict(ctrl, switch_probs=list(probs), green_set=green))
    return schema.validate(config), record


def build_plan(spec: Spec, profile: str = DEFAULT_PROFILE, store: Store | None = None,
               strict: bool = True) -> Plan:
    """The jobs of ``spec`` in ``profile``, references resolved against ``store``.

    With ``strict=False`` a job whose reference cannot be resolved yet gets an empty id and
    ``sources["unresolved"]`` says why (for `hebbx plan`); `hebbx run` is strict."""
    expanded = _expand(spec, profile)
    schema = schema_for(spec.kind)
    cache: dict[str, tuple[dict, list, dict]] = {}
    jobs = []
    for d in expanded.drafts:
        config, sources = d.config, {}
        ctrl = config.get("controller")
        if schema.references and isinstance(ctrl, dict) and "ref" in ctrl:
            try:
                ref = parse_reference(ctrl["ref"])
                if store is None:
                    raise Problem(("controller",), f"reference {ref.text!r} needs a store")
                if ref.text not in cache:
                    try:
                        cache[ref.text] = resolve_reference(ref, profile, store)
                    except Problem as p:
                        raise Problem(("controller", *p.key), p.message) from None
                controller, genome, record = cache[ref.text]
                overrides = {k: v for k, v in ctrl.items() if k != "ref"}
                config = dict(config, controller=_merge(controller, overrides), genome=genome)
                config = schema.validate(config)
            except Problem as p:
                key = _origin(p.key, d, expanded.axes, profile, expanded.overrides)
                if strict:
                    raise spec.error(key, p.message) from None
                jobs.append(Job(spec.name, profile, spec.kind, d.index, d.position, d.point,
                                config, spec.seed, d.position, "", {"unresolved": p.message}))
                continue
            sources = {"controller": record}
        try:
            config, table_record = _resolve_switch_table(config, profile, store, schema)
        except Problem as p:
            key = _origin(p.key, d, expanded.axes, profile, expanded.overrides)
            if strict:
                raise spec.error(key, p.message) from None
            jobs.append(Job(spec.name, profile, spec.kind, d.index, d.position, d.point,
                            config, spec.seed, d.position, "", {"unresolved": p.message}))
            continue
        if table_record is not None:
            sources = {**sources, "switch_probs": table_record}
        entropy, spawn_key = spec.seed, d.position
        jobs.append(Job(spec.name, profile, spec.kind, d.index, d.position, d.point, config,
                        entropy, spawn_key, job_id(spec.kind, config, entropy, spawn_key),
                        sources))
    return Plan(spec, profile, expanded.axes, tuple(jobs))
