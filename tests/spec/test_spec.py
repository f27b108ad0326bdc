"""Specs: parsing, the matrix, profiles, job ids and seeds, references, and bad input."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.control import make_controller
from hebbx.spec import SpecError, build_plan, load_spec
from hebbx.store import SCHEMA_VERSION, Store

CORPUS = sorted((Path(__file__).parent / "spec_corpus").glob("*.toml"))

EVOLVE = """
[experiment]
name = "evolution"
kind = "evolve"
seed = 42

[settings]
population = 30
generations = 100
world = {arena = "circular", trial_s = 600.0}

[matrix]
controller = ["hebbian", "baseline", {label = "deep", kind = "mlp", depth = 3, width = 36}]
swarm_size = [10, 50]
run = 2

[profiles.ci]
generations = 3
world = {trial_s = 20.0}
[profiles.ci.matrix]
run = 1
"""


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_matrix_is_the_cross_product_with_settings_and_defaults(tmp_path):
    plan = build_plan(load_spec(write(tmp_path, EVOLVE)))
    controllers = {
        "hebbian": {"kind": "hebbian"},
        "baseline": {"kind": "baseline"},
        "deep": {"kind": "mlp", "depth": 3, "width": 36},
    }
    expected = []
    for c in ["hebbian", "baseline", "deep"]:
        for size in [10, 50]:
            for run in ["0", "1"]:
                expected.append(
                    (
                        {"controller": c, "swarm_size": str(size), "run": run},
                        {
                            "controller": controllers[c],
                            "world": {"arena": "circular", "trial_s": 600.0},
                            "swarm_size": size,
                            "repeats": 3,
                            "population": 30,
                            "generations": 100,
                            "sigma0": 1.0,
                            "separable": False,
                        },
                    )
                )
    assert [(j.labels, j.config) for j in plan.jobs] == expected
    assert [j.index for j in plan.jobs] == list(range(12))
    assert len({j.id for j in plan.jobs}) == 12


def test_profile_overrides_settings_and_shrinks_the_matrix(tmp_path):
    spec = load_spec(write(tmp_path, EVOLVE))
    ci = build_plan(spec, "ci")
    assert len(ci.jobs) == 3 * 2 * 1
    for job in ci.jobs:
        assert job.config["generations"] == 3
        # a profile's table is merged into the setting, not substituted for it
        assert job.config["world"] == {"arena": "circular", "trial_s": 20.0}
        assert job.profile == "ci"
    with pytest.raises(SpecError, match="unknown profile 'paper'"):
        build_plan(spec, "paper")


def test_seeds_come_from_the_matrix_position(tmp_path):
    plan = build_plan(load_spec(write(tmp_path, EVOLVE)))
    for job in plan.jobs:
        assert job.entropy == 42
        assert job.spawn_key == job.position
        c, s, r = job.position
        assert job.labels["controller"] == ["hebbian", "baseline", "deep"][c]
        assert job.labels["swarm_size"] == ["10", "50"][s]
        assert job.labels["run"] == str(r)
        ref = np.random.SeedSequence(42, spawn_key=(c, s, r))
        assert np.array_equal(job.seed_sequence().generate_state(4), ref.generate_state(4))
    first_draws = {np.random.default_rng(j.seed_sequence()).integers(2**62) for j in plan.jobs}
    assert len(first_draws) == len(plan.jobs)


def test_job_ids_are_stable_across_processes(tmp_path):
    path = write(tmp_path, EVOLVE)
    ids = [j.id for j in build_plan(load_spec(path), "ci").jobs]
    code = (
        "import json, sys; from hebbx.spec import load_spec, build_plan; "
        "print(json.dumps([j.id for j in build_plan(load_spec(sys.argv[1]), 'ci').jobs]))"
    )
    for hash_seed in ("1", "2"):
        out = subprocess.run(
            [sys.executable, "-c", code, str(path)],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "PYTHONHASHSEED": hash_seed},
        )
        assert json.loads(out.stdout) == ids


def test_formatting_and_key_order_do_not_change_ids(tmp_path):
    a = write(tmp_path, EVOLVE, "a.toml")
    # same meaning: keys reordered, 30 -> 30, 600.0 written as 600, sigma0 spelled out
    b = write(
        tmp_path,
        EVOLVE.replace(
            'population = 30\ngenerations = 100\nworld = {arena = "circular", trial_s = 600.0}',
            'world = {trial_s = 600, arena = "circular"}\ngenerations = 100\nsigma0 = 1\n'
            "population = 30",
        ),
        "b.toml",
    )
    assert [j.id for j in build_plan(load_spec(a)).jobs] == [
        j.id for j in build_plan(load_spec(b)).jobs
    ]


@pytest.mark.parametrize(
    "old, new",
    [
        ("population = 30", "population = 31"),
        ("generations = 100", "generations = 99"),
        ("trial_s = 600.0", "trial_s = 601.0"),
        ('arena = "circular"', 'arena = "bimodal"'),
        ("seed = 42", "seed = 43"),
        ("[settings]", "[settings]\nrepeats = 5"),
        ("[settings]", "[settings]\nsigma0 = 0.5"),
        ("trial_s = 600.0}", "trial_s = 600.0, noise = false}"),
        ("depth = 3", "depth = 4"),
        ("[settings]", "[settings]\ncontroller = {mu = 0.2}"),
    ],
)
def test_any_changed_setting_changes_every_affected_id(tmp_path, old, new):
    base = build_plan(load_spec(write(tmp_path, EVOLVE, "a.toml")))
    assert old in EVOLVE
    changed = build_plan(load_spec(write(tmp_path, EVOLVE.replace(old, new, 1), "b.toml")))
    assert len(changed.jobs) == len(base.jobs)
    for before, after in zip(base.jobs, changed.jobs, strict=True):
        if before.config == after.config and before.entropy == after.entropy:
            continue  # e.g. depth only concerns the mlp jobs
        assert before.id != after.id
    assert {j.id for j in base.jobs} != {j.id for j in changed.jobs}


def test_ids_differ_between_runs_and_matrix_positions(tmp_path):
    plan = build_plan(load_spec(write(tmp_path, EVOLVE)))
    same_config = [
        j
        for j in plan.jobs
        if j.labels["controller"] == "hebbian" and j.labels["swarm_size"] == "10"
    ]
    assert same_config[0].config == same_config[1].config
    assert same_config[0].id != same_config[1].id


@pytest.mark.parametrize("path", CORPUS, ids=[p.stem for p in CORPUS])
def test_malformed_spec_gives_one_line_and_exit_2(tmp_path, path):
    expected_key = path.read_text().splitlines()[0].removeprefix("# expect: ").strip()
    results = tmp_path / "results"
    runner = CliRunner()
    for command in (["plan", str(path)], ["run", str(path), "-j", "0"]):
        result = runner.invoke(app, [*command, "--results", str(results)])
        assert result.exit_code == 2, result.output
        lines = result.output.strip().splitlines()
        assert len(lines) == 1, result.output
        assert lines[0].startswith(f"{path}: {expected_key}: "), lines[0]
        assert len(lines[0]) > len(f"{path}: {expected_key}: ")
        assert not results.exists()
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert info.value.key == expected_key


def test_corpus_is_big_enough():
    assert len(CORPUS) >= 15


def test_missing_file_and_unknown_profile_on_the_command_line(tmp_path):
    runner = CliRunner()
    missing = tmp_path / "nope.toml"
    result = runner.invoke(app, ["plan", str(missing)])
    assert result.exit_code == 2
    assert result.output.strip() == f"{missing}: file: No such file or directory"
    spec = write(tmp_path, EVOLVE)
    result = runner.invoke(app, ["run", str(spec), "-p", "paper", "--results", str(tmp_path / "r")])
    assert result.exit_code == 2
    assert result.output.startswith(f"{spec}: profile: unknown profile 'paper'")
    assert not (tmp_path / "r").exists()


# ----------------------------------------------------------------------------- references

RETEST = """
[experiment]
name = "scalability"
kind = "retest"
seed = 5

[settings]
repetitions = 60

[matrix]
controller = ["best:evolution/hebbian", "run:evolution/baseline/1",
              {ref = "best:evolution/baseline", label = "switching", weight_init = "normal"}]
swarm_size = [10, 20]
"""


def fake_evolution(tmp_path: Path, finished: bool = True):
    """A stored 'evolution' whose genomes we choose: run 1 of hebbian holds the best one."""
    # its spec lives elsewhere, so `hebbx run` of a retest cannot find and run it
    (tmp_path / "elsewhere").mkdir(exist_ok=True)
    spec = load_spec(
        write(tmp_path / "elsewhere", EVOLVE.replace("deep", "unused"), "evolution.toml")
    )
    plan = build_plan(spec)
    store = Store(tmp_path / "results")
    store.write_plan("evolution", "default", plan.manifest())
    rng = np.random.default_rng(0)
    chosen = {}
    for job in plan.jobs:
        if not finished and job.index == 0:
            continue
        size = make_controller(**job.config["controller"]).genome_size
        genomes = rng.normal(size=(4, size))
        best = rng.uniform(0.1, 0.5, size=4)
        key = (job.labels["controller"], job.labels["swarm_size"], job.labels["run"])
        if key == ("hebbian", "50", "1"):
            best[2] = 0.9  # the best of all hebbian runs and generations
        chosen[key] = (best, genomes)
        table = pa.table(
            {
                "generation": pa.array(range(4), pa.int64()),
                "best": best,
                "best_genome": pa.array(genomes.tolist(), pa.list_(pa.float64())),
            }
        )
        store.commit(
            "evolution", "default", job.id, {"generations": table}, {"kind": "evolve"}, job.labels
        )
    return store, plan, chosen


def test_references_resolve_to_the_best_and_to_a_given_run(tmp_path):
    store, evo_plan, chosen = fake_evolution(tmp_path)
    plan = build_plan(load_spec(write(tmp_path, RETEST)), store=store)
    by_label = {}
    for job in plan.jobs:
        by_label.setdefault(job.labels["controller"], job)
    assert set(by_label) == {"hebbian", "baseline.1", "switching"}
    assert by_label["hebbian"].config["genome"] == chosen[("hebbian", "50", "1")][1][2].tolist()
    assert by_label["hebbian"].config["controller"] == {"kind": "hebbian"}
    source = by_label["hebbian"].sources["controller"]
    assert source["generation"] == 2 and source["fitness"] == 0.9
    # run:evolution/baseline/1: that run's best generation; both swarm sizes of run 1 match
    candidates = [
        (best[g], genomes[g].tolist())
        for (c, _s, r), (best, genomes) in chosen.items()
        if c == "baseline" and r == "1"
        for g in range(4)
    ]
    assert by_label["baseline.1"].config["genome"] == max(candidates)[1]
    all_baseline = [
        (best[g], genomes[g].tolist())
        for (c, _s, _r), (best, genomes) in chosen.items()
        if c == "baseline"
        for g in range(4)
    ]
    switching = by_label["switching"].config
    assert switching["genome"] == max(all_baseline)[1]
    assert switching["controller"] == {"kind": "baseline", "weight_init": "normal"}
    # the genome is part of the identity
    assert len({j.id for j in plan.jobs}) == len(plan.jobs)


def test_missing_and_unfinished_references_are_errors(tmp_path):
    path = write(tmp_path, RETEST)
    empty = Store(tmp_path / "empty")
    with pytest.raises(SpecError, match="has no results") as info:
        build_plan(load_spec(path), store=empty)
    assert info.value.key == "matrix.controller[0]"
    store, _, _ = fake_evolution(tmp_path, finished=False)
    with pytest.raises(SpecError, match="1 of 4 matching jobs are not finished"):
        build_plan(load_spec(path), store=store)
    runner = CliRunner()
    result = runner.invoke(app, ["run", str(path), "--results", str(tmp_path / "results")])
    assert result.exit_code == 2
    assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "results" / "scalability").exists()


def test_unknown_reference_label_is_an_error(tmp_path):
    store, _, _ = fake_evolution(tmp_path)
    path = write(tmp_path, RETEST.replace("best:evolution/hebbian", "best:evolution/hebian"))
    with pytest.raises(SpecError, match="no job matches"):
        build_plan(load_spec(path), store=store)


VARIANTS = """
[experiment]
name = "study"
kind = "evolve"
seed = 9
[settings]
controller = "hebbian"
world = {arena = "circular", trial_s = 30.0}
[matrix]
run = 2
[[matrix.variant]]
label = "text"
[[matrix.variant]]
label = "code"
"world.preset" = "authors-code"
"world.dt" = 0.05
"controller.preset" = "authors-code"
"""


def test_a_variant_sets_several_paths_and_labels_its_jobs(tmp_path):
    plan = build_plan(load_spec(write(tmp_path, VARIANTS)))
    jobs = {(dict(j.point)["variant"], dict(j.point)["run"]): j for j in plan.jobs}
    assert set(jobs) == {(v, r) for v in ("text", "code") for r in ("0", "1")}
    text, code = jobs["text", "0"].config, jobs["code", "0"].config
    assert text["world"] == {"arena": "circular", "trial_s": 30.0}
    assert text["controller"] == {"kind": "hebbian"}
    assert code["world"] == {
        "arena": "circular",
        "trial_s": 30.0,
        "preset": "authors-code",
        "dt": 0.05,
    }
    assert code["controller"] == {"kind": "hebbian", "preset": "authors-code"}
    # the same config written as plain settings gives the same config: the axis is a route
    plain = VARIANTS.replace(
        'world = {arena = "circular", trial_s = 30.0}',
        'world = {arena = "circular", trial_s = 30.0, preset = "authors-code", dt = 0.05}',
    ).replace('controller = "hebbian"', 'controller = {kind = "hebbian", preset = "authors-code"}')
    other = build_plan(load_spec(write(tmp_path, plain, "plain.toml")))
    assert all(j.config == code for j in other.jobs)


EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
PUBLISHED = Path(__file__).resolve().parents[2] / "results" / "published"


def written_out_job_id(kind: str, config: dict, entropy: int, spawn_key) -> str:
    """A job's content address as docs/spec-format.md states it: the first 20 hex digits of the
    SHA-256 of the canonical JSON (sorted keys, no spaces, ASCII) of schema, kind, config
    and seed."""
    identity = {
        "schema": SCHEMA_VERSION,
        "kind": kind,
        "config": config,
        "seed": {"entropy": entropy, "spawn_key": list(spawn_key)},
    }
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@pytest.mark.parametrize("path", sorted(EXPERIMENTS.glob("*.toml")), ids=lambda p: p.stem)
def test_plan_ids_are_job_id_of_each_job(path):
    """build_plan hashes a point's config once for its replicates (JobIds): every id must be
    the content address of the spec's kind, the job's config and the spec's seed with the
    job's position as spawn key (its index in mixed radix over the axes, first axis
    outermost), in every profile, references resolved against the published store where
    they can be. Jobs are made field by field (hebbx.spec.plan.Jobs): each has every field
    of a Job."""
    from hebbx.spec.plan import Job

    spec = load_spec(path)
    fields = {f.name for f in dataclasses.fields(Job)}
    checked = 0
    for profile in spec.profile_names:
        for store in (None, Store(PUBLISHED)):
            plan = build_plan(spec, profile, store, strict=False)
            positions = list(itertools.product(*(range(len(a.values)) for a in plan.axes)))
            assert len(plan.jobs) == len(positions)
            ids = []
            for job, position in zip(plan.jobs, positions, strict=True):
                assert set(vars(job)) == fields
                assert (job.kind, job.entropy) == (spec.kind, spec.seed)
                assert job.position == job.spawn_key == position
                if job.id:  # "" for a reference not resolved yet
                    assert job.id == written_out_job_id(spec.kind, job.config, spec.seed, position)
                    ids.append(job.id)
            assert len(set(ids)) == len(ids)
            checked += len(ids)
    assert checked  # every spec has jobs with ids in some profile


def test_published_plan_ids_are_unchanged():
    """The published store's reproduction plan was written by the per-job code: the same
    spec gives the same ids (arms added to the spec later add jobs; each stored point keeps
    its id)."""
    spec = load_spec(EXPERIMENTS / "reproduction.toml")
    stored = json.loads((PUBLISHED / "reproduction" / "paper" / "plan.json").read_text())
    plan = build_plan(spec, "paper", Store(PUBLISHED))
    planned = {tuple(sorted(dict(j.point).items())): j.id for j in plan.jobs}
    assert len(stored["jobs"]) >= 15
    for job in stored["jobs"]:
        assert planned[tuple(sorted(job["point"].items()))] == job["id"], job["point"]


def test_job_ids_hash_any_seed_as_job_id_does():
    from hebbx.spec import job_id
    from hebbx.spec.identity import JobIds

    config = {"b": [1.5, "é"], "a": {"z": None, "y": True}}
    ids = JobIds("evolve", config)
    for entropy, key in [(0, ()), (42, (0,)), (2**70, (3, 0, 12)), (-5, (1, 1))]:
        assert ids(entropy, key) == job_id("evolve", config, entropy, key)


@pytest.mark.parametrize("path", sorted(EXPERIMENTS.glob("*.toml")), ids=lambda p: p.stem)
def test_plan_digest_is_the_digest_of_its_manifest(path):
    """A no-op run compares Plan.digest() (no manifest built) with the digest write_plan
    noted from the manifest: the two must agree, before and after a trip through JSON."""
    from hebbx.store import manifest_digest

    spec = load_spec(path)
    for profile in spec.profile_names:
        plan = build_plan(spec, profile, None, strict=False)
        manifest = plan.manifest()
        assert plan.digest() is not None
        assert plan.digest() == manifest_digest(manifest)
        assert plan.digest() == manifest_digest(json.loads(json.dumps(manifest)))


@pytest.mark.parametrize("path", sorted(EXPERIMENTS.glob("*.toml")), ids=lambda p: p.stem)
def test_columns_manifest_is_the_manifest_without_configs(path):
    """What the analyses of a spec file read (no dict per job) must be what they would read
    from plan.json through the store, less the configs."""
    spec = load_spec(path)
    for profile in spec.profile_names:
        plan = build_plan(spec, profile, None, strict=False)
        full = json.loads(json.dumps(plan.manifest()))
        light = plan.columns_manifest()
        assert {k: v for k, v in full.items() if k != "jobs"} == json.loads(
            json.dumps({k: v for k, v in light.items() if k != "jobs"})
        )
        assert [{k: v for k, v in j.items() if k != "config"} for j in full["jobs"]] == [
            json.loads(json.dumps(j)) for j in light["jobs"]
        ]


def test_jobs_made_on_demand_are_the_matrix_in_order(tmp_path):
    """A plan keeps columns and makes each Job when asked: the jobs must be the matrix
    walked with the first axis outermost, whichever way they are reached."""
    from tests.test_compaction import NORMALS

    plan = build_plan(load_spec(write(tmp_path, NORMALS.replace("run = 2", "run = 3"))))
    methods, conditions = ["A", "B", "C"], ["c1", "c2"]
    expected = []
    for m in range(3):
        for c in range(2):
            for r in range(3):
                expected.append(
                    ((m, c, r), {"method": methods[m], "condition": conditions[c], "run": str(r)})
                )
    jobs = list(plan.jobs)
    assert [(j.position, j.labels) for j in jobs] == expected
    assert [j.index for j in jobs] == list(range(18))
    assert all(j.spawn_key == j.position for j in jobs)
    assert plan.ids == [j.id for j in jobs]
    assert plan.jobs[-1] == jobs[-1] and plan.jobs[4:7] == tuple(jobs[4:7])
    with pytest.raises(IndexError):
        plan.jobs[18]
    # replicates share their point's config; other points do not
    assert jobs[0].config is jobs[2].config and jobs[0].config is not jobs[3].config
    assert [j.config["condition"] for j in jobs[:6]] == ["c1"] * 3 + ["c2"] * 3


def test_a_reference_to_a_profile_without_results_names_the_profiles_that_have_them(tmp_path):
    path = write(tmp_path, RETEST)
    store, _, _ = fake_evolution(tmp_path)
    stored = store.exp_dir("evolution", "default")
    stored.rename(stored.parent / "paper")  # its results now under "paper" only
    with pytest.raises(SpecError) as info:
        build_plan(load_spec(path), store=store)
    message = str(info.value)
    assert "experiment 'evolution' has no results in profile 'default'" in message
    assert "it has results in profile paper (--profile)" in message
