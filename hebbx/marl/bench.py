"""MARL training cost against the bare env, side by side in one run:
``python -m hebbx.marl.bench --env multiwalker --steps 3000 --rounds 3``.

Rounds alternate the bare env (uniform random actions through the same stacking and action
glue as training), as hebbx steps it and as PettingZoo's ``parallel_env`` steps it (the two
differ only where ``hebbx.marl.direct`` drives multiwalker past the wrappers), and MADDPG or
MATD3 training (exploration, buffer, an update every
``learn_step``; evaluation excluded), so the machine's noise falls on both alike; each keeps
its best round. Printed: steps/s of both by wall time and by this process's CPU time (on a
shared machine loaded past its cores the CPU-time figures hold better), the cost ratio
train / env (issue 20's target: <= 1.3), the cost of one update, and what acting costs per
step through the numpy actors against one torch call per layer and agent (the previous way).
Timings are for reports, never for tests.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

from hebbx.marl.common import MARLConfig
from hebbx.marl.envs import env_spec, make_env, make_pettingzoo_env, run_episode
from hebbx.marl.train import make_learner, train


def _timed(fn) -> tuple[float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - wall, time.process_time() - cpu


def env_steps(name: str, steps: int, seed: int = 0, make=make_env) -> None:
    env = make(name)
    spec = env_spec(env)
    rng = np.random.default_rng(seed)
    done, episode = 0, 0
    while done < steps:
        _, n = run_episode(
            env,
            lambda o: rng.uniform(-1, 1, (spec.n_agents, spec.act_dim)),
            seed + episode,
            max_steps=steps - done,
        )
        done, episode = done + n, episode + 1
    env.close()


def train_steps(name: str, cfg: MARLConfig, steps: int, device: str) -> int:
    # evaluation kept out of the timing: one one-step evaluation at step 0 and at the end
    rec = train(
        name, cfg, np.random.SeedSequence(0), steps, steps, 1, device=device, eval_max_steps=1
    )
    return int(rec["n_updates"][-1])


def update_cost(name: str, cfg: MARLConfig, device: str, repeats: int = 50) -> float:
    learner, rng, spec = _learner(name, cfg, device)
    n, b = spec.n_agents, cfg.batch_size
    batch = {
        "obs": rng.normal(size=(b, n, spec.obs_dim)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (b, n, spec.act_dim)).astype(np.float32),
        "rewards": rng.normal(size=(b, n)).astype(np.float32),
        "next_obs": rng.normal(size=(b, n, spec.obs_dim)).astype(np.float32),
        "dones": np.zeros((b, n), np.float32),
    }
    for _ in range(5):
        learner.update(batch, rng)
    t0 = time.perf_counter()
    for _ in range(repeats):
        learner.update(batch, rng)
    if learner.device.type == "cuda":
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / repeats


def acting_cost(name: str, cfg: MARLConfig, repeats: int = 2000) -> dict[str, float]:
    """Microseconds per step of acting: the learner's numpy actors, and one torch call per
    layer and agent as hebbx acted before (the same actors, float32)."""
    learner, rng, spec = _learner(name, cfg, "cpu")
    obs = rng.normal(size=(spec.n_agents, spec.obs_dim)).astype(np.float32)

    @torch.no_grad()
    def torch_act() -> np.ndarray:
        x = torch.as_tensor(obs)
        return torch.stack([a(x[i]) for i, a in enumerate(learner.actors)]).numpy()

    out = {}
    for label, fn in (("numpy_actors_us", lambda: learner.act(obs)), ("torch_calls_us", torch_act)):
        fn()
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        out[label] = round(1e6 * (time.perf_counter() - t0) / repeats, 1)
    return out


def _learner(name: str, cfg: MARLConfig, device: str):
    env = make_env(name)
    spec = env_spec(env)
    env.close()
    learner = make_learner(
        cfg, spec.n_agents, spec.obs_dim, spec.act_dim, np.random.SeedSequence(0), device
    )
    return learner, np.random.default_rng(0), spec


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            lines = fh.read().splitlines()
    except OSError:
        return platform.processor() or "unknown"
    name = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), "")
    flags = next((ln.split(":", 1)[1].split() for ln in lines if ln.startswith("flags")), [])
    simd = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "SSE"
    return f"{name or platform.processor()} ({simd})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="multiwalker")
    parser.add_argument("--algorithm", default="maddpg", choices=["maddpg", "matd3"])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--learn-step", type=int, default=None, help="override cfg.learn_step")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cfg = MARLConfig(algorithm=args.algorithm)
    if args.learn_step is not None:
        cfg = MARLConfig(**{**cfg.to_dict(), "learn_step": args.learn_step})
    env_wall = env_cpu = train_wall = train_cpu = pz_wall = pz_cpu = float("inf")
    updates: list[int] = []

    def train_round() -> None:
        updates.append(train_steps(args.env, cfg, args.steps, args.device))

    for _ in range(args.rounds):
        wall, cpu = _timed(lambda: env_steps(args.env, args.steps))
        env_wall, env_cpu = min(env_wall, wall), min(env_cpu, cpu)
        wall, cpu = _timed(lambda: env_steps(args.env, args.steps, make=make_pettingzoo_env))
        pz_wall, pz_cpu = min(pz_wall, wall), min(pz_cpu, cpu)
        wall, cpu = _timed(train_round)
        train_wall, train_cpu = min(train_wall, wall), min(train_cpu, cpu)
    report = {
        "cpu": _cpu_name(),
        "env": args.env,
        "algorithm": args.algorithm,
        "device": args.device,
        "threads": args.threads,
        "learn_step": cfg.learn_step,
        "steps": args.steps,
        "rounds": args.rounds,
        "updates": updates[-1],
        "env_only_steps_per_s": round(args.steps / env_wall, 1),
        "train_steps_per_s": round(args.steps / train_wall, 1),
        "cost_ratio_wall": round(train_wall / env_wall, 3),
        "env_only_steps_per_cpu_s": round(args.steps / env_cpu, 1),
        "train_steps_per_cpu_s": round(args.steps / train_cpu, 1),
        "cost_ratio_cpu": round(train_cpu / env_cpu, 3),
        "pettingzoo_env_steps_per_cpu_s": round(args.steps / pz_cpu, 1),
        "env_speedup_over_pettingzoo_cpu": round(pz_cpu / env_cpu, 3),
        "cost_ratio_vs_pettingzoo_env_cpu": round(train_cpu / pz_cpu, 3),
        "update_ms": round(1e3 * update_cost(args.env, cfg, args.device), 3),
        **acting_cost(args.env, cfg),
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
