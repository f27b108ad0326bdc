"""Deterministic child seeds that never mutate their parent.

`SeedSequence.spawn` advances a counter inside the parent, so spawning twice from the same
object gives different children; these helpers derive children from (entropy, spawn_key)
alone, so the same parent always yields the same streams.
"""

from __future__ import annotations

import numpy as np


def as_seed_sequence(seed) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    return np.random.SeedSequence(seed)


def child(seed: np.random.SeedSequence, *key: int) -> np.random.SeedSequence:
    return np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, *key))


def children(seed: np.random.SeedSequence, n: int) -> list[np.random.SeedSequence]:
    return [child(seed, k) for k in range(n)]
