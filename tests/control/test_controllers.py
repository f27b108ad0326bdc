"""Controller kinds and the Hebbian ABCD update against the formula, weight for weight."""

import math

import numpy as np
import pytest

from hebbx.control import batch_forward_update, make_controller
from hebbx.sim import Recording, WorldConfig, reset, rollout
from tests.sim.reference import forward, hebbian_layer_update


@pytest.mark.parametrize(
    "kind, options, genome_size",
    [
        ("hebbian", {}, 4 * (81 + 81 + 18)),
        ("baseline", {}, 180),
        ("baseline_a", {}, 360),
        ("recurrent", {}, 11 * 9 + 81 + 18),
        ("mlp", {"depth": 1, "width": 3}, 9 * 3 + 3 * 2),
        ("mlp", {"depth": 3, "width": 36}, 9 * 36 + 36 * 36 * 2 + 36 * 2),
    ],
)
def test_genome_sizes(kind, options, genome_size):
    assert make_controller(kind, **options).genome_size == genome_size


def test_bounds_only_for_rules():
    assert make_controller("hebbian").bounds == (-5.0, 5.0)
    assert make_controller("baseline").bounds is None


def test_unknown_kind_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown kind 'hebian'"):
        make_controller("hebian")


def _layers(flat, sizes):
    out, off = [], 0
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        out.append(flat[off : off + a * b].reshape(b, a).tolist())
        off += a * b
    return out


def test_batch_update_matches_formula_for_every_layer():
    ctrl = make_controller("hebbian")
    rng = np.random.default_rng(0)
    p = ctrl.n_weights
    rules = rng.uniform(-5, 5, 4 * p)
    weights = rng.uniform(-1, 1, (p, 3))  # three members
    x = rng.uniform(-1, 1, (3, 9))
    before = weights.copy()
    out = batch_forward_update(x, weights, rules, ctrl.sizes, True, 0.1)
    a, b, c, d = (_layers(rules[k * p : (k + 1) * p], ctrl.sizes) for k in range(4))
    for m in range(3):
        layers = _layers(before[:, m], ctrl.sizes)
        acts = forward(layers, x[m])
        np.testing.assert_allclose(out[m], acts[-1], atol=1e-14)
        want = [
            hebbian_layer_update(layers[l], acts[l], acts[l + 1], a[l], b[l], c[l], d[l])
            for l in range(3)
        ]
        flat = np.concatenate([np.ravel(w) for w in want])
        np.testing.assert_allclose(weights[:, m], flat, rtol=0, atol=1e-13)


def test_kernel_applies_the_update_after_the_action():
    """Weights recorded at steps 0 and 1 of a trial differ by exactly the ABCD update computed
    from the inputs the robot saw at step 0 (and the weights before it)."""
    ctrl = make_controller("hebbian")
    cfg = WorldConfig()
    genome = np.random.default_rng(1).uniform(-5, 5, ctrl.genome_size)
    state = reset(cfg, ctrl, genome[None], 5, [np.random.SeedSequence(2)])
    _, rec = rollout(cfg, ctrl, state, 2, Recording(weights=True, inputs=True))
    p = ctrl.n_weights
    a, b, c, d = (_layers(genome[k * p : (k + 1) * p], ctrl.sizes) for k in range(4))
    for robot in range(5):
        layers = _layers(rec["weights"][0, 0, robot], ctrl.sizes)
        acts = forward(layers, rec["inputs"][0, 0, robot])
        want = [
            hebbian_layer_update(layers[l], acts[l], acts[l + 1], a[l], b[l], c[l], d[l])
            for l in range(3)
        ]
        np.testing.assert_allclose(
            rec["weights"][0, 1, robot], np.concatenate([np.ravel(w) for w in want]), atol=1e-12
        )


def test_baseline_weights_stay_fixed_and_shared():
    ctrl = make_controller("baseline")
    genome = np.random.default_rng(3).normal(size=ctrl.genome_size)
    state = reset(WorldConfig(), ctrl, genome[None], 4, [np.random.SeedSequence(0)])
    out, _ = rollout(WorldConfig(), ctrl, state, 20)
    np.testing.assert_array_equal(out.weights[0], np.tile(genome[:, None], (1, 4)))


def test_hebbian_initial_weights_uniform_and_independent_per_robot():
    ctrl = make_controller("hebbian")
    weights, rules, _, _ = ctrl.init_robots(
        np.zeros(ctrl.genome_size), 200, np.random.default_rng(0)
    )
    assert weights.shape == (200, 180)
    assert weights.min() >= -1 and weights.max() <= 1
    assert abs(weights.mean()) < 0.01 and abs(weights.var() - 1 / 3) < 0.01
    assert not np.allclose(weights[0], weights[1])
    shared = ctrl.replace(weight_init="normal", weight_share="trial")
    w2, *_ = shared.init_robots(np.zeros(ctrl.genome_size), 5, np.random.default_rng(0))
    assert np.all(w2 == w2[0]) and abs(w2.std() - 0.1) < 0.03
    with pytest.raises(ValueError, match="weight_share"):
        ctrl.replace(weight_init="normal_shared")


def test_genome_shared_initial_weights_are_one_draw_for_every_robot_and_repeat():
    from hebbx.tasks.swarm import trial_fitness

    ctrl = make_controller("hebbian", preset="authors-code")
    genomes = np.random.default_rng(0).uniform(-1, 1, (3, ctrl.genome_size))
    cfg = WorldConfig(trial_s=0.1)
    seen = {}

    def spy(cfg_, controller, worlds, n, seeds, genome_of=None):
        state = reset(cfg_, controller, worlds, n, seeds, genome_of)
        seen["weights"] = state.weights.copy()
        return state

    import hebbx.sim.world as world  # trial_fitness imports reset from here when it runs

    original = world.reset
    world.reset = spy
    try:
        trial_fitness(ctrl, genomes, cfg, 1, swarm_size=4, repeats=3)
    finally:
        world.reset = original
    w = seen["weights"]  # (9 worlds, P, 4 robots)
    for g in range(3):
        block = w[3 * g : 3 * g + 3]
        assert np.all(block == block[0, :, :1])  # every robot of every repeat: one draw
        assert abs(block[0, :, 0].std() - 0.1) < 0.03
    assert not np.allclose(w[0], w[3])  # another genome, another draw
    # the per-robot default differs robot by robot and repeat by repeat
    per_robot = make_controller("hebbian")
    state = reset(
        cfg, per_robot, genomes[[0, 0]], 4, np.random.SeedSequence(1).spawn(2), np.array([0, 0])
    )
    assert not np.allclose(state.weights[0], state.weights[1])
    assert not np.allclose(state.weights[0, :, 0], state.weights[0, :, 1])


def test_reservoir_baseline_is_the_authors_numpy_network():
    """Controllers.NumpyNetwork(reservoir=True): softplus(W_h x) -> sigmoid(W_o h), the
    second output 2 s - 1; only W_o (18 weights) is evolved."""
    from hebbx.control import batch_forward_update

    ctrl = make_controller("baseline_reservoir")
    assert ctrl.genome_size == 81 + 18
    np.testing.assert_array_equal(ctrl.evolved_index, np.arange(81, 99))
    rng = np.random.default_rng(2)
    genome = ctrl.reservoir_genome(rng)
    assert np.all(genome[81:] == 0) and np.all(np.abs(genome[:81]) <= 1)
    genome[81:] = rng.normal(size=18)
    x = rng.uniform(-1, 1, (7, 9))
    w_h, w_o = genome[:81].reshape(9, 9), genome[81:].reshape(2, 9)
    hidden = np.log(1 + np.exp(x @ w_h.T))
    out = 1 / (1 + np.exp(-(hidden @ w_o.T)))
    out[:, 1] = out[:, 1] * 2 - 1
    weights = np.tile(genome[:, None], (1, 7))
    got = batch_forward_update(
        x, weights, np.zeros(0), ctrl.sizes, False, acts=ctrl.activation_codes
    )
    np.testing.assert_allclose(got, out, rtol=1e-12, atol=1e-14)
    pair = make_controller("baseline_a_reservoir")
    np.testing.assert_array_equal(
        pair.evolved_index, np.concatenate([np.arange(81, 99), np.arange(180, 198)])
    )
    two = pair.reservoir_genome(np.random.default_rng(0))
    assert not np.allclose(two[:81], two[99:180])  # each network its own reservoir


def test_baseline_a_assigns_sub_groups_50_50():
    ctrl = make_controller("baseline_a")
    genome = np.concatenate([np.zeros(180), np.ones(180)])
    for seed in range(5):
        weights, _, _, group = ctrl.init_robots(genome, 20, np.random.default_rng(seed))
        assert (group == 0).sum() == 10 and (group == 1).sum() == 10
        np.testing.assert_array_equal(weights[:, 0], group.astype(float))


def test_recurrent_feeds_back_previous_outputs():
    ctrl = make_controller("recurrent")
    genome = np.random.default_rng(4).normal(size=ctrl.genome_size)
    cfg = WorldConfig(noise=False, fault_prob=0.0)
    state = reset(cfg, ctrl, genome[None], 3, [np.random.SeedSequence(5)])
    _, rec = rollout(cfg, ctrl, state, 3, Recording(inputs=True))
    assert np.all(rec["inputs"][0, 0, :, 9:] == 0.0)  # no previous output at t = 0
    layers = _layers(genome, ctrl.sizes)
    for robot in range(3):
        out0 = forward(layers, rec["inputs"][0, 0, robot])[-1]
        np.testing.assert_allclose(rec["inputs"][0, 1, robot, 9:], out0, atol=1e-14)


def test_network_tanh_matches_math_tanh_over_a_wide_range():
    ctrl = make_controller("mlp", depth=0)
    xs = np.concatenate([np.linspace(-40, 40, 2001), [0.0, -0.0, 1e-12, -1e-300]])
    weights = np.zeros((ctrl.n_weights, xs.size))
    weights[0, :] = xs  # output 0 <- input 0 with weight x, input 0 = 1
    inputs = np.zeros((xs.size, 9))
    inputs[:, 0] = 1.0
    out = batch_forward_update(inputs, weights, np.zeros(0), ctrl.sizes, False)
    np.testing.assert_allclose(out[:, 0], [math.tanh(v) for v in xs], rtol=0, atol=4e-16)


def test_baseline_a_ratio_retests_fix_the_sub_group_sizes():
    genome = np.concatenate([np.zeros(180), np.ones(180)])
    for split, n_first in ((1.0, 20), (0.75, 15), (0.25, 5), (0.0, 0)):
        ctrl = make_controller("baseline_a", group_split=split)
        _, _, _, group = ctrl.init_robots(genome, 20, np.random.default_rng(1))
        assert (group == 0).sum() == n_first


def test_baseline_a_switch_follows_the_light_bands():
    """Deployed Baseline-A re-draws its network from the light reading: P(network 0) is
    1.0 above 229, 0.75 in (178, 229], 0.5 in (127, 178], 0.25 at or below 127."""
    ctrl = make_controller("baseline_a", switch_interval_s=0.1)
    genome = np.concatenate([np.zeros(180), np.ones(180)])
    cfg = WorldConfig(noise=False, fault_prob=0.0, v_bias=0.0, collisions=False)
    # radius r from the centre reads 255 (1 - r / 15): pick one point per band
    for light, p_first in ((240.0, 1.0), (200.0, 0.75), (150.0, 0.5), (100.0, 0.25)):
        r = 15.0 * (1 - light / 255.0)
        n_worlds = 2000
        state = reset(
            cfg,
            ctrl,
            np.tile(genome, (n_worlds, 1)),
            1,
            np.random.SeedSequence(int(light)).spawn(n_worlds),
        )
        state.pos[:] = (15.0 + r, 15.0)
        out, _ = rollout(cfg, ctrl, state, 1)
        share = (out.group == 0).mean()
        sd = np.sqrt(p_first * (1 - p_first) / n_worlds) + 1e-9
        assert abs(share - p_first) <= 5 * sd
        # the robot runs the weights of the network it drew
        np.testing.assert_array_equal(out.weights[:, 0, 0], out.group[:, 0].astype(float))


def test_baseline_a_redraws_every_control_step_by_default_interval_0():
    genome = np.concatenate([np.zeros(180), np.ones(180)])
    cfg = WorldConfig(noise=False, fault_prob=0.0, v_bias=0.0, collisions=False)
    for interval, draws in ((0.0, 10), (0.5, 2), (None, 0)):
        ctrl = make_controller("baseline_a", switch_interval_s=interval)
        state = reset(cfg, ctrl, genome[None], 400, [np.random.SeedSequence(3)])
        state.pos[:] = (15.0 + 15.0 * (1 - 150 / 255), 15.0)  # P(green) = 0.5
        state.heading[:] = 0.0
        changed = 0
        for _ in range(10):
            before = state.group.copy()
            state, _ = rollout(cfg, ctrl, state, 1)
            changed += int(np.any(state.group != before))
        assert changed == draws


def test_baseline_a_green_set_picks_the_near_light_network():
    genome = np.concatenate([np.zeros(180), np.ones(180)])
    cfg = WorldConfig(noise=False, fault_prob=0.0, v_bias=0.0, collisions=False)
    for green in (0, 1):
        ctrl = make_controller("baseline_a", switch_interval_s=0.1, green_set=green)
        state = reset(cfg, ctrl, np.tile(genome, (50, 1)), 1, np.random.SeedSequence(9).spawn(50))
        state.pos[:] = (15.0, 15.0)  # light 255: P(green) = 1
        out, _ = rollout(cfg, ctrl, state, 1)
        assert np.all(out.group == green)
