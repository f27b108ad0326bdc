"""Per-world random streams inside the compiled kernel.

Each world owns a xoshiro256** state (4 x uint64) seeded from a numpy SeedSequence. Because
every world draws only from its own stream, results are independent of the thread count and
of how worlds are batched; the state is a plain array, so it checkpoints with the rest of the
simulation state. Gaussians come from a 128-layer ziggurat (Marsaglia and Tsang 2000, in
Doornik's 2005 formulation): one 64-bit draw and one comparison for 98.8% of samples, where
the polar method needs two draws, a log and a square root for each pair.
"""

from __future__ import annotations

import math

import numpy as np
from numba import uint64

from hebbx.core._jit import jit

STATE_WORDS = 4
_U53 = 1.0 / 9007199254740992.0  # 2**-53


def seed_states(seed_sequences) -> np.ndarray:
    """(W, 4) uint64 states, one per SeedSequence."""
    states = np.stack([ss.generate_state(STATE_WORDS, np.uint64) for ss in seed_sequences])
    # An all-zero state is the one fixed point of xoshiro; SeedSequence never yields it in
    # practice, but guard anyway.
    states[~states.any(axis=1), 0] = np.uint64(1)
    return states


@jit(inline="always")
def _rotl(x, k):
    return (x << uint64(k)) | (x >> uint64(64 - k))


@jit(inline="always")
def next_u64_t(st):
    """xoshiro256** on a state held as a tuple (s0, s1, s2, s3): returns (draw, new state).
    The kernel's draw loop carries the tuple, so the state stays in registers; through the
    array every draw stored and reloaded it."""
    s0, s1, s2, s3 = st
    result = _rotl(s1 * uint64(5), 7) * uint64(9)
    t = s1 << uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    return result, (s0, s1, s2, s3)


@jit(inline="always")
def load_state(s):
    return (s[0], s[1], s[2], s[3])


@jit(inline="always")
def store_state(s, st):
    s[0], s[1], s[2], s[3] = st


@jit(inline="always")
def uniform_t(st):
    """U[0, 1) with 53 random bits; (draw, new state)."""
    bits, st = next_u64_t(st)
    return float(bits >> uint64(11)) * _U53, st


@jit(inline="always")
def uniform(s):
    x, st = uniform_t(load_state(s))
    store_state(s, st)
    return x


def _ziggurat_tables(blocks: int = 128, r: float = 3.442619855899, v: float = 9.91256303526217e-3):
    """Layer edges x[i] (x[0] = v / f(r) for the base strip, x[1] = r, x[blocks] = 0) and
    ratios x[i + 1] / x[i], for equal-area strips under exp(-x^2 / 2)."""
    x = np.zeros(blocks + 1)
    f = math.exp(-0.5 * r * r)
    x[0] = v / f
    x[1] = r
    for i in range(2, blocks):
        x[i] = math.sqrt(-2.0 * math.log(v / x[i - 1] + f))
        f = math.exp(-0.5 * x[i] * x[i])
    ratio = x[1:] / x[:-1]
    return x, ratio, r


_ZIG_X, _ZIG_RATIO, _ZIG_R = _ziggurat_tables()


@jit(inline="always")
def normal_t(st):
    """Standard normal by the ziggurat: u in (-1, 1) from the top 53 bits, the layer from the
    low 7 bits of the same draw; (draw, new state)."""
    zx = _ZIG_X
    zr = _ZIG_RATIO
    while True:
        bits, st = next_u64_t(st)
        u = 2.0 * (float(bits >> uint64(11)) * _U53) - 1.0
        i = int(bits & uint64(127))
        if abs(u) < zr[i]:
            return u * zx[i], st
        if i == 0:  # the tail beyond r
            while True:
                ux, st = uniform_t(st)
                uy, st = uniform_t(st)
                x = math.log(1.0 - ux) / _ZIG_R
                y = math.log(1.0 - uy)
                if -2.0 * y >= x * x:
                    break
            return (x - _ZIG_R if u < 0.0 else _ZIG_R - x), st
        x = u * zx[i]
        f0 = math.exp(-0.5 * (zx[i] * zx[i] - x * x))
        f1 = math.exp(-0.5 * (zx[i + 1] * zx[i + 1] - x * x))
        uf, st = uniform_t(st)
        if f1 + uf * (f0 - f1) < 1.0:
            return x, st


@jit(inline="always")
def normal(s):
    x, st = normal_t(load_state(s))
    store_state(s, st)
    return x


@jit()
def normals(s, n):
    """n draws from one stream (for tests and tools)."""
    out = np.empty(n)
    for k in range(n):
        out[k] = normal(s)
    return out
