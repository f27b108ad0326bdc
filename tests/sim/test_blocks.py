"""The 4-robot blocks (hebbx.core._simd) give each robot the bits of the one-robot path: the
network and the all-pairs neighbour search, over ranges whose blocks end early."""

import math

import numpy as np
import pytest

from hebbx.control.network import forward_range
from hebbx.sim.neighbours import nearest_pairs
from tests.sim.helpers import QUIET, first_inputs, parked_controller


def _forward(w, x, rules, sizes, lo_hi_pairs, plastic):
    sizes = np.asarray(sizes, dtype=np.int64)
    acts = np.zeros(sizes.size - 1, dtype=np.int64)
    n = w.shape[1]
    act = np.zeros((sizes.size, int(sizes.max()), n))
    out = np.zeros((int(sizes[-1]), n))
    for lo, hi in lo_hi_pairs:
        forward_range(x, w, rules, sizes, acts, plastic, 0.1, act, np.zeros(n), out, lo, hi)
    return out


@pytest.mark.parametrize("n", [1, 4, 7, 20, 23])
@pytest.mark.parametrize("sizes", [(9, 9, 9, 2), (11, 7, 2)])
def test_network_blocks_equal_one_robot_at_a_time(n, sizes):
    rng = np.random.default_rng(n)
    p = sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=False))
    w0 = rng.normal(0, 2, (p, n))
    rules = rng.uniform(-1, 1, 4 * p)
    x = rng.uniform(-1, 1, (sizes[0], n))
    for plastic in (False, True):
        w_block, w_one = w0.copy(), w0.copy()
        out_block = _forward(w_block, x, rules, sizes, [(0, n)], plastic)
        out_one = _forward(w_one, x, rules, sizes, [(b, b + 1) for b in range(n)], plastic)
        np.testing.assert_array_equal(out_block, out_one)
        np.testing.assert_array_equal(w_block, w_one)


def _nearest(px, py, heading, lo_hi_pairs, sensor_range=2.0):
    n = px.size
    best_d2 = np.full((n, 4), -7.0)
    best_j = np.full((n, 4), -7, dtype=np.int64)
    key = np.empty(n, dtype=np.int64)
    quad = np.empty(n, dtype=np.int64)
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    for lo, hi in lo_hi_pairs:
        nearest_pairs(
            lo, hi, n, px, py, np.arange(n), cos_h, sin_h, sensor_range**2, best_d2, best_j,
            key, quad,
        )  # fmt: skip
    return best_d2, best_j


@pytest.mark.parametrize("n", [5, 13, 40])
def test_neighbour_blocks_equal_one_robot_at_a_time(n):
    # a lattice: exact ties in distance, bearings on quadrant edges, a pair at exactly the
    # range, coincident robots
    rng = np.random.default_rng(n)
    px = rng.integers(0, 5, n) * 0.5
    py = rng.integers(0, 5, n) * 0.5
    heading = rng.choice([0.0, math.pi / 4, math.pi / 2, -3 * math.pi / 4], n)
    block = _nearest(px, py, heading, [(0, n)])
    one = _nearest(px, py, heading, [(i, i + 1) for i in range(n)])
    np.testing.assert_array_equal(block[0], one[0])
    np.testing.assert_array_equal(block[1], one[1])
    assert (block[1] >= -1).all()


def test_grid_blocks_equal_all_pairs_on_a_dense_lattice():
    # many robots per cell, so the grid search forms blocks; lattice positions give exact
    # ties, which the grid (candidates in cell order) must break by index as all-pairs does
    rng = np.random.default_rng(5)
    n = 200
    pos = 10.0 + rng.integers(0, 12, (n, 2)) * 0.25
    heading = rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 4], n)
    ctrl = parked_controller()
    pairs = first_inputs(QUIET.replace(grid_threshold=10**6), ctrl, pos, heading)
    grid = first_inputs(QUIET.replace(grid_threshold=1), ctrl, pos, heading)
    np.testing.assert_array_equal(pairs, grid)
