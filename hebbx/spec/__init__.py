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

One module per concern, each importing only the ones above it:

    errors       SpecError, Problem, key formatting, pydantic errors -> one line
    models       the file's tables (pydantic), Axis, Spec
    identity     canonical JSON and the job id
    schemas      task config schemas (declared by the tasks: hebbx.tasks.register), plugins
    references   "best:..." / "run:..." parsed and resolved against a store
    expansion    settings x profile x matrix -> one validated config per job
    load         a spec file -> Spec
    plan         Spec + profile + store -> Plan of Jobs
"""

from hebbx.spec.errors import Problem, SpecError, _Problem, format_key
from hebbx.spec.identity import canonical_json, job_id
from hebbx.spec.load import load_spec
from hebbx.spec.models import (
    DEFAULT_PROFILE,
    NAME_PATTERN,
    REPLICATE_AXIS,
    VARIANT_AXIS,
    AnalysisModel,
    Axis,
    ExperimentModel,
    PoolSourceModel,
    Spec,
    SpecModel,
)
from hebbx.spec.plan import Job, Plan, build_plan, references
from hebbx.spec.references import (
    REFERENCE_SOURCES,
    Reference,
    ReferenceSource,
    parse_ref_label,
    parse_reference,
    resolve_reference,
)
from hebbx.spec.schemas import (
    CONFIG_SCHEMAS,
    PLUGINS_ENV,
    env_plugins,
    import_plugins,
    known_kinds,
    schema_for,
)
from hebbx.store import SCHEMA_VERSION
from hebbx.tasks import ConfigSchema

__all__ = [
    "CONFIG_SCHEMAS",
    "DEFAULT_PROFILE",
    "NAME_PATTERN",
    "PLUGINS_ENV",
    "REFERENCE_SOURCES",
    "REPLICATE_AXIS",
    "SCHEMA_VERSION",
    "VARIANT_AXIS",
    "AnalysisModel",
    "Axis",
    "ConfigSchema",
    "ExperimentModel",
    "Job",
    "Plan",
    "PoolSourceModel",
    "Problem",
    "Reference",
    "ReferenceSource",
    "Spec",
    "SpecError",
    "SpecModel",
    "_Problem",
    "build_plan",
    "canonical_json",
    "env_plugins",
    "format_key",
    "import_plugins",
    "job_id",
    "known_kinds",
    "load_spec",
    "parse_ref_label",
    "parse_reference",
    "references",
    "resolve_reference",
    "schema_for",
]
