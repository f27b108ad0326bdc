"""Determinism, checkpoint-resume and a short evolution that improves."""

import numba
import numpy as np
import pytest

from hebbx.control import make_controller
from hebbx.core.cmaes import CMAConfig, run_cmaes
from hebbx.sim import WorldConfig, reset, rollout, step
from hebbx.tasks import JobContext
from hebbx.tasks.evolve_task import evolve_task
from hebbx.tasks.swarm import evaluate, trial_fitness

SHORT = WorldConfig(trial_s=20.0)


def test_same_seed_same_fitness_bit_for_bit():
    ctrl = make_controller("hebbian")
    genomes = np.random.default_rng(0).uniform(-1, 1, (4, ctrl.genome_size))
    a = trial_fitness(ctrl, genomes, SHORT, 11, swarm_size=10, repeats=3)
    b = trial_fitness(ctrl, genomes, SHORT, 11, swarm_size=10, repeats=3)
    c = trial_fitness(ctrl, genomes, SHORT, 12, swarm_size=10, repeats=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert not np.array_equal(a[:, 0], a[:, 1])  # repeats are fresh starts


def test_results_do_not_depend_on_thread_count_or_batching():
    ctrl = make_controller("hebbian")
    genomes = np.random.default_rng(1).uniform(-1, 1, (6, ctrl.genome_size))
    seeds = np.random.SeedSequence(3).spawn(6)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = rollout(SHORT, ctrl, reset(SHORT, ctrl, genomes, 8, seeds))[0].fitness()
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = rollout(SHORT, ctrl, reset(SHORT, ctrl, genomes, 8, seeds))[0].fitness()
    finally:
        numba.set_num_threads(before)
    alone = [
        rollout(SHORT, ctrl, reset(SHORT, ctrl, genomes[k : k + 1], 8, [seeds[k]]))[0].fitness()[0]
        for k in range(6)
    ]
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(one, alone)


def test_step_by_step_equals_one_rollout_and_leaves_input_untouched():
    ctrl = make_controller("hebbian")
    genomes = np.random.default_rng(2).uniform(-1, 1, (2, ctrl.genome_size))
    start = reset(SHORT, ctrl, genomes, 6, np.random.SeedSequence(4).spawn(2))
    snapshot = start.copy()
    state = start
    for _ in range(25):
        state = step(SHORT, ctrl, state)
    whole, _ = rollout(SHORT, ctrl, start, 25)
    for name in ("pos", "heading", "weights", "rng", "fitness_sum"):
        np.testing.assert_array_equal(getattr(state, name), getattr(whole, name))
        np.testing.assert_array_equal(getattr(start, name), getattr(snapshot, name))


def test_global_random_state_is_untouched():
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    ctrl = make_controller("hebbian")
    run_cmaes(
        lambda g, s: (evaluate(ctrl, g, SHORT, s, 5, 1), len(g)),
        ctrl.genome_size,
        ctrl.bounds,
        CMAConfig(population=4, generations=2),
        np.random.SeedSequence(0),
    )
    np.testing.assert_array_equal(np.random.get_state()[1], before)


def _toy(genomes, seed):
    # a noisy sphere: deterministic given the generation's seed
    noise = np.random.default_rng(seed).normal(0, 0.01, len(genomes))
    return -np.sum((genomes - 0.5) ** 2, axis=1) + noise, len(genomes)


def test_checkpoint_resume_equals_uninterrupted(tmp_path):
    cfg = CMAConfig(population=8, generations=12)
    seed = np.random.SeedSequence(9)
    straight = run_cmaes(_toy, 10, (-5, 5), cfg, seed)
    first = run_cmaes(_toy, 10, (-5, 5), cfg, seed, tmp_path, stop_after=5)
    assert len(first) == 5
    resumed = run_cmaes(_toy, 10, (-5, 5), cfg, seed, tmp_path)
    assert len(resumed) == 12
    for a, b in zip(straight, resumed, strict=True):
        assert (
            a.generation,
            a.best,
            a.median,
            a.mean,
            a.std,
            a.sigma,
            a.evaluations,
            a.best_so_far,
            a.best_genome,
        ) == (
            b.generation,
            b.best,
            b.median,
            b.mean,
            b.std,
            b.sigma,
            b.evaluations,
            b.best_so_far,
            b.best_genome,
        )


def test_evolve_task_resumes_mid_run_to_the_same_numbers(tmp_path):
    config = {
        "controller": {"kind": "hebbian"},
        "world": {"arena": "circular", "trial_s": 10},
        "swarm_size": 5,
        "repeats": 2,
        "population": 6,
        "generations": 4,
    }
    seed = np.random.SeedSequence(1)
    whole = evolve_task(config, seed, JobContext())["generations"]
    ctx = JobContext(checkpoint_dir=tmp_path)
    evolve_task(config, seed, ctx, stop_after=2)
    resumed = evolve_task(config, seed, ctx)["generations"]
    assert whole.drop_columns(["wall_s"]).equals(resumed.drop_columns(["wall_s"]))


def test_short_evolution_improves():
    """Start the swarm under the light: staying there (turning on the spot) is learnable in a
    few generations; drifting away costs fitness. Minimising instead of maximising would make
    the population worse, not better."""
    ctrl = make_controller("mlp", depth=1, width=3)
    cfg = WorldConfig(trial_s=60.0, spawn_radius=0.0, light_radius=4.0)
    records = run_cmaes(
        lambda g, s: (evaluate(ctrl, g, cfg, s, 5, 2), len(g)),
        ctrl.genome_size,
        ctrl.bounds,
        CMAConfig(population=10, generations=15),
        np.random.SeedSequence(5),
    )
    medians = [r.median for r in records]
    assert np.mean(medians[-3:]) > np.mean(medians[:3]) + 0.01
    assert records[-1].best_so_far == max(r.best for r in records)


def test_reservoir_evolution_keeps_its_random_hidden_weights_and_stores_them(tmp_path):
    config = {
        "controller": {"kind": "baseline_a_reservoir"},
        "world": {"arena": "circular", "trial_s": 5},
        "swarm_size": 4,
        "repeats": 1,
        "population": 6,
        "generations": 3,
    }
    seed = np.random.SeedSequence(11)
    table = evolve_task(config, seed, JobContext())["generations"]
    genomes = np.array(table.column("best_genome").to_pylist())
    ctrl = make_controller("baseline_a_reservoir")
    assert genomes.shape == (3, ctrl.genome_size)
    fixed = np.setdiff1d(np.arange(ctrl.genome_size), ctrl.evolved_index)
    assert fixed.size == 2 * 81
    # one reservoir per run, the same in every generation's stored genome
    assert np.all(genomes[:, fixed] == genomes[0, fixed])
    assert np.all(np.abs(genomes[:, fixed]) <= 1) and genomes[0, fixed].std() > 0.3
    assert not np.allclose(genomes[0, ctrl.evolved_index], genomes[1, ctrl.evolved_index])
    other = evolve_task(config, np.random.SeedSequence(12), JobContext())["generations"]
    assert not np.allclose(
        np.array(other.column("best_genome")[0].as_py())[fixed], genomes[0, fixed]
    )  # another run, another reservoir


@pytest.mark.parametrize("old_path", ["hebbx.evolve", "hebbx.cmaes"])
def test_a_checkpoint_written_under_an_old_module_path_resumes(tmp_path, monkeypatch, old_path):
    """Checkpoints from before the moves name their classes `hebbx.evolve.*` (before the name
    became the API's) or `hebbx.cmaes.*` (before hebbx/core/): with no module at either path
    now, they resume to the uninterrupted numbers."""
    import pickletools
    import sys

    import hebbx.core.cmaes as cmaes

    cfg = CMAConfig(population=8, generations=8)
    seed = np.random.SeedSequence(4)
    straight = run_cmaes(_toy, 10, (-5, 5), cfg, seed)
    # write the checkpoint as the old module did: its classes live at the old path
    with monkeypatch.context() as old:
        old.setitem(sys.modules, old_path, cmaes)
        for value in vars(cmaes).values():
            if isinstance(value, type) and value.__module__ == cmaes.__name__:
                old.setattr(value, "__module__", old_path)
        run_cmaes(_toy, 10, (-5, 5), cfg, seed, tmp_path, stop_after=3)
    blob = (tmp_path / cmaes.CHECKPOINT_NAME).read_bytes()[40:]
    names = {arg for _op, arg, _pos in pickletools.genops(blob) if isinstance(arg, str)}
    assert old_path in names and cmaes.__name__ not in names
    assert old_path not in sys.modules
    resumed = run_cmaes(_toy, 10, (-5, 5), cfg, seed, tmp_path)
    assert [(g.best, g.best_genome) for g in resumed] == [(g.best, g.best_genome) for g in straight]


TINY_EVOLUTION = """
[experiment]
name = "tiny"
kind = "evolve"
seed = 7

[settings]
controller = {kind = "hebbian"}
world = {arena = "circular", trial_s = 10.0}
swarm_size = 4
repeats = 1
population = 6
generations = 4
"""


def test_a_checkpoint_in_the_store_loads_in_a_fresh_interpreter_and_is_resumed(tmp_path):
    """An evolution stopped after 2 of its 4 generations leaves its checkpoint where a store
    keeps an in-flight job's (<experiment>/<profile>/checkpoints/<job id>/cmaes.pkl, as
    results/published held them while its runs were in flight): it loads in a fresh
    interpreter (what a fresh clone does), and the runner resumes the job from it."""
    import json
    import subprocess
    import sys

    from hebbx.core.cmaes import CHECKPOINT_NAME
    from hebbx.runner import RunOptions, run_plan
    from hebbx.spec import build_plan, load_spec
    from hebbx.store import Store

    (tmp_path / "tiny.toml").write_text(TINY_EVOLUTION)
    plan = build_plan(load_spec(tmp_path / "tiny.toml"))
    (job,) = plan.jobs
    store = Store(tmp_path / "results")
    # what a worker killed after its second generation leaves behind
    ckpt_dir = store.checkpoint_dir("tiny", plan.profile, job.id)
    evolve_task(job.config, job.seed_sequence(), JobContext(checkpoint_dir=ckpt_dir), stop_after=2)
    found = sorted(store.root.glob("*/*/checkpoints/*/" + CHECKPOINT_NAME))
    assert found == [ckpt_dir / CHECKPOINT_NAME]  # not vacuous: there is one to load

    load = (
        "import json, sys; from hebbx.core.cmaes import load_checkpoint; "
        "saved = load_checkpoint(__import__('pathlib').Path(sys.argv[1])); "
        "print(json.dumps([[r.generation, r.best, r.wall_s] for r in saved['records']]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", load, str(found[0])], capture_output=True, text=True, check=True
    )
    saved = json.loads(out.stdout)
    whole = evolve_task(job.config, job.seed_sequence(), JobContext())["generations"]
    assert [g for g, _, _ in saved] == [0, 1]
    assert [b for _, b, _ in saved] == whole.column("best").to_pylist()[:2]

    summary = run_plan(plan, store, RunOptions(workers=0))
    assert summary.ok and summary.completed == 1
    stored = store.read_table("tiny", plan.profile, "generations")
    columns = [c for c in whole.column_names if c != "wall_s"]
    assert stored.select(columns).equals(whole.select(columns))
    # resumed, not run again: the first two generations keep the wall times measured before
    assert stored.column("wall_s").to_pylist()[:2] == [w for _, _, w in saved]
    assert not ckpt_dir.exists()  # committed: the checkpoint is gone


def test_checkpoints_name_the_module_the_classes_live_in(tmp_path):
    """A checkpoint names hebbx.core.cmaes, where its classes are; a fresh interpreter that
    imports only that module loads it."""
    import pickletools
    import subprocess
    import sys

    import hebbx.core.cmaes as cmaes

    cfg = CMAConfig(population=8, generations=6)
    run_cmaes(_toy, 10, (-5, 5), cfg, np.random.SeedSequence(4), tmp_path, stop_after=2)
    path = tmp_path / cmaes.CHECKPOINT_NAME
    names = {a for _op, a, _pos in pickletools.genops(path.read_bytes()[40:]) if isinstance(a, str)}
    assert "hebbx.core.cmaes" in names and not names & set(cmaes.OLD_PATHS)
    code = (
        "import sys\n"
        "from hebbx.core.cmaes import load_checkpoint\n"
        f"saved = load_checkpoint(__import__('pathlib').Path({str(path)!r}))\n"
        "record = saved['records'][0]\n"
        "assert type(record) is sys.modules['hebbx.core.cmaes'].Generation, type(record)\n"
        "assert len(saved['records']) == 2\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
