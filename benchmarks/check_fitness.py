"""Trial fitness of the reproduction study's worlds, printed bit for bit, to check that a
change to the simulator leaves the evolution path's numbers unchanged.

    .venv/bin/python benchmarks/check_fitness.py > new.txt
    PYTHONPATH=<old checkout> .venv/bin/python benchmarks/check_fitness.py > old.txt
    diff old.txt new.txt        # empty: bit-identical

Worlds: 20 robots, circular arena, presets paper-text and authors-code at dt 0.1 and 0.05
(the study's text, code and code20hz arms), each with that arm's best stored controller
(results/published, when present) and two random genomes (uniform and wide normal).
"""

from __future__ import annotations

import argparse

import numpy as np

import hebbx
from hebbx.tasks.swarm import controller_from

ARMS = [
    ("text", {"arena": "circular"}, {"kind": "hebbian"}),
    (
        "code",
        {"arena": "circular", "preset": "authors-code"},
        {"kind": "hebbian", "preset": "authors-code"},
    ),
    (
        "code20hz",
        {"arena": "circular", "preset": "authors-code", "dt": 0.05},
        {"kind": "hebbian", "preset": "authors-code"},
    ),
]


def genomes(arm: str, store: str, size: int):
    out = []
    for source in (arm, "code"):  # code20hz runs last: until it is stored, code's best
        try:
            _, g = hebbx.best(store, f"best:reproduction/{source}", profile="paper")
        except ValueError:
            continue
        out.append((f"best-{source}", g))
        break
    rng = np.random.default_rng(7)
    out.append(("uniform", rng.uniform(-1, 1, size)))
    out.append(("normal3", rng.normal(0, 3, size)))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--store", default="results/published")
    ap.add_argument("--reps", type=int, default=6)
    ap.add_argument("--trial-s", type=float, default=600.0)
    args = ap.parse_args()
    for arm, world, ctrl in ARMS:
        world = {**world, "trial_s": args.trial_s}
        size = controller_from(ctrl).genome_size
        for label, g in genomes(arm, args.store, size):
            fit = hebbx.retest(ctrl, g, world, swarm_size=20, repetitions=args.reps, seed=11)
            print(arm, label, " ".join(float(x).hex() for x in fit), flush=True)


if __name__ == "__main__":
    main()
