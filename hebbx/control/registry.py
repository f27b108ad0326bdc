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
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hebbx.control.activations import ACTIVATIONS

N_SENSORS = 9
N_OUTPUTS = 2
# Initial Hebbian weights as the paper's text says (U[-1, 1], every robot its own), as the
# authors' swarm code does (N(0, 0.1), one draw per genome shared by all robots and repeats),
# or as the copy of their MARL code does (randn * 0.01, issue 32): name -> normal's std.
NORMAL_WEIGHT_STD = {"normal": 0.1, "normal_0.01": 0.01}
WEIGHT_INITS = ("uniform", *NORMAL_WEIGHT_STD)
WEIGHT_SHARES = ("robot", "trial", "genome")
# What a Recurrent robot reads as its previous outputs (the kernel's codes, in this order):
# its own (the method), and deployment faults probed for the paper's Recurrent at 10 / 50 /
# 100 robots (issue 33): none (zeros), "tiled" (robot i mod feedback_tile's: a state sized
# for that many robots), "shared" (robot 0's), "swapped" (its own two, in reverse order).
FEEDBACKS = ("own", "none", "tiled", "shared", "swapped")
CONTROLLER_PRESETS: dict[str, dict] = {
    "paper-text": {},
    "authors-code": {"weight_init": "normal", "weight_share": "genome"},
}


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
    weight_init: str = "uniform"  # plastic weights start U[-1, 1] (paper), N(0, 0.1), N(0, 0.01)
    # Who shares one draw of initial weights: every robot its own (paper), all robots of a
    # trial, or all robots of every trial of one genome (authors' code).
    weight_share: str = "robot"
    # Per-layer activations (None: tanh everywhere, the paper's networks).
    activations: tuple[str, ...] | None = None
    # Leading layers that are a fixed random reservoir, drawn U[-1, 1] once per evolution run
    # and stored with the genome; only the later layers are evolved (authors' Baseline).
    reservoir_layers: int = 0
    # Baseline-A deployment: each robot re-draws its network from its light reading every
    # switch_interval_s (0: every control step, as the authors' simulation; None: off, fixed
    # 50/50 sub-groups as in evolution).
    switch_interval_s: float | None = None
    switch_thresholds: tuple[float, ...] = (127.0, 178.0, 229.0)
    switch_probs: tuple[float, ...] = (0.25, 0.50, 0.75, 1.0)  # P("green") per light band
    # Which weight set is "green" (used near the light): arbitrary per evolution run, so read
    # it off the ratio table (the set that wins at r_dist 0).
    green_set: int = 0
    feedback: str = "own"  # FEEDBACKS; recurrent kinds only
    feedback_tile: int = 20  # feedback = "tiled": the robots the state was sized for

    def __post_init__(self) -> None:
        if len(self.sizes) < 2 or min(self.sizes) < 1:
            raise ValueError(f"sizes: need >= 2 positive layer sizes, got {self.sizes}")
        if self.weight_init == "normal_shared":
            raise ValueError(
                "weight_init: 'normal_shared' is now weight_init = 'normal' with "
                "weight_share = 'trial' (or 'genome', the authors' code)"
            )
        if self.weight_init not in WEIGHT_INITS:
            raise ValueError(f"weight_init: unknown {self.weight_init!r} (known {WEIGHT_INITS})")
        if self.weight_share not in WEIGHT_SHARES:
            raise ValueError(f"weight_share: unknown {self.weight_share!r} (known {WEIGHT_SHARES})")
        n_layers = len(self.sizes) - 1
        if self.activations is not None:
            if len(self.activations) != n_layers:
                raise ValueError(
                    f"activations: need one per layer ({n_layers}), got {len(self.activations)}"
                )
            for name in self.activations:
                if name not in ACTIVATIONS:
                    raise ValueError(f"activations: unknown {name!r} (known {sorted(ACTIVATIONS)})")
        if not 0 <= self.reservoir_layers < n_layers:
            raise ValueError(
                f"reservoir_layers: must be in [0, {n_layers - 1}], got {self.reservoir_layers}"
            )
        if self.plastic and self.reservoir_layers:
            raise ValueError("reservoir_layers: plastic controllers evolve rules, not weights")
        if self.switch_interval_s is not None and not (
            self.switch_interval_s >= 0 and math.isfinite(self.switch_interval_s)
        ):
            raise ValueError(f"switch_interval_s: must be >= 0, got {self.switch_interval_s}")
        if any(not 0.0 <= p <= 1.0 for p in self.switch_probs):
            raise ValueError(f"switch_probs: must be in [0, 1], got {self.switch_probs}")
        if self.plastic and self.groups != 1:
            raise ValueError("groups: plastic controllers have one rule set")
        if len(self.switch_probs) != len(self.switch_thresholds) + 1:
            raise ValueError("switch_probs: need one probability per light band")
        if self.green_set not in (0, 1):
            raise ValueError(f"green_set: must be 0 or 1, got {self.green_set}")
        if self.feedback not in FEEDBACKS:
            raise ValueError(f"feedback: unknown {self.feedback!r} (known {FEEDBACKS})")
        if self.feedback != "own" and not self.recurrent:
            raise ValueError("feedback: only recurrent controllers feed their outputs back")
        if self.feedback_tile < 1:
            raise ValueError(f"feedback_tile: must be >= 1, got {self.feedback_tile}")
        if not 0.0 <= self.group_split <= 1.0:
            raise ValueError(f"group_split: must be in [0, 1], got {self.group_split}")

    @property
    def n_weights(self) -> int:
        return sum(a * b for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True))

    @property
    def genome_size(self) -> int:
        return 4 * self.n_weights if self.plastic else self.groups * self.n_weights

    @property
    def switching(self) -> bool:
        return self.switch_interval_s is not None

    def draw_weights(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        """Random starting weights as ``weight_init`` says."""
        if self.weight_init == "uniform":
            return rng.uniform(-1.0, 1.0, size=shape)
        return rng.normal(0.0, NORMAL_WEIGHT_STD[self.weight_init], size=shape)

    @property
    def activation_codes(self) -> tuple[int, ...]:
        names = self.activations or ("tanh",) * (len(self.sizes) - 1)
        return tuple(ACTIVATIONS[name] for name in names)

    @property
    def evolved_index(self) -> np.ndarray:
        """Positions of the genome that evolution changes (all but a reservoir's)."""
        fixed = sum(
            a * b
            for a, b in zip(
                self.sizes[: self.reservoir_layers],
                self.sizes[1 : self.reservoir_layers + 1],
                strict=True,
            )
        )
        per_set = np.arange(fixed, self.n_weights)
        if self.plastic:
            return np.arange(self.genome_size)
        return np.concatenate([per_set + g * self.n_weights for g in range(self.groups)])

    def reservoir_genome(self, rng: np.random.Generator) -> np.ndarray:
        """A genome whose reservoir weights are drawn U[-1, 1] (each group its own, as the
        authors' two networks) and whose evolved positions are 0."""
        genome = rng.uniform(-1.0, 1.0, self.genome_size)
        genome[self.evolved_index] = 0.0
        return genome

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
            mats.append(flat[..., off : off + rows * cols].reshape(*flat.shape[:-1], rows, cols))
            off += rows * cols
        return mats

    def init_robots(
        self,
        genome: np.ndarray,
        n_robots: int,
        rng: np.random.Generator,
        genome_rng: np.random.Generator | None = None,
    ):
        """Per-robot starting state for one trial of one genome. genome_rng draws what all
        trials of the genome share (weight_share = "genome"); without it, the trial's rng.

        Returns (weights (N, P), rules (4P,) or (0,), weight_sets (G, P) or (0, P),
        group (N,) int8)."""
        genome = np.asarray(genome, dtype=np.float64)
        if genome.shape != (self.genome_size,):
            raise ValueError(
                f"genome: expected {self.genome_size} values for {self.kind}, "
                f"got shape {genome.shape}"
            )
        p = self.n_weights
        group = np.zeros(n_robots, dtype=np.int8)
        if self.plastic:
            source = genome_rng if self.weight_share == "genome" and genome_rng else rng
            shape = (n_robots, p) if self.weight_share == "robot" else (p,)
            weights = np.broadcast_to(self.draw_weights(source, shape), (n_robots, p)).copy()
            return weights, genome.copy(), np.zeros((0, p)), group
        sets = genome.reshape(self.groups, p)
        if self.groups > 1:
            # exactly round(split * n) robots run set 0, chosen at random (50/50 by default)
            n_first = int(round(self.group_split * n_robots))
            group = np.ones(n_robots, dtype=np.int8)
            group[rng.permutation(n_robots)[:n_first]] = 0
        weights = sets[group].copy()
        weight_sets = sets.copy() if self.switching else np.zeros((0, p))
        return weights, np.zeros(0), weight_sets, group


def _hebbian(sizes: tuple[int, ...] = (N_SENSORS, 9, 9, N_OUTPUTS), **opts) -> Controller:
    return Controller("hebbian", tuple(sizes), plastic=True, **opts)


def _baseline(sizes: tuple[int, ...] = (N_SENSORS, 9, 9, N_OUTPUTS), **opts) -> Controller:
    return Controller("baseline", tuple(sizes), **opts)


def _baseline_a(sizes: tuple[int, ...] = (N_SENSORS, 9, 9, N_OUTPUTS), **opts) -> Controller:
    return Controller("baseline_a", tuple(sizes), groups=2, **opts)


def _baseline_reservoir(**opts) -> Controller:
    # authors' Baseline (Controllers.NumpyNetwork, reservoir=True): 9 -> 9 softplus hidden
    # (fixed random) -> 2 sigmoid outputs, the second stretched to (-1, 1); 18 evolved weights
    return Controller(
        "baseline_reservoir",
        (N_SENSORS, 9, N_OUTPUTS),
        activations=("softplus", "sigmoid_signed"),
        reservoir_layers=1,
        **opts,
    )


def _baseline_a_reservoir(**opts) -> Controller:
    return Controller(
        "baseline_a_reservoir",
        (N_SENSORS, 9, N_OUTPUTS),
        activations=("softplus", "sigmoid_signed"),
        reservoir_layers=1,
        groups=2,
        **opts,
    )


def _recurrent(hidden: tuple[int, ...] = (9, 9), **opts) -> Controller:
    return Controller(
        "recurrent", (N_SENSORS + N_OUTPUTS, *hidden, N_OUTPUTS), recurrent=True, **opts
    )


def _mlp(depth: int = 2, width: int = 9, plastic: bool = False, **opts) -> Controller:
    if depth < 0 or width < 1:
        raise ValueError(f"mlp: depth must be >= 0 and width >= 1, got {depth}, {width}")
    return Controller("mlp", (N_SENSORS, *([width] * depth), N_OUTPUTS), plastic=plastic, **opts)


KINDS: dict[str, Callable[..., Controller]] = {
    "hebbian": _hebbian,
    "baseline": _baseline,
    "baseline_a": _baseline_a,
    "baseline_reservoir": _baseline_reservoir,
    "baseline_a_reservoir": _baseline_a_reservoir,
    "recurrent": _recurrent,
    "mlp": _mlp,
}


def make_controller(kind: str, preset: str = "paper-text", **options) -> Controller:
    """Build a controller kind by name, e.g. make_controller("mlp", depth=3, width=36);
    `preset` ("paper-text" or "authors-code") sets the initial-weight reading first."""
    if kind not in KINDS:
        raise ValueError(f"controller: unknown kind {kind!r} (known: {sorted(KINDS)})")
    if preset not in CONTROLLER_PRESETS:
        raise ValueError(f"preset: unknown preset {preset!r} (known: {sorted(CONTROLLER_PRESETS)})")
    return KINDS[kind](**{**CONTROLLER_PRESETS[preset], **options})
