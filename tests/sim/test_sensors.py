"""The kernel's 9 sensors against a plain per-robot loop (tests/sim/reference.py)."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hebbx.sim import WorldConfig
from tests.sim.helpers import QUIET, first_inputs, parked_controller
from tests.sim.reference import circular_light, sensors, wrap

CTRL = parked_controller()
EDGES_DEG = (-135.0, -45.0, 45.0, 135.0, 180.0, -180.0)


def _near_degenerate(pos, heading):
    """Configurations where float rounding may legitimately decide differently: a bearing on
    a quadrant edge, a distance on the range limit, two neighbours equally near, a relative
    heading of +-pi."""
    n = len(pos)
    for i in range(n):
        dists = []
        for j in range(n):
            if i == j:
                continue
            dx, dy = pos[j][0] - pos[i][0], pos[j][1] - pos[i][1]
            d = math.hypot(dx, dy)
            if abs(d - 2.0) < 1e-9 or d < 1e-9:
                return True
            if abs(abs(heading[j] - heading[i]) - math.pi) < 1e-9:
                return True  # relative heading +-pi: the same angle, either sign is right
            b = math.degrees(wrap(math.atan2(dy, dx) - heading[i]))
            if min(abs(b - e) for e in EDGES_DEG) < 1e-7:
                return True
            dists.append(d)
        dists.sort()
        if any(b - a < 1e-9 for a, b in zip(dists, dists[1:], strict=False)):
            return True
    return False


@settings(max_examples=150, deadline=None)
@given(
    st.integers(1, 12).flatmap(
        lambda n: st.tuples(
            st.lists(
                st.tuples(st.floats(12.0, 17.0), st.floats(12.0, 17.0)), min_size=n, max_size=n
            ),
            st.lists(st.floats(-math.pi, math.pi, exclude_max=True), min_size=n, max_size=n),
        )
    )
)
def test_sensors_match_per_robot_loop(config):
    pos, heading = config
    assume(not _near_degenerate(pos, heading))
    got = first_inputs(QUIET, CTRL, pos, heading)[0]
    light = [circular_light(x, y) for x, y in pos]
    want = np.array(sensors(pos, heading, light))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "offset, quadrant",
    [
        ((1.0, 0.0), 0),
        ((1.0, -1.0), 0),  # bearing 0 and -45 deg: front
        ((1.0, 1.0), 1),
        ((0.0, 1.0), 1),  # 45 and 90: left
        ((-1.0, 1.0), 2),
        ((-1.0, 0.0), 2),  # 135 and 180: back
        ((-1.0, -1.0), 3),
        ((0.0, -1.0), 3),  # -135 and -90: right
    ],
)
def test_quadrant_boundaries_follow_half_open_intervals(offset, quadrant):
    pos = [(15.0, 15.0), (15.0 + offset[0], 15.0 + offset[1])]
    inputs = first_inputs(QUIET, CTRL, pos, [0.0, 0.5])[0, 0]
    d = math.hypot(*offset)
    expect_dist = [1.01] * 4
    expect_dist[quadrant] = d - 1.0
    expect_head = [0.0] * 4
    expect_head[quadrant] = 0.5 / math.pi
    np.testing.assert_allclose(inputs[:4], expect_dist, atol=1e-12)
    np.testing.assert_allclose(inputs[4:8], expect_head, atol=1e-12)


def test_range_limit_is_inclusive_and_empty_reads_2_01():
    pos = [(10.0, 10.0), (12.0, 10.0), (10.0, 7.999999)]  # 2 m ahead; 2.000001 m to the right
    inputs = first_inputs(QUIET, CTRL, pos, [0.0, 0.0, 0.0])[0, 0]
    assert inputs[0] == pytest.approx(1.0)  # d' = 2 - 1
    assert inputs[3] == pytest.approx(1.01)  # right quadrant: nothing within range
    assert inputs[1] == pytest.approx(1.01) and inputs[2] == pytest.approx(1.01)


def test_lonely_robot_sees_only_light():
    inputs = first_inputs(QUIET, CTRL, [(15.0, 15.0)], [1.0])[0, 0]
    np.testing.assert_allclose(inputs[:4], 1.01)
    np.testing.assert_allclose(inputs[4:8], 0.0)
    assert inputs[8] == pytest.approx(1.0)  # 255 at the centre


def _pair_worlds(n_worlds):
    """Each world: robot 0 with a neighbour 1 m ahead; all other quadrants empty."""
    pos = np.tile([[15.0, 15.0], [16.0, 15.0]], (n_worlds, 1, 1))
    return pos, np.zeros((n_worlds, 2))


def test_faulty_empty_readings_rate():
    n_worlds = 4000
    pos, heading = _pair_worlds(n_worlds)
    cfg = QUIET.replace(fault_prob=0.2)
    front = first_inputs(cfg, CTRL, pos, heading)[:, 0, 0]
    faulty = np.isclose(front, 1.01)
    assert np.isclose(front[~faulty], 0.0).all()
    # binomial: 4000 draws at p = 0.2 have sd 0.0063; 5 sd
    assert abs(faulty.mean() - 0.2) < 0.032


def test_noise_standard_deviations():
    n_worlds = 4000
    pos, heading = _pair_worlds(n_worlds)
    cfg = WorldConfig(fault_prob=0.0)
    got = first_inputs(cfg, CTRL, pos, heading)[:, 0]
    dist_noise = got[:, 0] - 0.0  # true d' = 1 - 1
    head_noise = got[:, 4] * math.pi
    light_noise = (got[:, 8] + 1.0) * 127.5 - circular_light(15.0, 15.0)
    for sample, sd in ((dist_noise, 0.0046), (head_noise, 0.043), (light_noise, 12.75)):
        assert abs(sample.mean()) < 5 * sd / math.sqrt(n_worlds)
        assert abs(sample.std(ddof=1) / sd - 1) < 0.06  # chi-square sd of the ratio ~ 0.011
    # empty quadrants read exactly by default (noise_on_empty is an option)
    np.testing.assert_array_equal(got[:, 1], 2.01 - 1.0)


def test_grid_search_equals_all_pairs():
    rng = np.random.default_rng(3)
    n = 150
    pos = rng.uniform(5, 25, (n, 2))
    heading = rng.uniform(-math.pi, math.pi, n)
    pairs = first_inputs(QUIET.replace(grid_threshold=10**6), CTRL, pos, heading)
    grid = first_inputs(QUIET.replace(grid_threshold=1), CTRL, pos, heading)
    np.testing.assert_array_equal(pairs, grid)


def test_grid_sees_a_neighbour_at_exactly_the_range():
    # (9 - x0) rounds to 6.0 while (7 - x0) stays below 4: without a margin on the cell side
    # the robots at x = 7 and x = 9 fall two cells apart, and the grid missed a neighbour
    # 2.0 m ahead that the all-pairs search (and the per-robot loop) sees
    pos = np.array([(3.0000000000000004, 5.0), (7.0, 5.0), (9.0, 5.0)])
    heading = np.zeros(3)
    want = sensors(pos, heading, [0.0] * 3)
    for threshold in (0, 10**6):
        got = first_inputs(QUIET.replace(grid_threshold=threshold), CTRL, pos + 0.0, heading)
        assert got[0, 1, 0] == pytest.approx(2.0 - 1.0)  # the middle robot's front: 2.0 m
        np.testing.assert_allclose(got[0, :, :8], np.array(want)[:, :8], atol=1e-12)
