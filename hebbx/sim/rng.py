"""Per-world random streams inside the compiled kernel.

Each world owns a xoshiro256** state (4 x uint64) seeded from a numpy SeedSequence, plus one
cached Gaussian (Marsaglia's polar method makes two at a time). Because every world draws only
from its own stream, results are independent of the thread count and of how worlds are batched;
the state is plain arrays, so it checkpoints with the rest of the simulation state.
"""

from __future__ import annotations

import math

import numpy as np
from numba import uint64

from hebbx._jit import jit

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
def next_u64(s):
    result = _rotl(s[1] * uint64(5), 7) * uint64(9)
    t = s[1] << uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@jit(inline="always")
def uniform(s):
    """U[0, 1) with 53 random bits."""
    return float(next_u64(s) >> uint64(11)) * _U53


@jit(inline="always")
def normal(s, spare):
    """Standard normal; spare = [has_spare, value] carries the polar method's second draw."""
    if spare[0] != 0.0:
        spare[0] = 0.0
        return spare[1]
    while True:
        u = 2.0 * uniform(s) - 1.0
        v = 2.0 * uniform(s) - 1.0
        q = u * u + v * v
        if 0.0 < q < 1.0:
            break
    f = math.sqrt(-2.0 * math.log(q) / q)
    spare[0] = 1.0
    spare[1] = v * f
    return u * f
