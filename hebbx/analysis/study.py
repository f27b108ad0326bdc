"""The reproduction study's per-arm summary (issue 10): does an arm's evolved Hebbian scale, and
does it use its neighbours? The run is the unit.

For every run of every arm (retest labels ARM.RUN, hebbx.spec's `variant` axis), from its
stored retest trials: F(N) = the mean fitness of its 60 trials at N robots, sighted; the
scaling ratio F(100) / F(20); and blind - sighted at 100 robots (a controller that uses its
neighbours loses fitness when blinded, one that treats them as noise gains). Each arm's runs
are compared with the reference arm's by hebbx.stats.compare (Welch decides, n = runs).

Each run is also classed by its blind gain: a neighbour-user (blind - sighted < 0 at 100
robots) or a neighbour-ignorer. Per arm, the count of users is tested against the reference
arm's with Fisher's exact test; over all runs, users and ignorers are compared on the ratio,
F(20) and F(100) (Welch, Hedges' g). That split is made after the fact, so its p-values
describe it; they do not test a hypothesis.
"""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hebbx.analysis.tables import markdown_table, md_escape
from hebbx.stats import compare

AXES = ("variant", "swarm_size", "world")  # the retest spec's run, size and sight axes


def per_run_values(
    store,
    experiment: str,
    profile: str,
    small: str = "20",
    large: str = "100",
    axes: tuple[str, str, str] = AXES,
    where: dict[str, Sequence[str]] | None = None,
) -> dict[str, dict[str, dict[str, float]]]:
    """{arm: {run: {"F20": .., "F100": .., "ratio": .., "blind_gain": ..}}} from the store
    (a missing cell gives nan in the values that need it). ``where``: only the trials whose
    other axes have these labels (e.g. {"world.start": ["linear"]}: one condition of a
    sensitivity experiment, whose runs would otherwise pool over its conditions)."""
    table = store.read_table(experiment, profile, "trials")
    if table is None:
        raise ValueError(f"{experiment}[{profile}]: no stored trials")
    missing = [a for a in (*axes, *(where or {})) if a not in table.column_names]
    if missing:
        raise ValueError(f"{experiment}[{profile}]: no axis {', '.join(missing)} in its trials")
    for axis, labels in (where or {}).items():
        keep = pc.is_in(pc.cast(table.column(axis), pa.string()), pa.array(labels, pa.string()))
        table = table.filter(keep)
        if table.num_rows == 0:
            raise ValueError(
                f"{experiment}[{profile}]: no stored trials with {axis} in {', '.join(labels)}"
            )
    cells: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for variant, size, sight, fitness in zip(
        *(table.column(a).to_pylist() for a in axes),
        table.column("fitness").to_pylist(),
        strict=True,
    ):
        cells[(variant, size, sight)].append(fitness)
    out: dict[str, dict[str, dict[str, float]]] = defaultdict(dict)
    for variant in sorted({v for v, _, _ in cells}):
        arm, _, run = variant.rpartition(".")
        if not arm:
            raise ValueError(f"label {variant!r} has no .RUN suffix")

        def mean(size, sight, variant=variant):
            values = cells.get((variant, size, sight))
            return math.fsum(values) / len(values) if values else math.nan

        f_small, f_large = mean(small, "sighted"), mean(large, "sighted")
        out[arm][run] = {
            "F20": f_small,
            "F100": f_large,
            "ratio": f_large / f_small,
            "blind_gain": mean(large, "blind") - f_large,
        }
    return dict(out)


def _finite(values: list[float]) -> list[float]:
    return [v for v in values if math.isfinite(v)]


def _fmt(values: list[float]) -> str:
    arr = np.asarray([v for v in values if math.isfinite(v)])
    if arr.size == 0:
        return "-"
    sd = f" ± {arr.std(ddof=1):.3f}" if arr.size > 1 else ""
    return f"{arr.mean():.3f}{sd}"


def summary_markdown(
    store,
    experiment: str,
    profile: str,
    reference: str = "text",
    axes: tuple[str, str, str] = AXES,
    arms: Sequence[str] | None = None,
    where: dict[str, Sequence[str]] | None = None,
) -> str:
    """A Markdown table: per arm n runs, F(20), F(100), F(100)/F(20) and blind - sighted at
    100 (mean ± sd over runs), each run's ratio, and Welch p of F(100), the ratio and the
    blind gain against the reference arm.
    ``arms``: only these (and the users-against-ignorers table over their runs only);
    ``where``: only these labels of the other axes (per_run_values)."""
    runs = per_run_values(store, experiment, profile, axes=axes, where=where)
    if arms:
        missing = sorted(set(arms) - set(runs))
        if missing:
            raise ValueError(f"{experiment}: no arm {', '.join(map(repr, missing))} stored")
        runs = {arm: by_run for arm, by_run in runs.items() if arm in arms}
    ref = runs.get(reference)
    header = [
        "arm",
        "runs",
        "F(20)",
        "F(100)",
        "F(100)/F(20)",
        "per run",
        "blind - sighted (100)",
        "p F(100) vs ref (Welch)",
        "p ratio vs ref (Welch)",
        "p blind gain vs ref (Welch)",
        "Hedges' g ratio [95% CI]",
        "neighbour-users",
        "p users vs ref (Fisher)",
    ]
    rows = [_arm_row(arm, by_run, ref, reference) for arm, by_run in runs.items()]
    lines = [*markdown_table(header, rows), ""]
    lines.append(
        f"Mean ± sd over runs (each run: the mean of its trials per cell); p: "
        f"Welch's two-sided t-test of the per-run values against arm "
        f"{reference!r}, uncorrected (n = runs). Neighbour-users: runs whose blind - "
        f"sighted at 100 robots is below 0; Fisher's exact test (two-sided) of the count "
        f"against arm {reference!r}'s."
    )
    lines += ["", *_kinds_markdown(runs)]
    return "\n".join(lines)


def _arm_row(arm: str, by_run: dict, ref: dict | None, reference: str) -> list[str]:
    """One arm's row of summary_markdown, its tests against the reference arm's runs."""
    vals = {k: [r[k] for r in by_run.values()] for k in ("F20", "F100", "ratio", "blind_gain")}
    p_large = p_ratio = p_gain = g_text = "-"
    tested = ("F100", "ratio", "blind_gain")
    ref_vals = {k: _finite([r[k] for r in ref.values()]) for k in tested} if ref is not None else {}
    mine = {k: _finite(vals[k]) for k in tested}
    # runs whose retests are not all stored yet are left out of the tests
    if (
        ref is not None
        and arm != reference
        and min(map(len, (*mine.values(), *ref_vals.values()))) >= 2
    ):
        large = compare(mine["F100"], ref_vals["F100"])
        ratio = compare(mine["ratio"], ref_vals["ratio"])
        gain = compare(mine["blind_gain"], ref_vals["blind_gain"])
        p_large, p_ratio = f"{large.welch.pvalue:.3g}", f"{ratio.welch.pvalue:.3g}"
        p_gain = f"{gain.welch.pvalue:.3g}"
        g_text = (
            f"{ratio.hedges_g:.2f} [{ratio.g_ci_low:.2f}, {ratio.g_ci_high:.2f}]"
            if math.isfinite(ratio.hedges_g)
            else "-"
        )
    users, classed = _users(by_run)
    p_users = "-"
    if ref is not None and arm != reference and classed and _users(ref)[1]:
        ref_users, ref_classed = _users(ref)
        table = [[users, classed - users], [ref_users, ref_classed - ref_users]]
        p_users = f"{_fisher(table):.3g}"
    each = ", ".join(f"{r['ratio']:.2f}" for r in by_run.values())
    return [
        md_escape(arm),
        f"{len(_finite(vals['ratio']))} of {len(by_run)}",
        _fmt(vals["F20"]),
        _fmt(vals["F100"]),
        _fmt(vals["ratio"]),
        each,
        _fmt(vals["blind_gain"]),
        p_large,
        p_ratio,
        p_gain,
        g_text,
        f"{users} of {classed}",
        p_users,
    ]


def _users(by_run: dict[str, dict[str, float]]) -> tuple[int, int]:
    """(neighbour-users, runs with a blind gain) of one arm."""
    gains = _finite([r["blind_gain"] for r in by_run.values()])
    return sum(g < 0 for g in gains), len(gains)


def _kinds_markdown(runs: dict[str, dict[str, dict[str, float]]]) -> list[str]:
    """Neighbour-users against neighbour-ignorers over every run of every arm."""
    every = [r for by_run in runs.values() for r in by_run.values()]
    users = [r for r in every if math.isfinite(r["blind_gain"]) and r["blind_gain"] < 0]
    ignorers = [r for r in every if math.isfinite(r["blind_gain"]) and r["blind_gain"] >= 0]
    header = ["value", "users", "ignorers", "p (Welch)", "Hedges' g [95% CI]"]
    rows = []
    for key, label in (("ratio", "F(100)/F(20)"), ("F20", "F(20)"), ("F100", "F(100)")):
        u, i = _finite([r[key] for r in users]), _finite([r[key] for r in ignorers])
        p = g = "-"
        if len(u) >= 2 and len(i) >= 2:
            c = compare(u, i)
            p = f"{c.welch.pvalue:.2g}"
            if math.isfinite(c.hedges_g):
                g = f"{c.hedges_g:.2f} [{c.g_ci_low:.2f}, {c.g_ci_high:.2f}]"
        rows.append([label, f"{_fmt(u)} (n = {len(u)})", f"{_fmt(i)} (n = {len(i)})", p, g])
    return [
        *markdown_table(header, rows),
        "",
        "Users vs ignorers over all runs (post hoc: the split is made by the sign of blind - "
        "sighted, so these p-values describe it and test no hypothesis).",
    ]


def arm_world_field(
    store, experiment: str, profile: str, field: str, axes: tuple[str, str, str] = AXES
) -> dict[str, Any]:
    """{arm: the value of WorldConfig `field` its sighted retests ran under}, resolved from
    each job's stored config as the retest task resolves it (arena, preset, overrides)."""
    from hebbx.sim import WorldConfig
    from hebbx.tasks.swarm import world_from

    if field not in {f.name for f in dataclasses.fields(WorldConfig)}:
        raise ValueError(f"--by: world.{field}: not a WorldConfig field")
    manifest = store.read_plan(experiment, profile)
    if manifest is None:
        raise ValueError(f"{experiment}[{profile}]: no stored plan")
    variant_axis, _size_axis, sight_axis = axes
    values: dict[str, set] = defaultdict(set)
    for job in manifest["jobs"]:
        point = job["point"]
        if point.get(sight_axis) != "sighted":
            continue
        arm = point[variant_axis].rpartition(".")[0]
        values[arm].add(getattr(world_from(job["config"].get("world", {})), field))
    mixed = [arm for arm, v in values.items() if len(v) != 1]
    if mixed:
        raise ValueError(f"--by: world.{field} differs within arm(s) {', '.join(mixed)}")
    return {arm: next(iter(v)) for arm, v in values.items()}


def by_factor_markdown(
    store, experiment: str, profile: str, field: str, axes: tuple[str, str, str] = AXES
) -> str:
    """The runs grouped by a world field their arm ran under (e.g. quantise): per value the
    arms, the neighbour-users among the runs, and F(100)/F(20); Fisher's exact test of the
    users and Welch's test of the ratio between the two values when there are two."""
    runs = per_run_values(store, experiment, profile, axes=axes)
    factor = arm_world_field(store, experiment, profile, field, axes)
    groups: dict[Any, list[str]] = defaultdict(list)
    for arm in runs:
        groups[factor[arm]].append(arm)
    header = ["world." + field, "arms", "neighbour-users", "F(100)/F(20)", "F(20)"]
    rows, counts, ratios = [], [], []
    for value, arms in sorted(groups.items(), key=lambda kv: str(kv[0])):
        every = [r for arm in arms for r in runs[arm].values()]
        users = sum(math.isfinite(r["blind_gain"]) and r["blind_gain"] < 0 for r in every)
        classed = sum(math.isfinite(r["blind_gain"]) for r in every)
        counts.append((users, classed))
        ratios.append(_finite([r["ratio"] for r in every]))
        rows.append(
            [
                md_escape(str(value)),
                md_escape(", ".join(arms)),
                f"{users} of {classed}",
                _fmt([r["ratio"] for r in every]),
                _fmt([r["F20"] for r in every]),
            ]
        )
    lines = [*markdown_table(header, rows), ""]
    if len(groups) == 2:
        (u0, n0), (u1, n1) = counts
        fisher = _fisher([[u0, n0 - u0], [u1, n1 - u1]])
        line = f"Users, Fisher's exact test (two-sided): p = {fisher:.2g}"
        if min(map(len, ratios)) >= 2:
            c = compare(ratios[1], ratios[0])
            line += (
                f"; F(100)/F(20), Welch: p = {c.welch.pvalue:.2g}, Hedges' g "
                f"{c.hedges_g:.2f} [{c.g_ci_low:.2f}, {c.g_ci_high:.2f}] (second value - first)"
            )
        lines.append(line + ". n = runs; the grouping follows the arms' design, not outcomes.")
    return "\n".join(lines)


def _fisher(table: list[list[int]]) -> float:
    """Fisher's exact test, two-sided. scipy.stats is imported here, not with the module:
    it costs 0.5 s, which only this test needs."""
    import scipy.stats

    return float(scipy.stats.fisher_exact(table).pvalue)
