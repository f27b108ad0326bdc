"""Same numbers whatever the thread count, and whether a world runs alone over all threads
(robot-parallel, run_steps_wide) or beside others (world-parallel, run_steps)."""

import numba
import numpy as np
import pytest

from hebbx.control import make_controller
from hebbx.sim import WorldConfig, reset, rollout

CTRL = make_controller("hebbian")


def _run(cfg, n_worlds, n_robots, steps, threads):
    genomes = np.random.default_rng(0).uniform(-1, 1, (n_worlds, CTRL.genome_size))
    state = reset(cfg, CTRL, genomes, n_robots, np.random.SeedSequence(2).spawn(n_worlds))
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        out, _ = rollout(cfg, CTRL, state, steps)
    finally:
        numba.set_num_threads(before)
    return out


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 threads")
@pytest.mark.parametrize("n_robots, threshold", [(300, 150), (40, 8)])
def test_one_big_world_gives_the_same_bits_on_1_and_2_threads(n_robots, threshold):
    cfg = WorldConfig(grid_threshold=threshold, spawn_box=2.0, spawn_min_separation=0.05)
    one = _run(cfg, 1, n_robots, 30, 1)  # one thread: world-parallel run_steps
    two = _run(cfg, 1, n_robots, 30, 2)  # two threads, one world: run_steps_wide
    for name in ("pos", "heading", "weights", "fitness_sum", "rng", "prev_out"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 threads")
def test_a_world_alone_equals_the_same_world_in_a_batch():
    cfg = WorldConfig(grid_threshold=20)
    batch = _run(cfg, 3, 60, 20, 2)  # 3 worlds on 2 threads: world-parallel
    alone = _run(cfg, 1, 60, 20, 2)  # the first of them alone: robot-parallel
    np.testing.assert_array_equal(batch.pos[0], alone.pos[0])
    np.testing.assert_array_equal(batch.fitness_sum[0], alone.fitness_sum[0])
