"""The vectorisable tanh, sin and cos against libm over their working range."""

import math

import numpy as np

from hebbx.core._fastmath import exact_pow2, fast_sincos, fast_tanh
from hebbx.core._jit import jit


@jit()
def _apply(xs, out_tanh, out_sin, out_cos):
    for i in range(xs.size):
        out_tanh[i] = fast_tanh(xs[i])
        out_sin[i], out_cos[i] = fast_sincos(xs[i])


def _run(xs):
    outs = [np.empty_like(xs) for _ in range(3)]
    _apply(xs, *outs)
    return outs


def test_sin_cos_over_headings_and_beyond():
    xs = np.concatenate(
        [
            np.linspace(-math.pi, math.pi, 100_001),
            [
                0.0,
                -0.0,
                math.pi / 4,
                -math.pi / 4,
                math.pi / 2,
                -math.pi / 2,
                3 * math.pi / 4,
                -3 * math.pi / 4,
                7.0,
                -25.0,
            ],
        ]
    )
    _, sin, cos = _run(xs)
    np.testing.assert_allclose(sin, [math.sin(x) for x in xs], rtol=0, atol=3e-16)
    np.testing.assert_allclose(cos, [math.cos(x) for x in xs], rtol=0, atol=3e-16)


def test_tanh_including_saturation_and_tiny_arguments():
    xs = np.concatenate([np.linspace(-30, 30, 60_001), [0.0, -0.0, 1e-300, -1e-12, 1e3]])
    tanh, _, _ = _run(xs)
    want = np.array([math.tanh(x) for x in xs])
    np.testing.assert_allclose(tanh, want, rtol=0, atol=4e-16)
    tiny = np.abs(xs) < 0.01  # and relatively accurate where tanh(x) ~ x
    np.testing.assert_allclose(tanh[tiny], want[tiny], rtol=1e-15, atol=0)


@jit()
def _pow2s(ns, out):
    for i in range(ns.size):
        out[i] = exact_pow2(ns[i])


def test_exact_pow2_is_ldexp_over_the_normal_range():
    ns = np.arange(-1022.0, 1024.0)
    out = np.empty_like(ns)
    _pow2s(ns, out)
    np.testing.assert_array_equal(out, [math.ldexp(1.0, int(n)) for n in ns])
