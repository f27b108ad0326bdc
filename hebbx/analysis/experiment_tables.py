"""The `[[analysis]]` step: a stored experiment's rows -> the statistics behind its tables.

`analysis_data` gathers one analysis' samples (its jobs only; with `pool`, other experiments'
too), `run_analysis` runs its tests (hebbx.stats) and says how to render them
(hebbx.analysis.tables), `table_of` wraps both as an `ExperimentTable` that renders and
writes itself.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from pydantic import ValidationError

from hebbx.analysis.tables import (
    TableFormat,
    TableResult,
    details_to_rich,
    remove_tables,
    to_latex,
    to_markdown,
    to_markdown_details,
    to_rich,
    write_details,
    write_tables,
)
from hebbx.pipeline.experiments import load_specs
from hebbx.spec import AnalysisModel, build_plan
from hebbx.stats import analyse_family, analyse_grid
from hebbx.store import PlanJobs, Store, job_runs, runs_to_rows
from hebbx.store.damage import left_out_note


class AnalysisError(ValueError):
    """A table that cannot be computed from what is stored (one line, naming the analysis)."""


class NothingStored(AnalysisError):
    """An analysis whose table has no rows at this profile yet (its jobs have not run)."""


class UnknownExperiment(LookupError):
    """A target that is neither a spec file nor an experiment stored in the profile."""


def manifest_for(target: str | Path, profile: str, store: Store) -> dict:
    """A spec path -> its current plan; an experiment name -> the plan stored with it.
    A spec whose references resolve only in part (a study half run) -> the plan of the
    jobs that resolve, with "unresolved": {why: number of jobs}. Raises SpecError for a bad
    spec or one none of whose references resolve, UnknownExperiment for a name the store
    lacks."""
    path = Path(target)
    if str(target).endswith(".toml") or path.is_file():
        spec = load_specs([path], profile)[0]
        plan = build_plan(spec, profile, store, strict=False)
        resolved, waiting = plan.resolved_only()
        if not resolved.jobs:
            build_plan(spec, profile, store)  # raises the SpecError naming the reference
        manifest = resolved.columns_manifest()
        if waiting:
            why = [j.sources["unresolved"] for j in plan.jobs if not j.id]
            manifest["unresolved"] = dict(Counter(why))
        return manifest
    manifest = store.read_plan(str(target), profile, configs=False)
    if manifest is None:
        raise UnknownExperiment(
            f"{store.root}: {target}: no such experiment in profile "
            f"{profile!r} (run its spec first, or pass the spec file)"
        )
    return manifest


_REDUCERS = {
    "last": lambda v: v[-1],
    "max": max,
    "min": min,
    "mean": lambda v: sum(v) / len(v),
    "median": lambda v: (
        sorted(v)[len(v) // 2]
        if len(v) % 2
        else (sorted(v)[len(v) // 2 - 1] + sorted(v)[len(v) // 2]) / 2
    ),
}


_RUN_SUFFIX = re.compile(r"^(?P<method>.+)\.(?P<run>\d+)$")


def _source_values(
    store,
    manifest: dict,
    analysis: dict,
    where: str,
    keys: tuple[str, str],
    sources: Sequence[str | None],
    wanted: dict[str, list[str]],
):
    """One experiment's stored rows -> ({(job_id, label0, label1): values}, jobs kept).
    A null value is refused like NaN."""
    exp, prof = manifest["experiment"], manifest["profile"]
    jobs = {j["id"]: j for j in manifest["jobs"]}
    axes = [a["name"] for a in manifest["axes"]]
    for axis in wanted:
        if axis not in axes:
            raise AnalysisError(f"{where}: where.{axis}: not a matrix axis ({', '.join(axes)})")
    keep = {
        i: j
        for i, j in jobs.items()
        if all(j["point"][a] in allowed for a, allowed in wanted.items())
    }
    table = store.read_table(exp, prof, analysis["table"], job_ids=list(keep))
    if table is None:
        raise NothingStored(f"{where}: no stored rows in table {analysis['table']!r} yet")
    if analysis["value"] not in table.column_names:
        raise AnalysisError(
            f"{where}: value: table {analysis['table']!r} has no column "
            f"{analysis['value']!r} ({', '.join(table.column_names)})"
        )
    for key, src in zip(keys, sources, strict=True):
        if src is not None and src not in axes and src not in table.column_names:
            raise AnalysisError(
                f"{where}: {key}: {src!r} is neither a matrix axis "
                f"({', '.join(axes)}) nor a column of {analysis['table']!r}"
            )
    column = table.column(analysis["value"])
    numeric = pa.types.is_floating(column.type) or pa.types.is_integer(column.type)
    if numeric and column.null_count == 0 and all(s is None or s in axes for s in sources):
        return _job_values(table, analysis["value"], keep, sources), keep
    return _row_values(table, analysis, where, keep, axes, sources), keep


def _row_values(table, analysis: dict, where: str, keep, axes, sources):
    """`_source_values`' groups, row by row: {(job_id, label0, label1): values}."""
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
        raise AnalysisError(
            f"{where}: {sum(nulls.values())} null value(s) in column "
            f"{analysis['value']!r} of table {analysis['table']!r} (jobs: "
            f"{shown}{', ...' if len(nulls) > 3 else ''}); refused like NaN"
        )
    return groups


def _job_values(
    table, value: str, keep: dict[str, dict], sources: Sequence[str | None]
) -> dict[tuple[str, str, str], np.ndarray]:
    """`_source_values`' groups when both labels are axes (or "all") and no value is null:
    one group per job, its values in row order, grouped column-wise (the rows need not be
    contiguous per job). Each value is the float64 of the stored one, as ``float()`` gives."""
    ids = pc.dictionary_encode(table.column("job_id").combine_chunks())
    codes = ids.indices.to_numpy(zero_copy_only=False)
    order = np.argsort(codes, kind="stable")
    bounds = np.flatnonzero(np.diff(codes[order])) + 1
    numbers = table.column(value).to_numpy().astype(np.float64)[order]
    firsts = codes[order][np.concatenate(([0], bounds))] if len(codes) else []
    names = ids.dictionary.to_pylist()
    groups: dict[tuple[str, str, str], list[float]] = {}
    for code, chunk in zip(firsts, np.split(numbers, bounds) if len(codes) else [], strict=True):
        job_id = names[code]
        point = keep[job_id]["point"]
        a, b = ("all" if src is None else point[src] for src in sources)
        groups[(job_id, a, b)] = chunk  # float64, the floats float() gives
    return groups


def analysis_data(store, manifest: dict, analysis: dict) -> tuple[dict[str, list], list[str]]:
    """`analysis_segments` as long-form columns {"method"/"row", "condition"/"col",
    "value"}, plus the notes."""
    keys = ("row", "col") if analysis["type"] == "grid" else ("method", "condition")
    segments, notes = analysis_segments(store, manifest, analysis)
    out: dict[str, list] = {keys[0]: [], keys[1]: [], "value": []}
    for a, b, kept in segments:
        out[keys[0]].extend([a] * len(kept))
        out[keys[1]].extend([b] * len(kept))
        out["value"].extend(kept.tolist() if isinstance(kept, np.ndarray) else kept)
    return out, notes


def analysis_grouped(store, manifest: dict, analysis: dict) -> tuple[dict | None, list[str]]:
    """`analysis_segments` grouped as hebbx.stats.group_values groups `analysis_data`'s
    columns ({condition: {method: values}}, {row: {col: values}} for a grid; first-seen
    order, values in row order), one segment at a time instead of row by row; None when
    nothing is stored (group_values then says so on the long form)."""
    grid = analysis["type"] == "grid"
    fast = _grouped_by_columns(store, manifest, analysis)
    if fast is not None:
        return fast
    segments, notes = analysis_segments(store, manifest, analysis)
    grouped: dict[str, dict[str, list[np.ndarray]]] = {}
    for a, b, kept in segments:
        outer, inner = (a, b) if grid else (b, a)
        grouped.setdefault(outer, {}).setdefault(inner, []).append(np.asarray(kept, dtype=float))
    out = {g: {k: np.concatenate(v) for k, v in inner.items()} for g, inner in grouped.items()}
    return (out or None), notes


def _grouped_by_columns(
    store, manifest: dict, analysis: dict
) -> tuple[dict | None, list[str]] | None:
    """analysis_grouped for the common case, column-wise over the whole table (no Python
    per job or per row): one experiment, per-row values (no per_job reduction, not by run),
    both labels matrix axes (or none), a numeric value without nulls. None otherwise (then
    the segments are made job by job). The same groups in the same order, the same values:
    jobs in plan order (as analysis_segments sorts them), each job's rows in row order."""
    grid = analysis["type"] == "grid"
    keys = ("row", "col") if grid else ("method", "condition")
    sources = [analysis[k] for k in keys]
    axes = [a["name"] for a in manifest["axes"]]
    if (
        analysis["pool"] is not None
        or analysis["unit"] == "run"
        or analysis["per_job"] in _REDUCERS
        or any(src is not None and src not in axes for src in sources)
        or any(axis not in axes for axis in analysis["where"])
    ):
        return None
    exp, prof = manifest["experiment"], manifest["profile"]
    where = f"{exp}[{prof}] analysis {analysis['name']!r}"
    jobs = manifest["jobs"]
    if not jobs:
        return None
    if isinstance(jobs, PlanJobs):  # the columns as they were read
        ids, index, position_lists = jobs.ids, jobs.index, jobs.positions
    else:
        ids = [j["id"] for j in jobs]
        index = [j["index"] for j in jobs]
        position_lists = [j["position"] for j in jobs]
    positions = np.array(position_lists, np.int64).reshape(len(jobs), len(axes))
    order = np.array(index, np.int64)
    keep = np.ones(len(jobs), bool)
    for axis, allowed in analysis["where"].items():
        k = axes.index(axis)
        labels = manifest["axes"][k]["labels"]
        ok = np.array([lab in allowed for lab in labels], bool)
        keep &= ok[positions[:, k]]
    table = store.read_table(
        exp,
        prof,
        analysis["table"],
        job_ids=None if keep.all() else [i for i, k in zip(ids, keep, strict=True) if k],
        ordered=False,
        columns=[analysis["value"]],
        dictionary_ids=True,
    )
    if table is None:
        raise NothingStored(f"{where}: no stored rows in table {analysis['table']!r} yet")
    if analysis["value"] not in table.column_names:
        return None  # analysis_segments words the error
    column = table.column(analysis["value"])
    numeric = pa.types.is_floating(column.type) or pa.types.is_integer(column.type)
    if not numeric or column.null_count:
        return None
    # A job's rows come in runs (together, in order): each run -> its job's place in
    # `jobs` (rows of jobs not kept were not read) and its group (the job's labels); the
    # runs in plan order, stably, then by group, stably: each group's rows come out in the
    # order a stable sort of every row by plan order puts them, sorting only runs.
    starts, lengths, run_ids = job_runs(table.column("job_id"))
    run_job = pc.index_in(run_ids, value_set=pa.array(ids, pa.string()))
    run_job = run_job.to_numpy(zero_copy_only=False).astype(np.int64)
    del run_ids
    label_codes = []
    for src in sources:
        if src is None:
            label_codes.append((np.zeros(len(jobs), np.int64), ["all"]))
        else:
            k = axes.index(src)
            label_codes.append((positions[:, k], manifest["axes"][k]["labels"]))
    (a_codes, a_labels), (b_codes, b_labels) = label_codes
    job_pair = a_codes * len(b_labels) + b_codes  # per job of the plan
    runs = np.argsort(order[run_job], kind="stable")  # plan order
    pair = job_pair[run_job[runs]]  # per run, in plan order
    codes = len(a_labels) * len(b_labels)
    present = np.flatnonzero(np.bincount(pair, minlength=codes))
    first = np.full(codes, len(pair))
    np.minimum.at(first, pair, np.arange(len(pair)))  # where each group is first seen
    by_pair = np.argsort(pair, kind="stable")
    grouped_runs = runs[by_pair]
    values = np.asarray(column.to_numpy(), dtype=np.float64)
    del table, column
    values = values[runs_to_rows(starts, lengths, grouped_runs)]
    ends = np.cumsum(lengths[grouped_runs])  # row bounds of each group's runs
    bounds = np.searchsorted(pair[by_pair], present)
    row_lo = np.concatenate(([0], ends))[bounds]
    row_hi = np.append(row_lo[1:], len(values))
    out: dict[str, dict[str, np.ndarray]] = {}
    for k in np.argsort(first[present], kind="stable"):  # first seen, in plan order
        code = present[k]
        a, b = a_labels[code // len(b_labels)], b_labels[code % len(b_labels)]
        outer, inner = (a, b) if grid else (b, a)
        out.setdefault(outer, {})[inner] = values[row_lo[k] : row_hi[k]]
    notes = []
    stored, expected = len(np.unique(run_job)), int(keep.sum())
    if stored != expected:
        notes.append(f"{where}: only {stored} of {expected} jobs are stored; the table is partial")
    return (out or None), notes


def analysis_segments(
    store, manifest: dict, analysis: dict
) -> tuple[list[tuple[str, str, list[float] | np.ndarray]], list[str]]:
    """One analysis' samples as (method/row, condition/col, values) segments in plan order:
    a job's values (a float64 array or a list of floats) or their reduction; the long
    form's rows in runs. From the store rows of the jobs in ``manifest`` only (and, with
    ``pool``, of the other experiments it names, stored in the same profile); plus notes
    (missing jobs)."""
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
            other = manifest if name == exp else store.read_plan(name, prof, configs=False)
            at = f"{where}: pool[{i}]"
            if other is None:
                raise AnalysisError(
                    f"{at}: experiment {name!r} has no stored plan in profile "
                    f"{prof!r} (run its spec first)"
                )
            parts.append(
                (
                    other,
                    f"{name}/",
                    [entry["method"] or analysis["method"], entry["condition"]],
                    entry["where"],
                    entry["conditions"],
                    at,
                )
            )
    reduce = _REDUCERS.get(analysis["per_job"])
    if by_run and reduce is None:
        reduce = _REDUCERS["mean"]
    out: list[tuple[str, str, list[float] | np.ndarray]] = []  # (method/row, condition/col, values)
    notes: list[str] = []
    for part_manifest, prefix, sources, wanted, conditions, at in parts:
        groups, keep = _source_values(store, part_manifest, analysis, at, keys, sources, wanted)
        if conditions is not None:
            seen = {b for _j, _a, b in groups}
            missing = [c for c in conditions if c not in seen]
            if missing:
                raise AnalysisError(
                    f"{at}: conditions {', '.join(missing)} not in the data "
                    f"({', '.join(sorted(seen))})"
                )
            groups = {k: v for k, v in groups.items() if k[2] in conditions}
        strip = by_run and not any(a["replicate"] for a in part_manifest["axes"])
        runs: dict[str, list[str]] = {}
        # Plan order, so that rows and columns come out in the order of the matrix axes.
        for (_job, a, b), values in sorted(groups.items(), key=lambda kv: keep[kv[0][0]]["index"]):
            if strip:
                match = _RUN_SUFFIX.match(a)
                if match is None:
                    raise AnalysisError(
                        f"{at}: unit = 'run': method label {a!r} has no run "
                        "suffix ('.N', as a 'run:EXP/LABEL/N' reference "
                        "gives) and the experiment has no run axis"
                    )
                if a not in runs.setdefault(match["method"], []):
                    runs[match["method"]].append(a)
                a = match["method"]
            if reduce is not None and isinstance(values, np.ndarray):
                values = values.tolist()  # the reducers are Python's (summation order)
            out.append((a, prefix + b, values if reduce is None else [reduce(values)]))
        if runs:
            notes.append(
                f"{at}: unit = run: "
                + "; ".join(f"{m} = {', '.join(labels)}" for m, labels in runs.items())
            )
        stored = len({j for j, _, _ in groups})
        axes = {a["name"] for a in part_manifest["axes"]}
        expected = (
            len(keep)
            if conditions is None or sources[1] not in axes
            else len([j for j in keep.values() if j["point"][sources[1]] in conditions])
        )
        if stored != expected:
            notes.append(f"{at}: only {stored} of {expected} jobs are stored; the table is partial")
    return out, notes


def _normalised(analysis: dict) -> dict:
    """A stored [[analysis]] (perhaps written by an older hebbx) with every key filled in."""
    try:
        return AnalysisModel.model_validate(analysis).model_dump()
    except ValidationError as exc:
        raise AnalysisError(
            f"analysis {analysis.get('name')!r}: {exc.errors()[0]['msg']}"
        ) from None


def analysis_cells(store, manifest: dict, analysis: dict) -> tuple[dict | None, list[str]]:
    """A stored [[analysis]]'s samples {condition: {method: values}} (its `where`, `unit` and
    `per_job` applied), plus the notes; None when nothing is stored."""
    return analysis_grouped(store, manifest, _normalised(analysis))


def run_analysis(store, manifest: dict, analysis: dict):
    """-> (TableResult, TableFormat, notes) for one [[analysis]] of a stored experiment."""
    analysis = _normalised(analysis)
    data, notes = analysis_grouped(store, manifest, analysis)
    if data is None:  # nothing stored: the long form (empty), which the tests refuse
        data, notes = analysis_data(store, manifest, analysis)
    name = analysis["title"] or analysis["name"]
    common = dict(
        higher_is_better=analysis["higher_is_better"],
        alpha=analysis["alpha"],
        correction=analysis["correction"],
        confidence=analysis["confidence"],
        alternative=analysis["alternative"],
        test=analysis["test"],
        name=name,
    )
    try:
        if analysis["type"] == "grid":
            result = analyse_grid(
                data,
                row_col="row",
                col_col="col",
                rows=analysis["rows"],
                cols=analysis["cols"],
                scope=analysis["scope"],
                family_size=analysis["family_size"],
                **common,
            )
        else:
            result = analyse_family(
                data,
                reference=analysis["reference"],
                methods=analysis["methods"],
                conditions=analysis["conditions"],
                others=analysis["others"],
                families=analysis["families"],
                family_size=analysis["family_size"],
                best_family_size=analysis["best_family_size"],
                aggregate_conditions=analysis["aggregate"],
                aggregate_family_size=analysis["aggregate_family_size"],
                aggregate_best_family_size=analysis["aggregate_best_family_size"],
                family_rule=analysis["family_rule"],
                **common,
            )
    except ValueError as exc:
        raise AnalysisError(
            f"{manifest['experiment']}[{manifest['profile']}] analysis {analysis['name']!r}: {exc}"
        ) from None
    result = _counted_title(result)
    fmt = TableFormat(
        decimals=analysis["decimals"],
        method_labels=analysis["method_labels"],
        condition_labels=analysis["condition_labels"],
        aggregate_label=analysis["aggregate_label"],
        show_std=analysis["show_std"],
        unit=_unit_word(analysis),
    )
    return result, fmt, notes + list(result.notes)


def _counted_title(result):
    """The result with ``{n}`` in its title replaced by the samples per cell as stored (one
    number, or the smallest and largest), so that a title never claims another profile's N."""
    if "{n}" not in result.name:
        return result
    summaries = result.summaries.values()
    if result.summaries and isinstance(next(iter(summaries)), Mapping):
        summaries = [s for inner in result.summaries.values() for s in inner.values()]
    counts = sorted({s.n for s in summaries})
    text = "?" if not counts else "-".join(str(n) for n in dict.fromkeys([counts[0], counts[-1]]))
    return replace(result, name=result.name.replace("{n}", text))


def _unit_word(analysis: dict) -> str:
    """What one sample of the table is, for its footnote."""
    if analysis["unit"] == "run":
        how = "mean" if analysis["per_job"] == "all" else analysis["per_job"]
        return f"runs (each the {how} of its job's {analysis['table']})"
    if analysis["per_job"] != "all":
        return f"jobs ({analysis['per_job']} of each job's {analysis['table']})"
    return "trials" if analysis["table"] == "trials" else f"rows of {analysis['table']}"


def analyses_of(
    targets: Sequence[str | Path], profile: str, store: Store, only: str | None = None
) -> list[tuple[dict, dict]]:
    """(manifest, [[analysis]] table) pairs of the targets (spec files or experiment names;
    none: every experiment stored in ``profile``), only the analysis named ``only`` if given.
    Raises UnknownExperiment when there is none."""
    if targets:
        manifests = [manifest_for(t, profile, store) for t in targets]
    else:
        manifests = [
            m
            for e, p in store.experiments()
            if p == profile and (m := store.read_plan(e, p, configs=False)) is not None
        ]
    found = [
        (manifest, analysis)
        for manifest in manifests
        for analysis in manifest.get("analysis", [])
        if only is None or analysis["name"] == only
    ]
    if not found:
        what = f"analysis {only!r}" if only else "[[analysis]] tables"
        raise UnknownExperiment(
            f"{store.root}: no {what} in "
            f"{', '.join(map(str, targets)) or 'profile ' + repr(profile)}"
        )
    return found


@dataclass(frozen=True)
class ExperimentTable:
    """One [[analysis]] of one stored experiment, computed: its tests, its rendering
    and the notes (a partial table, the runs pooled) that belong beside it."""

    experiment: str
    profile: str
    name: str  # the analysis' name, the stem of its files
    result: TableResult
    format: TableFormat
    notes: tuple[str, ...]

    def to_markdown(self) -> str:
        return to_markdown(self.result, self.format)

    def to_latex(self) -> str:
        return to_latex(self.result, self.format)

    def details_markdown(self) -> str:
        """Every cell's n, mean, std and CI, and every test behind the marks."""
        return to_markdown_details(self.result, self.format)

    def to_rich(self):
        return to_rich(self.result, self.format)

    def details_rich(self) -> list:
        return details_to_rich(self.result, self.format)

    def write(self, out_dir: str | Path) -> list[Path]:
        """<name>.md, .tex, .details.md, .details.tex in out_dir, each written atomically."""
        return [
            *write_tables(self.result, out_dir, self.name, self.format),
            *write_details(self.result, out_dir, self.name, self.format),
        ]


def table_of(store: Store, manifest: dict, analysis: dict) -> ExperimentTable:
    """Compute one [[analysis]] of a stored experiment. Raises AnalysisError, and
    hebbx.store.damage.DamagedData for damaged stored files; a store that skips them
    (``Store(root, skip_damaged=True)``) gives a table whose footnote and notes say which
    jobs were left out."""
    start = len(store.damaged)
    result, fmt, notes = run_analysis(store, manifest, analysis)
    where = f"{manifest['experiment']}[{manifest['profile']}]"
    notes = [
        *notes,
        *(
            f"{where}: {n} jobs left out, their reference unresolved: {why}"
            for why, n in (manifest.get("unresolved") or {}).items()
        ),
    ]
    left_out = left_out_note(store.damaged[start:], store.root)
    if left_out is not None:
        left_out = f"N counts only the jobs read: {left_out}."
        fmt, notes = replace(fmt, left_out=left_out), [*notes, left_out]
    return ExperimentTable(
        manifest["experiment"], manifest["profile"], analysis["name"], result, fmt, tuple(notes)
    )


def remove_stale(out_dir: str | Path, name: str) -> list[Path]:
    """The files of a table that can no longer be computed (never left behind stale)."""
    return remove_tables(out_dir, name)
