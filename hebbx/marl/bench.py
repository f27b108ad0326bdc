"""Measure MARL training speed: ``python -m hebbx.marl.bench --env multiwalker --steps 5000``.

Prints environment-only steps/s (uniform random actions), training steps/s with the given
config (exploration, buffer, updates every ``learn_step``; evaluation excluded) and the cost of
one update. Timings are for reports, never for tests.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from hebbx.marl.common import MARLConfig
from hebbx.marl.envs import env_spec, make_env, run_episode
from hebbx.marl.train import make_learner, train


def env_rate(name: str, steps: int, seed: int = 0) -> float:
    env = make_env(name)
    spec = env_spec(env)
    rng = np.random.default_rng(seed)
    done, t0, episode = 0, time.perf_counter(), 0
    while done < steps:
        _, n = run_episode(
            env,
            lambda o: rng.uniform(-1, 1, (spec.n_agents, spec.act_dim)),
            seed + episode,
            max_steps=steps - done,
        )
        done, episode = done + n, episode + 1
    env.close()
    return steps / (time.perf_counter() - t0)


def update_cost(name: str, cfg: MARLConfig, device: str, repeats: int = 50) -> float:
    env = make_env(name)
    spec = env_spec(env)
    env.close()
    learner = make_learner(
        cfg, spec.n_agents, spec.obs_dim, spec.act_dim, np.random.SeedSequence(0), device
    )
    rng = np.random.default_rng(0)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="multiwalker")
    parser.add_argument("--algorithm", default="maddpg", choices=["maddpg", "matd3"])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--learn-step", type=int, default=None, help="override cfg.learn_step")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cfg = MARLConfig(algorithm=args.algorithm)
    if args.learn_step is not None:
        cfg = MARLConfig(**{**cfg.to_dict(), "learn_step": args.learn_step})
    env_sps = env_rate(args.env, args.steps)
    # evaluation kept out of the timing: one tiny evaluation at step 0 and at the end
    t0 = time.perf_counter()
    rec = train(
        args.env,
        cfg,
        np.random.SeedSequence(0),
        args.steps,
        args.steps,
        1,
        device=args.device,
        eval_max_steps=1,
    )
    train_sps = args.steps / (time.perf_counter() - t0)
    report = {
        "env": args.env,
        "algorithm": args.algorithm,
        "device": args.device,
        "threads": args.threads,
        "learn_step": cfg.learn_step,
        "steps": args.steps,
        "updates": int(rec["n_updates"][-1]),
        "env_only_steps_per_s": round(env_sps, 1),
        "train_steps_per_s": round(train_sps, 1),
        "update_ms": round(1e3 * update_cost(args.env, cfg, args.device), 3),
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
