"""Simulator speed, as printed by `hebbx bench` / `make bench`."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import numba
import numpy as np

from hebbx.control import make_controller
from hebbx.sim import WorldConfig, reset, rollout
from hebbx.tasks.swarm import evaluate


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _steps_per_second(cfg, controller, n_worlds, n_robots, steps, seed=0) -> float:
    rng = np.random.default_rng(seed)
    genomes = rng.uniform(-1, 1, (n_worlds, controller.genome_size))
    state = reset(cfg, controller, genomes, n_robots, np.random.SeedSequence(seed).spawn(n_worlds))
    state, _ = rollout(cfg, controller, state, 10)  # compile / warm up, and leave the spawn
    best = np.inf
    for _ in range(3):
        started = time.perf_counter()
        rollout(cfg, controller, state, steps)
        best = min(best, time.perf_counter() - started)
    return best / steps


def run_bench(steps: int = 600, threads: int | None = None,
              echo: Callable[[str], None] = print, generation: bool = True) -> dict:
    if threads is not None:
        numba.set_num_threads(threads)
    controller = make_controller("hebbian")
    cfg = WorldConfig()
    figures: dict = {
        "cpu": _cpu_name(), "cores": os.cpu_count(), "numba_threads": numba.get_num_threads(),
        "threading_layer": None, "numpy": np.__version__, "numba": numba.__version__,
    }
    echo(f"machine: {figures['cpu']}, {figures['cores']} cores; numba {numba.__version__}, "
         f"{figures['numba_threads']} threads")
    echo("workload: Hebbian 9-9-9-2, noise and faults on, collisions on, circular map")
    cases = [("evolution batch 90 worlds x 20", 90, 20, steps),
             ("one world of 20", 1, 20, steps),
             ("one world of 100", 1, 100, steps),
             ("one world of 1000", 1, 1000, max(steps // 10, 10))]
    for label, n_worlds, n_robots, n_steps in cases:
        per_step = _steps_per_second(cfg, controller, n_worlds, n_robots, n_steps)
        rate = n_worlds * n_robots / per_step
        figures[label] = {"ms_per_step": per_step * 1e3, "robot_steps_per_s": rate}
        echo(f"{label:32s} {per_step * 1e3:8.3f} ms/step {rate / 1e6:8.2f} M robot-steps/s")
    try:
        figures["threading_layer"] = numba.threading_layer()
    except ValueError:
        pass
    if generation:
        started = time.perf_counter()
        genomes = np.random.default_rng(1).uniform(-1, 1, (30, controller.genome_size))
        evaluate(controller, genomes, cfg, 1, swarm_size=20, repeats=3)
        generation_s = time.perf_counter() - started
        figures["generation_s"] = generation_s
        figures["paper_run_s"] = 100 * generation_s
        echo(f"one generation (30 x 3 trials x 20 robots x {cfg.n_steps} steps): "
             f"{generation_s:.2f} s; a 100-generation paper run: "
             f"{100 * generation_s / 60:.1f} min")
    target = 5e6
    batch = figures["evolution batch 90 worlds x 20"]["robot_steps_per_s"]
    echo(f"target >= {target / 1e6:.0f} M robot-steps/s for the batch: "
         f"{'met' if batch >= target else 'NOT met'} ({batch / 1e6:.2f} M)")
    return figures
