"""The spec file's tables as pydantic models (strict: no coercion, unknown keys refused),
and the constants that name its parts. docs/spec-format.md documents every key."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from hebbx.spec.errors import SpecError
from hebbx.store import RESERVED_EXPERIMENTS

REPLICATE_AXIS = "run"  # the one axis that only changes the seed, never the config
# The axis whose values each set several config paths at once (a study's arms): each value
# is a table {label = ..., "dotted.path" = value, ...}.
VARIANT_AXIS = "variant"
DEFAULT_PROFILE = "default"  # the spec as written; other profiles are declared tables
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]*$"


class Strict(BaseModel):
    """Strict pydantic: types as written, no extra keys."""

    model_config = ConfigDict(extra="forbid", strict=True)


class ExperimentModel(Strict):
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


class PoolSourceModel(Strict):
    """One experiment's part of a pooled (cross-experiment) analysis: its conditions become
    columns labelled "EXPERIMENT/LABEL", pooled per method into the aggregate column."""

    experiment: str | None = Field(None, pattern=NAME_PATTERN)  # None: this experiment
    method: str | None = None  # default: the analysis' `method`
    condition: str | None = None  # an axis or column; None: one condition "all"
    conditions: list[str] | None = None  # the condition labels to take (default: all)
    where: dict[str, list[str]] = {}


class AnalysisModel(Strict):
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
                raise ValueError(
                    "family_rule = 'paper' sets m of the aggregate tests: add `aggregate`"
                )
            if (
                self.aggregate_family_size is not None
                or self.aggregate_best_family_size is not None
            ):
                raise ValueError(
                    "family_rule = 'paper' sets m to the number of pooled "
                    "conditions: drop aggregate_family_size / "
                    "aggregate_best_family_size"
                )
        return self


class SpecModel(Strict):
    experiment: ExperimentModel
    settings: dict[str, Any] = {}
    matrix: dict[str, Any] = {}
    profiles: dict[str, dict[str, Any]] = {}
    analysis: list[AnalysisModel] = []

    @field_validator("analysis", mode="before")
    @classmethod
    def _one_or_many(cls, value: Any) -> Any:
        return [value] if isinstance(value, dict) else value


# ----------------------------------------------------------------------------- loaded spec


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

    def __getstate__(self) -> dict:
        # hebbx.spec.expansion.expand keeps its result here ("_expanded"): not pickled
        return {k: v for k, v in self.__dict__.items() if k != "_expanded"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    @functools.cached_property  # read for every stored job's record
    def recorded_path(self) -> str:
        """The spec's path as a store records it (plan.json, each job's metadata, the repair
        hints): relative to the git work tree that holds the file, so that a clone elsewhere
        (or a run from another checkout) names it as `hebbx run` from the repository root
        does; as given when no work tree holds it."""
        resolved = self.path.resolve()
        for folder in resolved.parents:
            if (folder / ".git").exists():  # a directory, or a file in a linked worktree
                return resolved.relative_to(folder).as_posix()
        return str(self.path)

    @property
    def profile_names(self) -> tuple[str, ...]:
        return (DEFAULT_PROFILE, *self.profiles)

    def error(self, key: str, problem: str) -> SpecError:
        return SpecError(self.path, key, problem)
