"""Controller kinds: how a genome becomes per-robot network weights (and plasticity rules).

Every kind is a `Controller` (frozen): layer sizes of a bias-free tanh MLP, whether its weights
are plastic (ABCD rules evolved, weights drawn per robot) or evolved directly, whether the
previous outputs are fed back, and how many weight sets a genome holds (Baseline-A: 2).
Adding a kind is one factory function in `KINDS`.

Genome layouts (reference code): weights are the layers' matrices W[post, pre] row-major,
concatenated input layer first ([W1 | W2 | Wout] = 81 + 81 + 18 for 9-9-9-2). Hebbian genomes
are [A | B | C | D], each with that layout.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

N_SENSORS = 9
N_OUTPUTS = 2
WEIGHT_INITS = ("uniform", "normal_shared")


@dataclass(frozen=True)
class Controller:
    kind: str
    sizes: tuple[int, ...]  # input, hidden..., output
    plastic: bool = False
    recurrent: bool = False
    groups: int = 1  # weight sets per genome (Baseline-A: 2 co-evolved sub-groups)
    group_split: float = 0.5  # fraction of robots running weight set 0 (ratio retests)
    mu: float = 0.1  # Hebbian learning rate
    rule_bound: float = 5.0  # ABCD rules live in [-bound, bound]
    weight_init: str = "uniform"  # per robot U[-1, 1] (paper); normal_shared: N(0, 0.1), shared
    # Baseline-A deployment: re-draw the network every switch_interval_s from the light reading
    # (0 = off: fixed 50/50 sub-groups, as in evolution).
    switch_interval_s: float = 0.0
    switch_thresholds: tuple[float, ...] = (127.0, 178.0, 229.0)
    switch_probs: tuple[float, ...] = (0.25, 0.50, 0.75, 1.0)  # P("green") per light band
    # Which weight set is "green" (used near the light): arbitrary per evolution run, so read
    # it off the ratio table (the set that wins at r_dist 0).
    green_set: int = 0

    def __post_init__(self) -> None:
        if len(self.sizes) < 2 or min(self.sizes) < 1:
            raise ValueError(f"sizes: need >= 2 positive layer sizes, got {self.sizes}")
        if self.weight_init not in WEIGHT_INITS:
            raise ValueError(f"weight_init: unknown {self.weight_init!r} (known {WEIGHT_INITS})")
        if self.plastic and self.groups != 1:
            raise ValueError("groups: plastic controllers have one rule set")
        if len(self.switch_probs) != len(self.switch_thresholds) + 1:
            raise ValueError("switch_probs: need one probability per light band")
        if self.green_set not in (0, 1):
            raise ValueError(f"green_set: must be 0 or 1, got {self.green_set}")
        if not 0.0 <= self.group_split <= 1.0:
            raise ValueError(f"group_split: must be in [0, 1], got {self.group_split}")

    @property
    def n_weights(self) -> int:
        return sum(a * b for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True))

    @property
    def genome_size(self) -> int:
        return 4 * self.n_weights if self.plastic else self.groups * self.n_weights

    @property
    def bounds(self) -> tuple[float, float] | None:
        """Box constraint for CMA-ES: rules are bounded, weights are not."""
        return (-self.rule_bound, self.rule_bound) if self.plastic else None

    def replace(self, **changes) -> Controller:
        return dataclasses.replace(self, **changes)

    def layer_shapes(self) -> list[tuple[int, int]]:
        return [(b, a) for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True)]

    def unflatten(self, flat: np.ndarray) -> list[np.ndarray]:
        """Split one flat weight vector (..., n_weights) into the layers' W[post, pre]."""
        mats, off = [], 0
        for rows, cols in self.layer_shapes():
            mats.append(flat[..., off:off + rows * cols].reshape(*flat.shape[:-1], rows, cols))
            off += rows * cols
        return mats

    def init_robots(self, genome: np.ndarray, n_robots: int, rng: np.random.Generator):
        """Per-robot starting state for one trial of one genome.

        Returns (weights (N, P), rules (4P,) or (0,), weight_sets (G, P) or (0, P),
        group (N,) int8)."""
        genome = np.asarray(genome, dtype=np.float64)
        if genome.shape != (self.genome_size,):
            raise ValueError(f"genome: expected {self.genome_size} values for {self.kind}, "
                             f"got shape {genome.shape}")
        p = self.n_weights
        group = np.zeros(n_robots, dtype=np.int8)
        if self.plastic:
            if self.weight_init == "uniform":
                weights = rng.uniform(-1.0, 1.0, size=(n_robots, p))
            else:
                weights = np.broadcast_to(rng.normal(0.0, 0.1, size=p), (n_robots, p)).copy()
            return weights, genome.copy(), np.zeros((0, p)), group
        sets = genome.reshape(self.groups, p)
        if self.groups > 1:
            # exactly round(split * n) robots run set 0, chosen at random (50/50 by default)
            n_first = int(round(self.group_split * n_robots))
            group = np.ones(n_robots, dtype=np.int8)
            group[rng.permutation(n_robots)[:n_first]] = 0
        weights = sets[group].copy()
        weight_sets = sets.copy() if self.switch_interval_s > 0 else np.zeros((0, p))
        return weights, np.zeros(0), weight_sets, group


def _hebbian(sizes=(N_SENSORS, 9, 9, N_OUTPUTS), **opts) -> Controller:
    return Controller("hebbian", tuple(sizes), plastic=True, **opts)


def _baseline(sizes=(N_SENSORS, 9, 9, N_OUTPUTS), **opts) -> Controller:
    return Controller("baseline", tuple(sizes), **opts)


def _baseline_a(sizes=(N_SENSORS, 9, 9, N_OUTPUTS), **opts) -> Controller:
    return Controller("baseline_a", tuple(sizes), groups=2, **opts)


def _recurrent(hidden=(9, 9), **opts) -> Controller:
    return Controller("recurrent", (N_SENSORS + N_OUTPUTS, *hidden, N_OUTPUTS), recurrent=True,
                      **opts)


def _mlp(depth: int = 2, width: int = 9, plastic: bool = False, **opts) -> Controller:
    if depth < 0 or width < 1:
        raise ValueError(f"mlp: depth must be >= 0 and width >= 1, got {depth}, {width}")
    return Controller("mlp", (N_SENSORS, *([width] * depth), N_OUTPUTS), plastic=plastic, **opts)


KINDS: dict[str, Callable[..., Controller]] = {
    "hebbian": _hebbian,
    "baseline": _baseline,
    "baseline_a": _baseline_a,
    "recurrent": _recurrent,
    "mlp": _mlp,
}


def make_controller(kind: str, **options) -> Controller:
    """Build a controller kind by name, e.g. make_controller("mlp", depth=3, width=36)."""
    if kind not in KINDS:
        raise ValueError(f"controller: unknown kind {kind!r} (known: {sorted(KINDS)})")
    return KINDS[kind](**options)
