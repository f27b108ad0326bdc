"""Weight-dynamics analyses against explicit loops over robots, weights and lags."""

import math

import numpy as np
import pytest

from hebbx.analysis import weights as analysis


def _weights(t=9, n=3, p=4, seed=0):
    return np.random.default_rng(seed).normal(size=(t, n, p)) * np.arange(1, t + 1)[:, None, None]


def test_mean_swarm_light_is_the_mean_over_robots():
    light = np.random.default_rng(1).uniform(0, 255, size=(6, 5))
    expected = [sum(light[t, n] for n in range(5)) / 5 for t in range(6)]
    np.testing.assert_allclose(analysis.mean_swarm_light(light), expected)
    np.testing.assert_allclose(
        analysis.mean_swarm_light(light, normalise=True), np.array(expected) / 255
    )


@pytest.mark.parametrize("shape", [(1, 2, 3), (2, 1, 1), (9, 3, 4), (33, 2, 5)])
def test_autocorrelation_matches_the_sum_definition(shape):
    w = _weights(*shape)
    t_len, n, p = shape
    expected = np.zeros(t_len)
    for tau in range(t_len):
        total = 0.0
        for robot in range(n):
            for k in range(p):
                total += sum(w[t + tau, robot, k] * w[t, robot, k] for t in range(t_len - tau))
        expected[tau] = total / (n * p)
    np.testing.assert_allclose(
        analysis.weight_autocorrelation(w), expected, rtol=1e-10, atol=1e-10 * abs(expected[0])
    )


def test_autocorrelation_equals_numpy_correlate_positive_lags():
    w = _weights(12, 2, 3, seed=4)
    per_series = [
        np.correlate(w[:, r, k], w[:, r, k], "full")[11:] for r in range(2) for k in range(3)
    ]
    np.testing.assert_allclose(
        analysis.weight_autocorrelation(w), np.mean(per_series, axis=0), rtol=1e-10, atol=1e-9
    )


def test_normalised_autocorrelation_averages_per_series_ratios_and_skips_zero_series():
    w = _weights(8, 2, 3, seed=5)
    w[:, 1, 2] = 0.0  # one all-zero series: c(0) = 0, left out
    ratios = []
    for r in range(2):
        for k in range(3):
            s = w[:, r, k]
            c0 = sum(x * x for x in s)
            if c0 == 0:
                continue
            ratios.append([sum(s[t + tau] * s[t] for t in range(8 - tau)) / c0 for tau in range(8)])
    got = analysis.weight_autocorrelation(w, normalise=True)
    np.testing.assert_allclose(got, np.mean(ratios, axis=0), rtol=1e-10, atol=1e-12)
    assert got[0] == pytest.approx(1.0)


def test_normalised_autocorrelation_of_all_zero_weights_is_an_error():
    with pytest.raises(ValueError, match="all zeros"):
        analysis.weight_autocorrelation(np.zeros((4, 2, 2)), normalise=True)


def test_across_robot_std_is_mean_over_weights_of_population_std():
    w = _weights(5, 4, 3, seed=2)
    expected = []
    for t in range(5):
        stds = []
        for k in range(3):
            values = [w[t, r, k] for r in range(4)]
            mean = sum(values) / 4
            stds.append(math.sqrt(sum((v - mean) ** 2 for v in values) / 4))
        expected.append(sum(stds) / 3)
    np.testing.assert_allclose(analysis.across_robot_std(w), expected, rtol=1e-12)


def test_across_robot_std_is_zero_for_identical_robots():
    one_robot = np.random.default_rng(3).normal(size=(6, 1, 5))
    assert np.all(analysis.across_robot_std(np.repeat(one_robot, 4, axis=1)) == 0)


def test_weights_must_be_three_dimensional():
    with pytest.raises(ValueError, match=r"\(T, N, P\)"):
        analysis.across_robot_std(np.zeros((3, 4)))


def test_default_snapshot_times_are_the_papers_for_600_s():
    assert analysis.default_snapshot_times(600.0) == (0.0, 150.0, 300.0, 450.0, 600.0)


def test_snapshot_indices_pick_the_nearest_record_and_reject_far_times():
    times = np.arange(0.0, 10.0, 1.0)  # records at 0..9 s
    idx = analysis.snapshot_indices(times, [0.0, 4.4, 4.6, 10.0])
    assert idx.tolist() == [0, 4, 5, 9]  # 10 s: one spacing past the last record is allowed
    with pytest.raises(ValueError, match="outside"):
        analysis.snapshot_indices(times, [12.0])


def test_weight_histograms_count_all_weights_at_each_time():
    w = _weights(11, 3, 4, seed=6)
    times = np.arange(11) * 0.5
    h = analysis.weight_histograms(w, times, at_s=[0.0, 2.5, 5.0], bins=6, density=False)
    assert h.times_s.tolist() == [0.0, 2.5, 5.0]
    for k, i in enumerate([0, 5, 10]):
        values = w[i].ravel()
        lo, hi = values.min(), values.max()
        edges = [lo + (hi - lo) * b / 6 for b in range(7)]
        np.testing.assert_allclose(h.edges[k], edges)
        counts = [0] * 6
        for v in values:
            counts[min(int((v - lo) / (hi - lo) * 6), 5)] += 1
        assert h.counts[k].tolist() == counts
        assert h.counts[k].sum() == 12


def test_weight_histograms_with_fixed_ranges_and_density():
    w = _weights(4, 2, 5, seed=7)
    times = np.arange(4.0)
    span = (float(w.min()) - 1, float(w.max()) + 1)
    h = analysis.weight_histograms(w, times, at_s=[1.0, 3.0], bins=8, ranges=[span, span])
    for k in range(2):
        assert h.edges[k][0] == span[0] and h.edges[k][-1] == span[1]
        width = (span[1] - span[0]) / 8
        assert (h.counts[k] * width).sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="one \\(lo, hi\\) per time"):
        analysis.weight_histograms(w, times, at_s=[1.0, 3.0], ranges=[span])
