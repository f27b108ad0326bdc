"""MARL speeds, printed (never asserted): `python benchmarks/bench_marl.py [--quick]`.

1. Per env (multiwalker_v9, waterworld_v4 with 5 pursuers), one loop driven by the evolved
   controller, timing separately: the env's own ``step``, the controller call
   (``EvolvedPolicy``: ``batch_forward_update`` for all agents), and the glue shared by all
   methods (``stack_obs`` + ``action_dict``). The controller's overhead is its time as a
   fraction of the env step (target: < 10%). Resets are excluded from all three.
2. CMA-ES evaluation throughput: env steps/s of ``PopulationEvaluator.fitness`` (population
   30) with 1 and 2 worker processes; on multiwalker also in this process through hebbx's env
   and through PettingZoo's ``parallel_env``, alternated in rounds (``hebbx.marl.direct``).
3. MADDPG / MATD3 training steps/s on one core (torch with 1 thread; paper-sized networks,
   AgileRL tutorial hyper-parameters), evaluation excluded, and the time of one update.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from hebbx.marl.bench import update_costs
from hebbx.marl.config import MARLConfig
from hebbx.marl.envs import action_dict, draw_reset_seed, env_spec, make_env, stack_obs
from hebbx.marl.evolved import EvolvedPolicy, PopulationEvaluator, controller_for
from hebbx.marl.train import make_learner, train


def controller_overhead(name: str, kind: str, steps: int) -> dict:
    env = make_env(name)
    spec = env_spec(env)
    controller = controller_for(kind, spec)
    rng = np.random.default_rng(0)
    # small rules/weights keep the walkers up for a while, so resets stay rare
    genome = rng.uniform(-0.1, 0.1, controller.genome_size)
    policy = EvolvedPolicy(controller, genome, spec.n_agents)
    policy.reset(rng)
    policy(np.zeros((spec.n_agents, spec.obs_dim)))  # compile / load the kernel first
    t_env = t_ctrl = t_glue = 0.0
    done, obs = 0, None
    while done < steps:
        if obs is None or not env.agents:
            obs, _ = env.reset(seed=draw_reset_seed(rng))
            policy.reset(rng)
        t0 = time.perf_counter()
        live = list(env.agents)
        stacked = stack_obs(obs, spec.agents, spec.obs_dim, live=live)
        t1 = time.perf_counter()
        actions = policy(stacked)
        t2 = time.perf_counter()
        sent = action_dict(actions, spec.agents, live, spec)
        t3 = time.perf_counter()
        obs, _, _, _, _ = env.step(sent)
        t4 = time.perf_counter()
        t_glue += (t1 - t0) + (t3 - t2)
        t_ctrl += t2 - t1
        t_env += t4 - t3
        done += 1
    env.close()
    return {
        "env": name,
        "controller": kind,
        "genome_size": controller.genome_size,
        "steps": steps,
        "env_step_us": round(1e6 * t_env / steps, 1),
        "controller_us": round(1e6 * t_ctrl / steps, 1),
        "glue_us": round(1e6 * t_glue / steps, 1),
        "controller_overhead_pct": round(100 * t_ctrl / t_env, 2),
        "controller_plus_glue_pct": round(100 * (t_ctrl + t_glue) / t_env, 2),
    }


def evaluator_rate(name: str, workers: int, max_steps: int) -> dict:
    probe = make_env(name)
    controller = controller_for("hebbian", env_spec(probe))
    probe.close()
    genomes = np.random.default_rng(1).uniform(-1, 1, (30, controller.genome_size))
    with PopulationEvaluator(name, controller, workers, max_steps) as evaluator:
        evaluator.fitness(genomes[:workers], np.random.SeedSequence(0))  # start the workers
        t0 = time.perf_counter()
        _, spent = evaluator.fitness(genomes, np.random.SeedSequence(1))
        elapsed = time.perf_counter() - t0
    return {
        "env": name,
        "eval_workers": workers,
        "population": 30,
        "episode_cap": max_steps,
        "steps": spent,
        "steps_per_s": round(spent / elapsed, 1),
    }


def evaluator_env_comparison(rounds: int = 3) -> dict:
    """Steps per CPU second of one population's evaluation, in this process, through hebbx's
    multiwalker env and through PettingZoo's own, alternated; the best round of each."""
    import hebbx.marl.direct as direct

    probe = make_env("multiwalker")
    controller = controller_for("hebbian", env_spec(probe))
    probe.close()
    genomes = np.random.default_rng(1).uniform(-1, 1, (30, controller.genome_size))
    with PopulationEvaluator("multiwalker", controller, 1, None) as evaluator:
        evaluator.fitness(genomes[:1], np.random.SeedSequence(0))  # untimed: first-call costs
    supports = direct.supports
    best = {"hebbx_env": float("inf"), "pettingzoo_env": float("inf")}
    spent = 0
    for _ in range(rounds):
        for label in best:
            # PopulationEvaluator builds its env by name: switch what make_env may return
            direct.supports = supports if label == "hebbx_env" else (lambda name, kw: False)
            try:
                with PopulationEvaluator("multiwalker", controller, 1, None) as evaluator:
                    cpu = time.process_time()
                    _, spent = evaluator.fitness(genomes, np.random.SeedSequence(1))
                    best[label] = min(best[label], time.process_time() - cpu)
            finally:
                direct.supports = supports
    return {
        "env": "multiwalker",
        "eval_workers": 1,
        "population": 30,
        "steps": spent,
        **{f"{label}_steps_per_cpu_s": round(spent / t, 1) for label, t in best.items()},
        "speedup_cpu": round(best["pettingzoo_env"] / best["hebbx_env"], 3),
    }


def training_rate(name: str, algorithm: str, steps: int) -> dict:
    cfg = MARLConfig(algorithm=algorithm, learning_delay=500 if algorithm == "maddpg" else 0)
    t0 = time.perf_counter()
    rec = train(name, cfg, np.random.SeedSequence(0), steps, steps, 1, eval_max_steps=1)
    elapsed = time.perf_counter() - t0
    return {
        "env": name,
        "algorithm": algorithm,
        "threads": torch.get_num_threads(),
        "steps": steps,
        "updates": int(rec["n_updates"][-1]),
        "train_steps_per_s": round(steps / elapsed, 1),
        "update_ms": round(1e3 * update_costs(name, cfg, "cpu", {"": make_learner}, 20)[""][0], 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    scale = 0.1 if args.quick else 1.0
    for name in ("multiwalker", "waterworld"):
        for kind in ("hebbian", "baseline"):
            print(json.dumps(controller_overhead(name, kind, int(3000 * scale))), flush=True)
    print(json.dumps(evaluator_env_comparison(1 if args.quick else 3)), flush=True)
    for name, cap in (("multiwalker", None), ("waterworld", 100)):
        for workers in (1, 2):
            print(json.dumps(evaluator_rate(name, workers, cap)), flush=True)
    for name in ("multiwalker", "waterworld"):
        for algorithm in ("maddpg", "matd3"):
            print(json.dumps(training_rate(name, algorithm, int(2000 * scale))), flush=True)


if __name__ == "__main__":
    main()
