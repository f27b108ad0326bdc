"""Simulator speed, as printed by `hebbx bench` / `make bench`."""

from __future__ import annotations

import os
import platform
import tempfile
import time
from collections.abc import Callable

import numba
import numpy as np

from hebbx.control import make_controller
from hebbx.sim import WorldConfig, reset, rollout
from hebbx.tasks.swarm import evaluate

# CPU names whose default feature set (NUMBA_CPU_FEATURES="") stops at AVX2
_AVX2_NAMES = ("haswell", "broadwell", "skylake", "znver1", "znver2", "znver3")


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def simd_level() -> str:
    """The instruction set numba compiles for (honours NUMBA_CPU_NAME / NUMBA_CPU_FEATURES)."""
    import llvmlite.binding as llvm

    name = numba.config.CPU_NAME or llvm.get_host_cpu_name()
    features = numba.config.CPU_FEATURES
    if features is None:
        features = llvm.get_host_cpu_features().flatten()
    if features == "":  # the named CPU's own feature set
        level = "AVX2" if name in _AVX2_NAMES else "the CPU's defaults"
        return f"{level} (target {name})"
    on = {f[1:] for f in features.split(",") if f.startswith("+")}
    level = next(
        (
            label
            for flag, label in (
                ("avx512f", "AVX-512"),
                ("avx2", "AVX2"),
                ("avx", "AVX"),
                ("sse4.2", "SSE4.2"),
            )
            if flag in on
        ),
        "SSE2",
    )
    return f"{level} (target {name})"


def _state(cfg, controller, n_worlds, n_robots, seed=0, warm=10):
    rng = np.random.default_rng(seed)
    genomes = rng.uniform(-1, 1, (n_worlds, controller.genome_size))
    state = reset(cfg, controller, genomes, n_robots, np.random.SeedSequence(seed).spawn(n_worlds))
    state, _ = rollout(cfg, controller, state, warm)  # compile / warm up, and leave the spawn
    return state


def _per_step(cfg, controller, n_worlds, n_robots, steps, seed=0, repeats=3, warm=10) -> float:
    state = _state(cfg, controller, n_worlds, n_robots, seed, warm)
    best = np.inf
    for _ in range(repeats):
        started = time.perf_counter()
        rollout(cfg, controller, state, steps)
        best = min(best, time.perf_counter() - started)
    return best / steps


def raster_vs_formula(steps: int, repeats: int = 7, n_worlds: int = 90, n_robots: int = 20):
    """(formula, raster) best ms per step and the median of their ratios over rounds: the
    evolution batch on the circular map and on that map as an array of 750 x 750 cells (the
    authors' size for 30 m), each world starting from the same state. Both run in turns
    within each round, so that a busy machine slows both alike."""
    from hebbx.sim.maps import light

    controller = make_controller("hebbian")
    formula = WorldConfig()
    cells = 750
    centres = (np.arange(cells) - 0.5) * formula.arena_size / cells  # column j: x <= j cell
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "circle.npy")
        np.save(path, light(formula, *np.meshgrid(centres, centres)))
        raster = formula.replace(light_map="raster", light_file=path)
        start = _state(formula, controller, n_worlds, n_robots)
        rollout(raster, controller, start, 10)  # compiles the raster's path
        times: dict[str, list[float]] = {"formula": [], "raster": []}
        for _ in range(repeats):
            for name, cfg in (("formula", formula), ("raster", raster)):
                started = time.perf_counter()
                rollout(cfg, controller, start, steps)
                times[name].append((time.perf_counter() - started) / steps)
    ratios = np.divide(times["raster"], times["formula"])
    return min(times["formula"]) * 1e3, min(times["raster"]) * 1e3, float(np.median(ratios))


def run_bench(
    steps: int = 600,
    threads: int | None = None,
    echo: Callable[[str], None] = print,
    generation: bool = True,
    phases: bool = True,
) -> dict:
    if threads is not None:
        numba.set_num_threads(threads)
    controller = make_controller("hebbian")
    cfg = WorldConfig()
    figures: dict = {
        "cpu": _cpu_name(),
        "cores": os.cpu_count(),
        "numba_threads": numba.get_num_threads(),
        "simd": simd_level(),
        "threading_layer": None,
        "numpy": np.__version__,
        "numba": numba.__version__,
    }
    echo(
        f"machine: {figures['cpu']}, {figures['cores']} cores; numba {numba.__version__}, "
        f"{figures['numba_threads']} threads; compiled for {figures['simd']}"
    )
    echo("workload: Hebbian 9-9-9-2, noise and faults on, collisions on, circular map")
    pile = cfg.replace(spawn_box=2.0, spawn_min_separation=0.0)
    cases = [
        ("evolution batch 90 worlds x 20", cfg, 90, 20, steps, 10),
        ("one world of 20", cfg, 1, 20, steps, 10),
        ("one world of 100", cfg, 1, 100, steps, 10),
        ("one world of 1000", cfg, 1, 1000, max(steps // 10, 10), 10),
        ("one world of 10000", cfg, 1, 10000, max(steps // 100, 3), 3),
        # 1000 robots dropped into a 2 x 2 m box: a pile pressed together
        ("pressed pile of 1000", pile, 1, 1000, 3, 3),
    ]
    for label, world, n_worlds, n_robots, n_steps, warm in cases:
        per_step = _per_step(world, controller, n_worlds, n_robots, n_steps, warm=warm)
        rate = n_worlds * n_robots / per_step
        figures[label] = {"ms_per_step": per_step * 1e3, "robot_steps_per_s": rate}
        echo(f"{label:32s} {per_step * 1e3:8.3f} ms/step {rate / 1e6:8.2f} M robot-steps/s")
    formula_ms, raster_ms, ratio = raster_vs_formula(steps)
    figures["raster_vs_formula"] = {
        "formula_ms_per_step": formula_ms,
        "raster_ms_per_step": raster_ms,
        "ratio": ratio,
    }
    echo(
        f"raster map (circular as 750 x 750 cells) vs formula, batch 90 x 20: {raster_ms:.3f} vs "
        f"{formula_ms:.3f} ms/step, ratio {ratio:.3f} (median of 7 alternating rounds; "
        f"target <= 1.1: {'met' if ratio <= 1.1 else 'NOT met'})"
    )
    try:
        figures["threading_layer"] = numba.threading_layer()
    except ValueError:
        pass
    if phases:
        from hebbx.faces.bench_phases import phase_breakdown

        before = numba.get_num_threads()
        numba.set_num_threads(1)
        state = _state(cfg, controller, 90, 20)
        parts = phase_breakdown(
            cfg, controller, state, lambda c, k: _per_step(c, k, 90, 20, max(steps // 2, 10))
        )
        numba.set_num_threads(before)
        figures["phases_1_thread_ms"] = parts
        echo(
            "one batched step (90 x 20) by phase, 1 thread, ms: "
            + "; ".join(f"{k} {v:.3f}" for k, v in parts.items())
        )
    if generation:
        started = time.perf_counter()
        genomes = np.random.default_rng(1).uniform(-1, 1, (30, controller.genome_size))
        evaluate(controller, genomes, cfg, 1, swarm_size=20, repeats=3)
        generation_s = time.perf_counter() - started
        figures["generation_s"] = generation_s
        figures["paper_run_s"] = 100 * generation_s
        echo(
            f"one generation (30 x 3 trials x 20 robots x {cfg.n_steps} steps): "
            f"{generation_s:.2f} s; a 100-generation paper run: "
            f"{100 * generation_s / 60:.1f} min"
        )
    target = 5e6
    batch = figures["evolution batch 90 worlds x 20"]["robot_steps_per_s"]
    echo(
        f"target >= {target / 1e6:.0f} M robot-steps/s for the batch: "
        f"{'met' if batch >= target else 'NOT met'} ({batch / 1e6:.2f} M)"
    )
    return figures
