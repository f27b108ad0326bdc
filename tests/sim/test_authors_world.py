"""The authors' world (maps, starts, readings) against the formulas and rules written out here,
independently of hebbx.sim.maps and hebbx.sim.world."""

import math

import numpy as np
import pytest

from hebbx.control import make_controller
from hebbx.sim import WorldConfig, preset, spawn
from hebbx.sim.maps import light
from tests.sim.helpers import QUIET, first_inputs


def bimodal_formula(x, y, s=7.52):
    def g(px, py):
        return math.exp(-math.hypot(px - 15, py - 7.5) / s) + math.exp(
            -math.hypot(px - 15, py - 22.5) / s
        )

    return 255 * (g(x, y) - g(0, 0)) / (g(15, 7.5) - g(0, 0))


def rosenbrock_formula(x, y):
    u, v = -2 + 4 * x / 30, -1 + 4 * y / 30
    return 255 * ((1 - u) ** 2 + 100 * (v - u * u) ** 2) / 2509


POINTS = [
    (15.0, 15.0),
    (27.0, 15.0),
    (0.0, 0.0),
    (15.0, 7.5),
    (3.3, 28.1),
    (30.0, 30.0),
    (22.5, 15.0),
    (0.0, 30.0),
    (11.1, 4.4),
]


@pytest.mark.parametrize(("x", "y"), POINTS)
def test_bimodal_map_is_the_formula_fitted_to_the_authors_array(x, y):
    assert light(preset("bimodal"), x, y) == pytest.approx(bimodal_formula(x, y), abs=1e-9)


def test_bimodal_landmarks():
    bi = preset("bimodal")
    assert light(bi, 15.0, 7.5) == pytest.approx(255.0)
    assert light(bi, 0.0, 0.0) == pytest.approx(0.0, abs=1e-9)
    assert 150 < light(bi, 15.0, 15.0) < 155  # authors' array: 153.6 at the midpoint
    assert 40 < light(bi, 27.0, 15.0) < 45  # the start side is dark (array: 43.2)


@pytest.mark.parametrize(("x", "y"), POINTS)
def test_rosenbrock_reconstruction_is_the_written_formula(x, y):
    assert light(preset("rosenbrock"), x, y) == pytest.approx(rosenbrock_formula(x, y), abs=1e-9)


def test_rosenbrock_has_two_distant_maxima_and_a_dark_centre():
    ros = preset("rosenbrock")
    assert light(ros, 0.0, 0.0) == pytest.approx(255.0)
    assert light(ros, 30.0, 0.0) == pytest.approx(255.0 * 2501 / 2509)
    assert light(ros, 22.5, 15.0) == pytest.approx(0.0, abs=1e-9)  # f's minimum u = v = 1
    assert light(ros, 15.0, 7.5) == pytest.approx(255.0 / 2509)  # the valley: u = v = 0
    assert light(ros, 15.0, 15.0) < 30


def test_first_readings_stay_options():
    old_ros = preset("rosenbrock", light_map="rosenbrock_log")
    assert light(old_ros, 22.5, 15.0) == pytest.approx(255.0)  # the bright banana
    old_bi = preset("bimodal", light_map="bimodal_gauss")
    assert light(old_bi, 15.0, 15.0) == pytest.approx(150.0)


def test_moved_light_centre_and_radius_are_fields():
    text = preset("dynamic", switch_centre=(3.0, 3.0), switch_radius=15.0)
    step = text.switch_step
    assert light(text, 3.0, 3.0, t_step=step) == pytest.approx(255.0)
    assert light(text, 15.0, 15.0, t_step=step) == 0.0


@pytest.mark.parametrize(
    ("x", "y", "read_as"),
    [
        (31.0, 10.0, (0.0, 10.0)),
        (-0.5, 10.0, (0.0, 10.0)),
        (10.0, 31.0, (10.0, 0.0)),
        (-1.0, -1.0, (0.0, 0.0)),
        (5.0, 5.0, (5.0, 5.0)),
    ],
)
def test_offmap_wrap_reads_an_out_of_range_coordinate_as_index_0(x, y, read_as):
    for arena in ("linear", "circular", "bimodal"):
        wrap = preset(arena, offmap="wrap")
        assert light(wrap, x, y) == pytest.approx(light(preset(arena), *read_as))
    assert light(preset("linear", offmap="wrap"), 31.0, 4.0) == pytest.approx(255.0)
    if (x, y) != read_as:
        assert light(preset("linear"), x, y) == 0.0


def in_box(pos, cx, cy, half=1.5):
    return np.all(np.abs(pos - (cx, cy)) <= half + 1e-9)


def test_start_rules_of_the_authors_random_start():
    rng = np.random.default_rng(3)
    for _ in range(50):
        pos, _ = spawn(preset("linear"), 20, rng)
        centre = pos.mean(0)
        assert np.all(np.abs(pos[:, 0] - 27.0) <= 1.5)
        assert 3.0 - 1.5 <= centre[1] <= 27.0 + 1.5
        pos, _ = spawn(preset("bimodal"), 20, rng)
        assert np.all(np.abs(pos[:, 0] - 27.0) <= 1.5)
        pos, _ = spawn(preset("rosenbrock"), 20, rng)
        assert np.all((pos >= 3.0 - 1.5) & (pos <= 27.0 + 1.5))
        pos, _ = spawn(preset("circular"), 20, rng)
        assert abs(math.hypot(*(pos.mean(0) - 15.0)) - 12.0) < 1.5


def test_rosenbrock_starts_cover_the_arena_not_one_circle():
    rng = np.random.default_rng(4)
    centres = np.array([spawn(preset("rosenbrock"), 5, rng)[0].mean(0) for _ in range(400)])
    radii = np.hypot(*(centres - 15.0).T)
    assert radii.min() < 4.0 and radii.max() > 14.0  # not all on r = 12
    assert abs(centres.mean() - 15.0) < 1.0


def test_reality_gap_starts_inside_the_arena_about_3_5_m_from_the_source():
    cfg = preset("reality_gap")
    rng = np.random.default_rng(0)
    dists = []
    for _ in range(300):
        pos, _ = spawn(cfg, 10, rng)
        assert np.all((pos >= cfg.robot_radius - 1e-12) & (pos <= 8.0 - cfg.robot_radius + 1e-12))
        dists.append(np.hypot(*(pos - 4.0).T).mean())
    assert 2.8 < np.mean(dists) < 3.8


def test_presets_bundle_the_authors_code_and_default_to_the_text():
    assert preset("circular") == WorldConfig()
    code = preset("linear", "authors-code")
    assert (
        code.fault_prob,
        code.noise_on_empty,
        code.empty_distance,
        code.quantise,
        code.offmap,
    ) == (26 / 1339, True, 2.0, True, "wrap")
    assert code.light_map == "linear" and code.spawn_mode == "edge"
    assert code.dt == 0.1  # 20 Hz is the separate option dt = 0.05
    with pytest.raises(ValueError, match="preset"):
        preset("circular", "nosuch")
    ctrl = make_controller("hebbian", preset="authors-code")
    assert (ctrl.weight_init, ctrl.weight_share) == ("normal", "genome")


def test_quantised_readings_are_multiples_of_the_8_bit_step():
    cfg = QUIET.replace(quantise=True, noise=True, fault_prob=0.0)
    ctrl = make_controller("hebbian")
    rng = np.random.default_rng(5)
    pos = 15.0 + rng.uniform(-1.5, 1.5, (20, 2))
    x = first_inputs(cfg, ctrl, pos, rng.uniform(-np.pi, np.pi, 20), seed=2)[0]
    d = x[:, :4] + 1.0
    h = x[:, 4:8] * np.pi
    lt = (x[:, 8] + 1.0) * 127.5
    for values, full in ((d, 2.0), (h, 2 * np.pi), (lt, 255.0)):
        steps = values / full * 255.0
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert np.unique(np.round(lt)).size > 3  # noisy light, rounded: not a constant


def test_faulty_quadrants_read_exactly_empty_even_with_noise_on_empty():
    cfg = QUIET.replace(noise=True, noise_on_empty=True, fault_prob=1.0, quantise=True)
    ctrl = make_controller("hebbian")
    pos = np.array([[15.0, 15.0], [15.5, 15.0], [15.0, 15.5]])
    x = first_inputs(cfg, ctrl, pos, np.zeros(3))[0]
    np.testing.assert_array_equal(x[:, :4], 2.01 - 1.0)
    np.testing.assert_array_equal(x[:, 4:8], 0.0)
    # genuinely empty quadrants (no fault) get the noise when noise_on_empty
    lonely = QUIET.replace(noise=True, noise_on_empty=True, fault_prob=0.0)
    y = first_inputs(lonely, ctrl, pos[:1], np.zeros(1))[0]
    assert np.all(y[0, :4] != 2.01 - 1.0)
