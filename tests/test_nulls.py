"""Null controllers (issue 33): what a swarm scores standing still, light-blind, with a
random genome, or with the genome its evolution started from, each checked against an
explicit statement of what it must be."""

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import scipy.stats
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.control.registry import make_controller
from hebbx.core.seeding import child
from hebbx.sim.config import preset
from hebbx.spec import Problem, SpecError, build_plan, load_spec
from hebbx.store import Store
from hebbx.tasks import JobContext
from hebbx.tasks.retest_task import retest_task, validate_retest
from hebbx.tasks.swarm import record_trial

WORLD = {"arena": "circular", "trial_s": 3.0}


def test_standing_still_scores_the_light_where_the_swarm_started():
    cfg = preset("circular", v_gain=0.0, v_bias=0.0, omega_gain=0.0, trial_s=3.0)
    ctrl = make_controller("hebbian")
    genome = np.random.default_rng(0).uniform(-1, 1, ctrl.genome_size)
    state, rec = record_trial(ctrl, genome, cfg, 5, swarm_size=8)
    pos = rec["pos"][0]
    assert np.array_equal(pos, np.broadcast_to(pos[0], pos.shape))  # nobody moved
    cx, cy = cfg.centre
    r = np.hypot(pos[0, :, 0] - cx, pos[0, :, 1] - cy)
    light = 255.0 * np.maximum(0.0, 1.0 - r / cfg.light_radius)  # the circular map's formula
    assert state.fitness()[0] == pytest.approx(light.mean() / 255.0, rel=1e-12)


def test_a_light_blind_robot_reads_the_constant_and_the_rest_of_its_world_is_unchanged():
    ctrl = make_controller("baseline")
    genome = np.random.default_rng(1).uniform(-1, 1, ctrl.genome_size)
    seen = preset("circular", trial_s=3.0)
    blind = seen.replace(light_constant=51.0)
    _, rec_seen = record_trial(ctrl, genome, seen, 9, swarm_size=6, inputs=True)
    _, rec_blind = record_trial(ctrl, genome, blind, 9, swarm_size=6, inputs=True)
    light_input = rec_blind["inputs"][0, :, :, 8]
    assert np.all(light_input == 51.0 / 127.5 - 1.0)
    assert not np.all(rec_seen["inputs"][0, :, :, 8] == light_input)
    # the neighbour readings of step 0 come from the same start and the same random draws
    assert np.array_equal(rec_seen["inputs"][0, 0, :, :8], rec_blind["inputs"][0, 0, :, :8])


def test_light_constant_out_of_range_is_refused():
    with pytest.raises(ValueError, match="light_constant"):
        preset("circular", light_constant=300.0)


def run_retest(config: dict, seed) -> np.ndarray:
    config = validate_retest(config)
    return retest_task(config, seed, JobContext())["trials"]["fitness"].to_numpy()


def test_uniform_draws_one_random_genome_per_repetition():
    seed = np.random.SeedSequence(7, spawn_key=(3,))
    controller = {"kind": "hebbian"}
    fit = run_retest(
        {
            "controller": controller,
            "genome_draw": "uniform",
            "world": WORLD,
            "swarm_size": 4,
            "repetitions": 5,
        },
        seed,
    )
    ctrl = make_controller("hebbian")
    cfg = preset("circular", trial_s=3.0)
    for k in range(5):  # repetition k: genome from seed (k, 1), trial from seed (k)
        genome = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(3, k, 1))).uniform(
            -1.0, 1.0, ctrl.genome_size
        )
        state, _ = record_trial(ctrl, genome, cfg, child(seed, k), swarm_size=4)
        assert fit[k] == state.fitness()[0]
    assert len(set(fit.tolist())) == 5


def test_the_default_draw_leaves_a_retest_s_canonical_config_as_it_was():
    genome = [0.1] * make_controller("baseline").genome_size
    plain = validate_retest({"controller": {"kind": "baseline"}, "genome": genome})
    named = validate_retest(
        {"controller": {"kind": "baseline"}, "genome": genome, "genome_draw": "stored"}
    )
    assert plain == named and "genome_draw" not in plain and "genome_pool" not in plain


@pytest.mark.parametrize(
    ("config", "key"),
    [
        ({"genome_draw": "best"}, "genome_draw"),
        ({"genome_draw": "uniform", "genome_pool": [[0.0]]}, "genome_pool"),
        ({"genome_draw": "x0"}, "genome_pool"),
        ({"genome_draw": "x0", "genome_pool": [[0.0, 1.0]]}, "genome_pool"),
    ],
)
def test_bad_draws_are_refused_naming_the_key(config, key):
    with pytest.raises(Problem) as err:
        validate_retest({"controller": {"kind": "baseline"}, **config})
    assert err.value.key[0] == key


EVOLUTION = """
[experiment]
name = "evolution"
kind = "evolve"
seed = 11
[settings]
population = 4
generations = 2
repeats = 1
swarm_size = 4
world = {arena = "circular", trial_s = 3.0}
[matrix]
controller = ["hebbian", "baseline_reservoir"]
run = 3
"""

STARTS = """
[experiment]
name = "starts"
kind = "retest"
seed = 12
[settings]
repetitions = 7
swarm_size = 4
genome_draw = "x0"
world = {arena = "circular", trial_s = 3.0}
[matrix]
controller = ["best:evolution/hebbian", "best:evolution/baseline_reservoir"]
"""


def x0_of(position: tuple[int, ...], size: int) -> np.ndarray:
    """Generation 0's mean as METHOD says: U[-1, 1] from the run's seed child 2."""
    seed = np.random.SeedSequence(11, spawn_key=(*position, 2))
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size)


def test_x0_deploys_the_genome_each_run_started_from(tmp_path: Path):
    for name, text in (("evolution", EVOLUTION), ("starts", STARTS)):
        (tmp_path / f"{name}.toml").write_text(text)
    results = tmp_path / "results"
    runner = CliRunner()
    for name in ("evolution", "starts"):
        res = runner.invoke(
            app, ["run", str(tmp_path / f"{name}.toml"), "--results", str(results), "-j", "0"]
        )
        assert res.exit_code == 0, res.output
    plan = build_plan(load_spec(tmp_path / "starts.toml"), store=Store(results))
    by_method = {j.labels["controller"]: j for j in plan.jobs}
    heb = by_method["hebbian"].config["genome_pool"]
    size = make_controller("hebbian").genome_size
    assert [list(g) for g in heb] == [x0_of((0, r), size).tolist() for r in range(3)]

    # a reservoir's start: its fixed weights as stored in the run's best genomes, x0 elsewhere
    res_ctrl = make_controller("baseline_reservoir")
    evolved = res_ctrl.evolved_index
    pool = np.asarray(by_method["baseline_reservoir"].config["genome_pool"])
    gens = pq.read_table(results / "evolution" / "default" / "generations").to_pylist()
    evo = json.loads((results / "evolution" / "default" / "plan.json").read_text())
    fixed = np.setdiff1d(np.arange(res_ctrl.genome_size), evolved)
    for r in range(3):
        job = next(
            j
            for j in evo["jobs"]
            if j["point"] == {"controller": "baseline_reservoir", "run": str(r)}
        )
        best = np.asarray(next(g["best_genome"] for g in gens if g["job_id"] == job["id"]))
        assert np.array_equal(pool[r][fixed], best[fixed])
        assert np.array_equal(pool[r][evolved], x0_of((1, r), evolved.size))

    # pycma's generation-0 mean is that genome
    from hebbx.core.cmaes import CMAConfig, _new_strategy

    es = _new_strategy(
        size, (-5.0, 5.0), CMAConfig(population=4), np.random.SeedSequence(11, spawn_key=(0, 1))
    )
    assert np.array_equal(es.mean, x0_of((0, 1), size))

    # repetition k ran run k mod 3's start
    trials = pq.read_table(results / "starts" / "default" / "trials").to_pylist()
    job = by_method["hebbian"]
    fit = [t["fitness"] for t in sorted(trials, key=lambda t: t["rep"]) if t["job_id"] == job.id]
    cfg = preset("circular", trial_s=3.0)
    ctrl = make_controller("hebbian")
    for k in range(7):
        state, _ = record_trial(
            ctrl, np.asarray(heb[k % 3]), cfg, child(job.seed_sequence(), k), swarm_size=4
        )
        assert fit[k] == state.fitness()[0]
    assert not math.isnan(sum(fit))


NULLS = """
[experiment]
name = "tinynulls"
kind = "retest"
seed = 13
[settings]
repetitions = 9
swarm_size = 4
world = {arena = "circular", trial_s = 3.0}
[matrix]
controller = ["best:evolution/hebbian", "best:evolution/baseline_reservoir"]
variant = [
  {label = "still", "world.v_gain" = 0.0, "world.v_bias" = 0.0, "world.omega_gain" = 0.0},
  {label = "random_genome", genome_draw = "uniform"},
]
[[analysis]]
name = "tinynulls_still"
where = {variant = ["still"]}
table = "trials"
value = "fitness"
method = "controller"
[[analysis]]
name = "tinynulls_random_genome"
where = {variant = ["random_genome"]}
table = "trials"
value = "fitness"
method = "controller"
[[analysis]]
name = "tinynulls_by_variant"
table = "trials"
value = "fitness"
method = "controller"
condition = "variant"
"""


def stored_nulls(tmp_path: Path):
    """The tiny evolution and its nulls run through the CLI -> (the store's root, a reader of
    one cell's stored trial fitnesses: values(controller, variant))."""
    for name, text in (("evolution", EVOLUTION), ("tinynulls", NULLS)):
        (tmp_path / f"{name}.toml").write_text(text)
    results = tmp_path / "results"
    for name in ("evolution", "tinynulls"):
        res = CliRunner().invoke(
            app, ["run", str(tmp_path / f"{name}.toml"), "--results", str(results), "-j", "0"]
        )
        assert res.exit_code == 0, res.output
    plan = json.loads((results / "tinynulls" / "default" / "plan.json").read_text())
    trials = pq.read_table(results / "tinynulls" / "default" / "trials").to_pylist()

    def values(method: str, variant: str) -> np.ndarray:
        ids = {
            j["id"]
            for j in plan["jobs"]
            if j["point"] == {"controller": method, "variant": variant}
        }
        return np.array([t["fitness"] for t in trials if t["job_id"] in ids])

    return results, values


def test_the_report_marks_a_paper_number_inside_a_null_s_range(tmp_path: Path):
    from hebbx.analysis.report import Column, paper_vs_hebbx

    results, values = stored_nulls(tmp_path)

    still = values("hebbian", "still")
    assert len(still) == 9
    inside = float(np.median(still))  # the paper's Hebbian number, inside its still range
    (tmp_path / "values.toml").write_text(
        f"""
[tiny]
experiment = "tinynulls"
conditions = ["all"]
decimals = 4
[tiny.values]
hebbian = [[{inside}, 0.01]]
baseline_reservoir = [[5.0, 0.01]]
[tiny.nulls]
"standing still" = {{experiment = "tinynulls", analysis = "tinynulls_still"}}
"random genome" = {{experiment = "tinynulls", analysis = "tinynulls_random_genome"}}
[shared]
title = "Shared"
experiment = "tinynulls"
conditions = ["all"]
decimals = 4
[shared.values]
baseline_reservoir = [[{inside}, 0.01]]
[shared.nulls]
"Hebbian still" = {{experiment = "tinynulls", analysis = "tinynulls_still", method = "hebbian"}}
"""
    )
    text = paper_vs_hebbx(Store(results), "default", tmp_path / "values.toml", None)
    first = text.split("**Shared**")[0]  # the first table's part
    rows = [ln for ln in first.splitlines() if "null levels" not in ln]
    row = [ln for ln in rows if ln.startswith("| Hebbian |")][-1]  # the null table's
    lo, hi = np.percentile(still, [2.5, 97.5])
    assert f"[{lo:.4f}, {hi:.4f}]" in row and "**at: standing still" in row, row
    far = [ln for ln in rows if ln.startswith("| Baseline (reservoir) |")][-1]
    levels = [values("baseline_reservoir", v).mean() for v in ("still", "random_genome")]
    assert f"{max(levels):.4f}" in far and far.rstrip(" |").endswith("above"), far
    assert "cells at a null level (`default`, 2 cells with null levels): Hebbian at all" in text
    # a null method's level set beside every method of a table (as MARL's doing nothing)
    assert "Shared cells at a null level (`default`, 1 cells with null levels): " in text
    assert "Baseline (reservoir) at all" in text.split("Shared cells at a null level")[1]
    # hebbx's own method not stored in the cell: no cell is called telling
    assert text.count("not the working method's): none.") == 2

    # hebbx's own cells read from a null's trials: a level its own mean lies in is marked
    # as reached, and a cell is telling only at a level its own mean lies outside
    def own_as(analysis: str) -> str:
        column = Column("default", (("tinynulls", "tinynulls", analysis),))
        part = paper_vs_hebbx(Store(results), column, tmp_path / "values.toml", None)
        return part.split("**Shared**")[0]

    random_genome = values("hebbian", "random_genome")
    ranges = {
        "standing still": (lo, hi),
        "random genome": tuple(np.percentile(random_genome, [2.5, 97.5])),
    }
    holding = [name for name, (a, b) in ranges.items() if a <= inside <= b]
    for analysis, own in (
        ("tinynulls_still", still),
        ("tinynulls_random_genome", random_genome),
    ):
        part = own_as(analysis)
        section = part.split(": null levels (`")[1].split("cells at a null level")[0]
        row = [ln for ln in section.splitlines() if ln.startswith("| Hebbian |")][0]
        reached = [n for n in holding if ranges[n][0] <= own.mean() <= ranges[n][1]]
        assert (f"(hebbx's method too: {own.mean():.4f})" in row) == bool(reached), row
        telling = part.split("not the working method's): ")[1].split(".\n")[0]
        unreached = [n for n in holding if n not in reached]
        assert telling == (
            f"Hebbian at all ({inside:.4f}): {', '.join(unreached)}" if unreached else "none"
        ), telling
    # null_interval = "mean": a level is the t-interval of a mean of the paper's n draws
    n = 10_000  # intervals this narrow keep the two levels apart
    nulls = {"standing still": still, "random genome": random_genome}
    interval = {}
    for name, v in nulls.items():
        half = scipy.stats.t.ppf(0.975, n - 1) * np.std(v, ddof=1) / np.sqrt(n)
        interval[name] = (v.mean() - half, v.mean() + half)
    lower, upper = sorted(interval.values())
    between = (lower[1] + upper[0]) / 2
    null_rows = '"standing still" = {experiment = "tinynulls", analysis = "tinynulls_still"}\n'
    null_rows += (
        '"random genome" = {experiment = "tinynulls", analysis = "tinynulls_random_genome"}'
    )
    tables = ""
    for name, value in (("at", still.mean()), ("between", between)):
        tables += f"""
[{name}]
experiment = "tinynulls"
conditions = ["all"]
decimals = 4
n = {n}
null_interval = "mean"
[{name}.values]
hebbian = [[{value}, 0.01]]
[{name}.nulls]
{null_rows}
"""
    (tmp_path / "means.toml").write_text(tables)
    text = paper_vs_hebbx(Store(results), "default", tmp_path / "means.toml", None)

    def null_row(title: str) -> str:
        section = text.split(f"{title}: null levels (`")[1].split("cells at a null level")[0]
        return [ln for ln in section.splitlines() if ln.startswith("| Hebbian |")][0]

    lo_s, hi_s = interval["standing still"]
    assert f"[{lo_s:.4f}, {hi_s:.4f}] **at: standing still" in null_row("At")
    assert null_row("Between").rstrip(" |").endswith("between null levels")


def test_a_table_without_the_paper_s_numbers_places_hebbx_s_own(tmp_path: Path):
    """A table the paper draws without numbers (the architecture grid): hebbx's cells alone,
    each set against the nulls of one condition of a null analysis (`condition`)."""
    from hebbx.analysis.report import Column, paper_vs_hebbx

    results, values = stored_nulls(tmp_path)

    by_variant = '{experiment = "tinynulls", analysis = "tinynulls_by_variant", condition'
    (tmp_path / "values.toml").write_text(
        f"""
[grid]
title = "Grid"
experiment = "tinynulls"
row_header = "architecture"
conditions = ["all"]
condition_labels = {{all = "four robots"}}
decimals = 4
methods = ["hebbian", "baseline_reservoir", "recurrent"]
[grid.nulls]
"standing still" = {by_variant} = "still"}}
"random genome" = {by_variant} = "random_genome"}}
"""
    )
    # hebbx's own cells: the random genomes' trials, read as the grid's
    column = Column("default", (("tinynulls", "tinynulls", "tinynulls_random_genome"),))
    text = paper_vs_hebbx(Store(results), column, tmp_path / "values.toml", None)
    grid, nulls = text.split("**Grid**")[1].split("Grid: null levels")
    assert "the paper prints no number" in grid.splitlines()[0]
    assert "| architecture | four robots |" in grid
    assert "| Recurrent | not run |" in grid  # a row hebbx has not stored
    at = []
    for method in ("hebbian", "baseline_reservoir"):
        own = values(method, "random_genome")
        cell = f"{own.mean():.4f} ± {np.std(own, ddof=1):.4f} (N={len(own)})"  # decimals = 4
        label = "Hebbian" if method == "hebbian" else "Baseline (reservoir)"
        assert f"| {label} | {cell} |" in grid, grid
        levels = {"standing still": values(method, "still"), "random genome": own}
        near = min(levels, key=lambda n: abs(levels[n].mean() - own.mean()))
        lo, hi = np.percentile(levels[near], [2.5, 97.5])
        row = [ln for ln in nulls.splitlines() if ln.startswith(f"| {label} |")][0]
        assert f"{own.mean():.4f}: {near} {levels[near].mean():.4f} [{lo:.4f}, {hi:.4f}]" in row
        inside = [
            n
            for n, v in levels.items()
            if np.percentile(v, 2.5) <= own.mean() <= np.percentile(v, 97.5)
        ]
        assert ("**at: " + ", ".join(inside)) in row if inside else "**at" not in row, row
        if inside:
            at.append(f"{label} at four robots ({own.mean():.4f}): {', '.join(inside)}")
    assert "hebbx's number, the nearest null level" in nulls
    # the cells placed: the two stored, not the Recurrent's
    assert (
        "Grid cells at a null level (`default, tinynulls/tinynulls_random_genome`, 2 cells" in nulls
    )
    listed = nulls.split("Grid cells at a null level (`")[1].split("\n")[0]
    assert listed.split("): ", 1)[1] == ("; ".join(at) if at else "none") + "."
    assert "Of those" not in nulls.split("**")[0]  # the number placed is hebbx's own
    assert "error to the paper" not in text
    # a method the null analysis has but the table does not is no cell of the table
    values = (tmp_path / "values.toml").read_text()
    one = values.replace(
        'methods = ["hebbian", "baseline_reservoir", "recurrent"]', 'methods = ["hebbian"]'
    )
    (tmp_path / "one.toml").write_text(one)
    text = paper_vs_hebbx(Store(results), column, tmp_path / "one.toml", None)
    assert "tinynulls_random_genome`, 1 cells with null levels)" in text


def test_starts_and_random_genomes_need_only_the_referenced_plan(tmp_path: Path):
    """x0 and uniform read the evolution's plan, not its results: they plan (and run)
    while its runs are unfinished, where a stored genome is refused."""
    (tmp_path / "evolution.toml").write_text(EVOLUTION)
    results = tmp_path / "results"
    res = CliRunner().invoke(
        app,
        ["run", str(tmp_path / "evolution.toml"), "--results", str(results), "-j", "0"]
        + ["--where", "run=0", "--where", "controller=hebbian"],
    )
    assert res.exit_code == 0, res.output
    for draw in ("x0", "uniform"):
        (tmp_path / "starts.toml").write_text(
            STARTS.replace('genome_draw = "x0"', f'genome_draw = "{draw}"')
        )
        plan = build_plan(load_spec(tmp_path / "starts.toml"), store=Store(results))
        assert all(j.sources["controller"]["genome_draw"] == draw for j in plan.jobs)
    (tmp_path / "starts.toml").write_text(STARTS.replace('genome_draw = "x0"\n', ""))
    with pytest.raises(SpecError, match="not finished"):
        build_plan(load_spec(tmp_path / "starts.toml"), store=Store(results))
