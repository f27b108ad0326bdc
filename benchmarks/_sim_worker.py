"""Worker of compare_commits.py: builds the workloads with whatever `hebbx` is first on
sys.path (a commit's checkout, or the working tree), then answers one request per stdin line,
"<workload> <threads> <steps>", with a JSON line {"s_per_step": ..., "cpu_s_per_step": ...,
"fitness": [...]} (wall and CPU time of this process).
It uses only the API every commit since the kernel has: make_controller, WorldConfig, reset,
rollout. Fitness is that of the timed steps, so the driver can compare results bit for bit."""

import json
import sys
import time

import numba
import numpy as np

from hebbx.control import make_controller
from hebbx.sim import WorldConfig, reset, rollout

# name: (worlds, robots, world overrides, warm-up steps)
WORKLOADS = {
    "batch": (90, 20, {}, 10),
    "world20": (1, 20, {}, 10),
    "world100": (1, 100, {}, 10),
    "world1000": (1, 1000, {}, 10),
    "world10000": (1, 10000, {}, 3),
    # 1000 robots dropped into a 2 x 2 m box with no spacing: far denser than discs allow,
    # so every step's collision sweeps work on a pressed pile
    "pile1000": (1, 1000, {"spawn_box": 2.0, "spawn_min_separation": 0.0}, 3),
}


def build(name):
    n_worlds, n_robots, overrides, warm = WORKLOADS[name]
    ctrl = make_controller("hebbian")
    cfg = WorldConfig(**overrides)
    genomes = np.random.default_rng(0).uniform(-1, 1, (n_worlds, ctrl.genome_size))
    state = reset(cfg, ctrl, genomes, n_robots, np.random.SeedSequence(0).spawn(n_worlds))
    state, _ = rollout(cfg, ctrl, state, warm)  # compiles, and leaves the spawn
    return cfg, ctrl, state


def main():
    built = {}
    for line in sys.stdin:
        name, threads, steps = line.split()
        if name not in built:
            built[name] = build(name)
        cfg, ctrl, state = built[name]
        numba.set_num_threads(int(threads))
        started = time.perf_counter()
        cpu_started = time.process_time()
        out, _ = rollout(cfg, ctrl, state, int(steps))
        elapsed = time.perf_counter() - started
        cpu = time.process_time() - cpu_started
        print(
            json.dumps(
                {
                    "s_per_step": elapsed / int(steps),
                    "cpu_s_per_step": cpu / int(steps),
                    "fitness": out.fitness_sum.tolist(),
                    "pos": out.pos[0, :4].ravel().tolist(),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
