"""Light maps, fitness, kinematics, collisions and spawning against their definitions."""

import math
import re

import numpy as np
import pytest

from hebbx.control import make_controller
from hebbx.sim import Recording, WorldConfig, preset, reset, rollout, spawn
from hebbx.sim.maps import light
from tests.sim.helpers import QUIET, parked_controller, state_at

PARKED = QUIET.replace(v_bias=0.0)


def test_circular_map_formula_and_zero_outside():
    cfg = WorldConfig()
    xs = np.array([15.0, 15.0 + 7.5, 15.0, 0.0, 30.0, -0.1, 30.1, 15.0])
    ys = np.array([15.0, 15.0, 3.0, 0.0, 15.0, 15.0, 15.0, 31.0])
    want = [
        255.0 * max(0.0, 1 - math.hypot(x - 15, y - 15) / 15)
        if 0 <= x <= 30 and 0 <= y <= 30
        else 0.0
        for x, y in zip(xs, ys, strict=True)
    ]
    np.testing.assert_allclose(light(cfg, xs, ys), want, atol=1e-12)


def test_linear_map_landmarks_and_dark_outside():
    lin = preset("linear")
    assert light(lin, 0.0, 10.0) == pytest.approx(255.0)
    assert light(lin, 30.0, 10.0) == pytest.approx(0.0)
    assert light(lin, 31.0, 10.0) == 0.0  # outside is dark, not the brightest cell


def test_dynamic_switch_moves_the_source_to_the_corner_at_300_s():
    cfg = preset("dynamic")
    before = light(cfg, 1.0, 1.0, t_step=cfg.switch_step - 1)
    after = light(cfg, 1.0, 1.0, t_step=cfg.switch_step)
    assert after == pytest.approx(255.0 * (1 - math.hypot(1, 1) / 30)) and before < 50
    # the authors' circle_corner_30x30: 75 at the arena centre, a gradient everywhere
    assert light(cfg, 15.0, 15.0, t_step=cfg.switch_step) == pytest.approx(
        255.0 * (1 - math.hypot(15, 15) / 30)
    )
    assert cfg.switch_step == 3000


def test_fitness_of_a_swarm_parked_at_the_centre_is_about_one():
    ctrl = parked_controller()
    grid = np.stack(np.meshgrid(np.arange(5) * 0.2, np.arange(4) * 0.2), -1).reshape(-1, 2)
    pos = 15.0 + grid - grid.mean(0)
    state = state_at(PARKED, ctrl, pos, np.zeros(len(pos)))
    out, _ = rollout(PARKED.replace(trial_s=5.0), ctrl, state)
    want = np.mean([1 - math.hypot(x - 15, y - 15) / 15 for x, y in pos])
    assert out.fitness()[0] == pytest.approx(want, abs=1e-12)
    assert out.fitness()[0] > 0.97
    np.testing.assert_allclose(out.pos, state.pos)  # parked means parked


def test_fitness_of_a_swarm_parked_at_r12_is_0_2():
    ctrl = parked_controller()
    angles = np.linspace(0, 2 * np.pi, 20, endpoint=False)
    pos = np.stack([15 + 12 * np.cos(angles), 15 + 12 * np.sin(angles)], -1)
    state = state_at(PARKED, ctrl, pos, np.zeros(20))
    out, _ = rollout(PARKED.replace(trial_s=5.0), ctrl, state)
    assert out.fitness()[0] == pytest.approx(0.2, abs=1e-12)


def test_straight_line_and_turn_match_unicycle_kinematics():
    ctrl = parked_controller()  # zero weights: outputs (0, 0), so v = v_bias, omega = 0
    cfg = QUIET.replace(collisions=False)
    state = state_at(cfg, ctrl, [(10.0, 10.0)], [0.3])
    out, _ = rollout(cfg, ctrl, state, 100)
    dist = 100 * 0.1 * 0.025
    np.testing.assert_allclose(
        out.pos[0, 0], [10 + dist * math.cos(0.3), 10 + dist * math.sin(0.3)], atol=1e-12
    )
    # full-turn output: o1 = tanh(w) from a 1-layer net reading the constant light input
    mlp = make_controller("mlp", depth=0)
    genome = np.zeros(mlp.genome_size)
    genome[9 + 8] = 5.0  # output 1 <- light input (= 1 at the centre)
    o1 = math.tanh(5.0)
    state = state_at(cfg, mlp, [(15.0, 15.0)], [0.0], genome=genome)
    out, _ = rollout(cfg.replace(v_bias=0.0), mlp, state, 1)
    omega = 0.628 * o1
    wheel = min(omega * 0.085 / 2, 0.147)
    assert out.heading[0, 0] == pytest.approx(wheel * 2 / 0.085 * 0.1, abs=1e-12)


def test_wheel_speed_cap():
    mlp = make_controller("mlp", depth=0)
    genome = np.zeros(mlp.genome_size)
    genome[8] = 50.0  # output 0 saturates: v = 0.1 + 0.025, under the cap of 0.147 m/s
    genome[9 + 8] = 50.0  # output 1 saturates: omega = 0.628 rad/s
    cfg = QUIET.replace(collisions=False)
    state = state_at(cfg, mlp, [(15.0, 15.0)], [0.0], genome=genome)
    out, _ = rollout(cfg, mlp, state, 1)
    left = min(max(0.125 - 0.628 * 0.0425, -0.147), 0.147)
    right = min(max(0.125 + 0.628 * 0.0425, -0.147), 0.147)
    assert right == 0.147  # the cap binds on the outer wheel
    v = (left + right) / 2
    assert out.pos[0, 0, 0] == pytest.approx(15.0 + v * 0.1, abs=1e-12)
    assert out.heading[0, 0] == pytest.approx((right - left) / 0.085 * 0.1, abs=1e-12)


def test_no_two_robots_overlap_after_any_step():
    ctrl = make_controller("hebbian")
    rng = np.random.default_rng(5)
    genomes = rng.uniform(-5, 5, (4, ctrl.genome_size))
    cfg = WorldConfig(spawn_box=1.0, spawn_min_separation=0.0)  # start piled up
    state = reset(cfg, ctrl, genomes, 40, np.random.SeedSequence(1).spawn(4))
    _, rec = rollout(cfg, ctrl, state, 300, Recording())
    pos = rec["pos"][:, 1:]  # every recorded row after the first step
    d = np.linalg.norm(pos[:, :, :, None, :] - pos[:, :, None, :, :], axis=-1)
    iu = np.triu_indices(40, 1)
    assert d[..., iu[0], iu[1]].min() >= 2 * 0.055 * (1 - 1e-9)


def test_collisions_with_cell_grid_too():
    ctrl = make_controller("baseline")
    genomes = np.random.default_rng(2).uniform(-1, 1, (1, ctrl.genome_size))
    cfg = WorldConfig(spawn_box=2.0, spawn_min_separation=0.0, grid_threshold=8)
    state = reset(cfg, ctrl, genomes, 120, [np.random.SeedSequence(4)])
    out, _ = rollout(cfg, ctrl, state, 20)
    d = np.linalg.norm(out.pos[0, :, None] - out.pos[0, None], axis=-1)
    assert d[np.triu_indices(120, 1)].min() >= 2 * 0.055 - 1e-6  # the grid path's bound


@pytest.mark.parametrize("n", [1, 20, 100])
def test_spawn_box_separation_and_determinism(n):
    cfg = WorldConfig()
    pos, heading = spawn(cfg, n, np.random.default_rng(7))
    again, _ = spawn(cfg, n, np.random.default_rng(7))
    np.testing.assert_array_equal(pos, again)
    centre = pos.mean(0)
    assert abs(math.hypot(centre[0] - 15, centre[1] - 15) - 12) < 1.5
    if n > 1:
        d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
        assert d[np.triu_indices(n, 1)].min() >= 0.2
    if n <= 20:  # a 3 x 3 m box around a point on the circle
        assert np.ptp(pos, axis=0).max() <= 3.0
    assert np.all((heading >= -np.pi) & (heading < np.pi))


def test_spawn_terminates_when_the_box_cannot_hold_the_swarm():
    pos, _ = spawn(WorldConfig(), 1000, np.random.default_rng(0))
    d2 = ((pos[:, None] - pos[None]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    assert d2.min() >= 0.04 - 1e-12


def test_linear_map_spawns_on_the_dark_side():
    pos, _ = spawn(preset("linear"), 20, np.random.default_rng(1))
    assert np.all(np.abs(pos[:, 0] - 27.0) <= 1.5)
    assert 3.0 - 1.5 <= pos[:, 1].mean() <= 27.0 + 1.5


def test_pressed_pile_on_the_grid_ends_each_step_within_the_overlap_bound():
    from hebbx.sim.collide import OVERLAP_BOUND

    ctrl = make_controller("hebbian")
    genomes = np.random.default_rng(3).uniform(-1, 1, (1, ctrl.genome_size))
    cfg = WorldConfig(spawn_box=0.8, spawn_min_separation=0.0, grid_threshold=8)
    state = reset(cfg, ctrl, genomes, 200, [np.random.SeedSequence(6)])  # far too dense
    for _ in range(4):  # from the first step on: over-relaxed sweeps spread it within the cap
        state, _ = rollout(cfg, ctrl, state, 1)
        d = np.linalg.norm(state.pos[0, :, None] - state.pos[0, None], axis=-1)
        assert 2 * 0.055 - d[np.triu_indices(200, 1)].min() <= OVERLAP_BOUND


@pytest.mark.parametrize(("n", "box", "sep"), [(300, 3.0, 0.2), (600, 1.0, 0.2), (400, 3.0, 0.0)])
def test_large_spawns_accept_exactly_what_the_all_pairs_check_accepts(monkeypatch, n, box, sep):
    """The cell-grid check of large swarms against the all-pairs one, start for start (the
    box also grows when crowded: 600 robots cannot fit 1 x 1 m at 0.2 m)."""
    import hebbx.sim.world as world

    cfg = WorldConfig(spawn_box=box, spawn_min_separation=sep)
    fast = spawn(cfg, n, np.random.default_rng(n))
    monkeypatch.setattr(world, "_SPAWN_GRID_ABOVE", 10**9)  # all-pairs for every size
    slow = spawn(cfg, n, np.random.default_rng(n))
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])
    if sep:
        d2 = ((fast[0][:, None] - fast[0][None]) ** 2).sum(-1)
        np.fill_diagonal(d2, np.inf)
        assert d2.min() >= sep**2


@pytest.mark.parametrize("n", [10, 20, 100])
def test_spawn_growth_zero_is_the_stored_start_draw_for_draw(n):
    """The default (power rule, growth 0) must draw exactly today's start: stored jobs re-run
    bit for bit. Spelled out: the 3 m box, whatever spawn_growth_from says."""
    today = spawn(WorldConfig(), n, np.random.default_rng(n))
    spelled = spawn(WorldConfig(spawn_growth=0.0, spawn_growth_from=7), n, np.random.default_rng(n))
    np.testing.assert_array_equal(today[0], spelled[0])
    np.testing.assert_array_equal(today[1], spelled[1])


@pytest.mark.parametrize(("k", "n"), [(0.5, 50), (1.0, 100), (1.0, 10)])
def test_spawn_box_side_grows_as_a_power_of_the_swarm_size(k, n):
    cfg = WorldConfig(
        spawn_growth=k, spawn_min_separation=0.4, spawn_mode="uniform", light_centre=(15, 15)
    )
    side = 3.0 * (n / 20) ** k
    pos, _ = spawn(cfg, n, np.random.default_rng(5))
    spread = np.ptp(pos, axis=0)
    assert spread.max() <= side  # inside one box of that side
    assert spread.min() >= 0.8 * side  # and filling it, not a smaller one
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    assert d[np.triu_indices(n, 1)].min() >= 0.4


def _whole_set_draws_that_keep_apart(n, side, separation, draws, rng):
    """The authors' `random_start` test, counted: uniform whole-set draws in a square of this
    side in which no pair is closer than the separation."""
    ok = 0
    rows, cols = np.triu_indices(n, 1)
    for start in range(0, draws, 5000):
        pts = rng.uniform(0.0, side, (min(5000, draws - start), n, 2))
        d2 = ((pts[:, rows] - pts[:, cols]) ** 2).sum(-1)
        ok += int((d2.min(axis=1) >= separation**2).sum())
    return ok


@pytest.mark.parametrize(("n", "chance"), [(10, 0.1), (20, 0.02)])
def test_rejection_side_is_where_the_authors_whole_set_draw_succeeds_that_often(n, chance):
    """At the computed side the whole-set rejection succeeds about as often as asked (the
    Poisson approximation is optimistic: within a factor 2 here), and a box 20% smaller
    succeeds far less often: the side is the threshold, not a loose bound."""
    from hebbx.sim.world import rejection_side

    side = rejection_side(n, 0.4, chance)
    rng = np.random.default_rng(11)
    draws = 60_000
    at_side = _whole_set_draws_that_keep_apart(n, side, 0.4, draws, rng) / draws
    smaller = _whole_set_draws_that_keep_apart(n, 0.8 * side, 0.4, draws, rng) / draws
    assert chance / 2 <= at_side <= chance * 1.2
    assert smaller < at_side / 2


def test_rejection_start_never_shrinks_below_the_box_and_grows_for_large_swarms():
    from hebbx.sim.world import rejection_side, spawn_side

    cfg = WorldConfig(spawn_scaling="rejection", spawn_min_separation=0.4)
    assert spawn_side(cfg, 10) == 3.0  # 10 robots fit the 3 m box at 0.4 m easily
    assert spawn_side(cfg, 100) == rejection_side(100, 0.4, 1e-4) > 3.0 * 100 / 20
    pos, _ = spawn(cfg.replace(spawn_mode="uniform"), 100, np.random.default_rng(2))
    assert np.ptp(pos, axis=0).max() <= spawn_side(cfg, 100)
    assert spawn_side(cfg, 1) == 3.0


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("spawn_scaling", "grow", "spawn_scaling: unknown rule"),
        ("spawn_growth", -1.0, "spawn_growth: must be >= 0"),
        ("spawn_growth_from", 0, "spawn_growth_from: must be >= 1"),
        ("spawn_rejection_chance", 1.0, "spawn_rejection_chance: must be in (0, 1)"),
    ],
)
def test_bad_start_rules_name_their_field(field, value, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        WorldConfig(**{field: value})
