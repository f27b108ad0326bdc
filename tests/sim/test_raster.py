"""Raster light maps: arrays made here (none of the authors' files), read as the authors'
code reads theirs, in the compiled kernel and in `hebbx.sim.maps.light`."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.io
from PIL import Image

from hebbx.control import make_controller
from hebbx.sim import Recording, WorldConfig, raster, reset, rollout
from hebbx.sim.maps import light
from tests.sim.helpers import parked_controller, state_at


def authors_light(array, per_metre: float, x: float, y: float, wrap: bool) -> float:
    """EC_swarm's `Sensors.grad_sensor` at one point, written out: the index is
    ceil(coordinate x cells per metre) (a product, as they compute it: at a cell border it
    can differ in the last bit from a division by the cell size), the row from y, the
    column from x; an index outside the array is index 0, or under "zero" light 0."""
    col, row = math.ceil(x * per_metre), math.ceil(y * per_metre)
    rows, cols = array.shape
    if not 0 <= col < cols:
        if not wrap:
            return 0.0
        col = 0
    if not 0 <= row < rows:
        if not wrap:
            return 0.0
        row = 0
    return float(array[row, col])


def _raster_world(tmp_path, array, name="map.npy", **fields) -> WorldConfig:
    path = tmp_path / name
    np.save(path, array)
    return WorldConfig(light_map="raster", light_file=str(path), **fields)


def test_a_rasterised_circle_is_the_formula_within_one_cell_of_light(tmp_path):
    side, radius, cells = 30.0, 15.0, 750  # the authors' circle_30x30: 4 cm cells
    cell = side / cells
    centres = (np.arange(cells) - 0.5) * cell  # column j holds x in ((j - 1) cell, j cell]
    x, y = np.meshgrid(centres, centres)
    circle = 255.0 * np.maximum(0.0, 1.0 - np.hypot(x - 15.0, y - 15.0) / radius)
    formula = WorldConfig()
    rastered = _raster_world(tmp_path, circle)
    # the last 4 cm of the arena read index 750: off the array, by the authors' rule
    px, py = np.random.default_rng(0).uniform(0.0, side - cell, (2, 20_000))
    gap = np.abs(light(rastered, px, py) - light(formula, px, py))
    # A point lies within half a cell's diagonal of its cell's centre, where the two agree,
    # and the cone's light changes by 255 / radius per metre.
    assert gap.max() <= 255.0 * cell / radius
    assert gap.max() > 0.0  # a raster, not the formula again


@pytest.mark.parametrize("offmap", ["zero", "wrap"])
# 75 cells over 3 m: the authors' 25 per metre, where x * 25 and x / 0.04 part at borders
@pytest.mark.parametrize("shape, light_cell", [((6, 6), None), ((4, 7), 0.5), ((75, 75), None)])
def test_the_index_rule_at_cell_borders_and_off_the_map(tmp_path, offmap, shape, light_cell):
    rng = np.random.default_rng(1)
    array = rng.uniform(1.0, 255.0, shape)  # no 0: a zero read is an off-map read
    arena = 3.0
    cfg = _raster_world(
        tmp_path,
        array,
        arena_size=arena,
        light_cell=light_cell,
        offmap=offmap,
        spawn_box=1.0,
        spawn_min_separation=0.0,
    )
    per_metre = 1.0 / light_cell if light_cell else shape[1] / arena
    # every cell border from two cells before the array to three after it, a hair either
    # side of each, the cells' middles, and points far off the map
    borders = np.arange(-2, max(shape) + 4) / per_metre
    coords = np.concatenate(
        [
            borders,
            np.nextafter(borders, -np.inf),
            np.nextafter(borders, np.inf),
            borders + 0.5 / per_metre,
            [-0.0, -1e300, 1e300],
        ]
    )
    xs, ys = (g.ravel() for g in np.meshgrid(coords, coords))
    wrap = offmap == "wrap"
    expected = np.array(
        [authors_light(array, per_metre, x, y, wrap) for x, y in zip(xs, ys, strict=True)]
    )
    np.testing.assert_array_equal(light(cfg, xs, ys), expected)
    assert (expected == 0.0).any() != wrap  # "zero" reads some 0s, "wrap" none
    # the kernel's own reading: robots parked on a sample of the finite points
    near = np.flatnonzero(np.abs(xs) + np.abs(ys) < 100.0)
    pick = rng.choice(near, 120, replace=False)
    ctrl = parked_controller()
    state = state_at(cfg, ctrl, np.stack([xs[pick], ys[pick]], axis=1), np.zeros(pick.size))
    _, rec = rollout(cfg, ctrl, state, 1, Recording())
    np.testing.assert_array_equal(rec["light"][0, 0], expected[pick])


def test_mat_npy_and_png_of_one_array_give_the_same_world(tmp_path):
    array = np.random.default_rng(2).integers(0, 256, (60, 60), dtype=np.uint8)
    np.save(tmp_path / "m.npy", array)
    scipy.io.savemat(tmp_path / "m.mat", {"I": array.astype(np.float64)})  # as MATLAB's doubles
    Image.fromarray(array).save(tmp_path / "m.png")
    ctrl = make_controller("hebbian")
    genomes = np.random.default_rng(3).uniform(-1, 1, (3, ctrl.genome_size))
    runs, hashes = [], set()
    for name in ("m.npy", "m.mat", "m.png"):
        read, sha = raster.read(tmp_path / name)
        np.testing.assert_array_equal(read, array)
        hashes.add(sha)
        cfg = WorldConfig(light_map="raster", light_file=str(tmp_path / name), trial_s=20.0)
        state = reset(cfg, ctrl, genomes, 10, np.random.SeedSequence(4).spawn(3))
        state, rec = rollout(cfg, ctrl, state, record=Recording(every=5))
        runs.append((state.pos, state.heading, state.fitness_sum, rec["light"]))
    assert len(hashes) == 3  # three files, three job identities, one world
    assert runs[0][2].min() > 0.0
    for other in runs[1:]:
        for a, b in zip(runs[0], other, strict=True):
            np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))


def test_a_16_bit_png_is_scaled_to_0_255(tmp_path):
    levels = np.array([[0, 257, 65535], [32896, 514, 0]], dtype=np.uint16)
    Image.fromarray(levels).save(tmp_path / "deep.png")
    read, _ = raster.read(tmp_path / "deep.png")
    np.testing.assert_allclose(read, levels / 257.0, rtol=1e-15)


def test_a_file_changed_under_a_world_is_refused(tmp_path):
    cfg = _raster_world(tmp_path, np.full((4, 4), 100.0))
    _, sha = raster.read(cfg.light_file)
    pinned = cfg.replace(light_sha256=sha)
    assert raster.lookup(pinned)[0][0, 0] == 100.0
    np.save(cfg.light_file, np.full((4, 4), 101.0))
    with pytest.raises(raster.RasterError, match="the file changed"):
        raster.lookup(pinned)
    named_only = pinned.replace(light_file=None)
    with pytest.raises(raster.RasterError, match="give the file"):
        light(named_only, 1.0, 1.0)


def test_a_same_size_rewrite_with_the_same_time_stamp_is_seen(tmp_path):
    """The pin must see any change of the bytes: a rewrite in place, of the same size, whose
    modification time is set back to the old one (as within one time-stamp tick)."""
    import hashlib
    import os

    cfg = _raster_world(tmp_path, np.full((4, 4), 100.0))
    first, sha = raster.read(cfg.light_file)
    stamp = os.stat(cfg.light_file)
    np.save(cfg.light_file, np.full((4, 4), 101.0))
    os.utime(cfg.light_file, ns=(stamp.st_atime_ns, stamp.st_mtime_ns))
    assert os.stat(cfg.light_file).st_size == stamp.st_size
    second, sha_again = raster.read(cfg.light_file)
    assert second[0, 0] == 101.0 and first[0, 0] == 100.0
    assert sha_again == hashlib.sha256(open(cfg.light_file, "rb").read()).hexdigest() != sha
    with pytest.raises(raster.RasterError, match="the file changed"):
        raster.lookup(cfg.replace(light_sha256=sha))


@pytest.mark.parametrize(
    "fields, problem",
    [
        ({"light_map": "raster"}, "light_file: required with light_map = 'raster'"),
        ({"light_file": "x.npy"}, "light_file: only for light_map = 'raster'"),
        ({"light_cell": 0.1}, "light_cell: only for light_map = 'raster'"),
        (
            {"light_map": "raster", "light_file": "x.npy", "light_cell": 0.0},
            "light_cell: must be > 0",
        ),
        ({"light_map": "raster", "light_sha256": "abc"}, "light_sha256: not a SHA-256"),
    ],
)
def test_raster_fields_are_checked(fields, problem):
    with pytest.raises(ValueError, match=problem):
        WorldConfig(**fields)


def test_a_raster_world_switches_to_the_moved_light(tmp_path):
    cfg = _raster_world(tmp_path, np.full((30, 30), 7.0), switch_time_s=1.0)
    moved = WorldConfig(switch_time_s=1.0)
    points = np.array([3.0, 15.0, 29.0])
    assert (light(cfg, points, points, 0) == 7.0).all()
    np.testing.assert_array_equal(
        light(cfg, points, points, cfg.switch_step), light(moved, points, points, cfg.switch_step)
    )
