"""The kernel's random streams: uniform and ziggurat Gaussian against scipy's distributions."""

import numpy as np
from scipy import stats

from hebbx.sim.rng import _ZIG_R, _ZIG_X, normals, seed_states


def test_ziggurat_normals_follow_the_standard_normal():
    state = seed_states([np.random.SeedSequence(0)])[0]
    sample = normals(state, 400_000)
    assert stats.kstest(sample, "norm").pvalue > 1e-3
    assert abs(sample.mean()) < 5 / np.sqrt(sample.size)
    assert abs(sample.var() - 1) < 0.01
    # the tail beyond the base strip's edge r is sampled too, at the right rate
    tail = np.mean(np.abs(sample) > _ZIG_R)
    assert abs(tail - 2 * stats.norm.sf(_ZIG_R)) < 4e-4


def test_ziggurat_layers_have_equal_area():
    x = _ZIG_X
    f = np.exp(-0.5 * x**2)
    # each strip above the base: x[i] * (f(x[i+1]) - f(x[i])) equals v
    areas = x[1:-1] * (f[2:] - f[1:-1])
    np.testing.assert_allclose(areas, 9.91256303526217e-3, rtol=1e-6)


def test_streams_are_independent_and_reproducible():
    a, b = seed_states([np.random.SeedSequence(1), np.random.SeedSequence(2)])
    first = normals(a.copy(), 1000)
    np.testing.assert_array_equal(first, normals(a.copy(), 1000))
    assert abs(np.corrcoef(first, normals(b.copy(), 1000))[0, 1]) < 0.15
