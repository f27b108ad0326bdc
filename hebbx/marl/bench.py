"""MARL training cost against the bare env, side by side in one run:
``python -m hebbx.marl.bench --env multiwalker --steps 3000 --rounds 3``.

Rounds alternate the bare env (uniform random actions through the same stacking and action
glue as training), as hebbx steps it and as PettingZoo's ``parallel_env`` steps it (the two
differ only where ``hebbx.marl.direct`` drives an env past the wrappers), and MADDPG or
MATD3 training (exploration, buffer, an update every
``learn_step``; evaluation excluded), so the machine's noise falls on both alike; each keeps
its best round. Printed: steps/s of both by wall time and by this process's CPU time (on a
shared machine loaded past its cores the CPU-time figures hold better), the cost ratio
train / env (issue 20's target: <= 1.3), the cost of one update, and what acting costs per
step through the numpy actors against one torch call per layer and agent (the previous way).

``--per-agent`` adds, in the same rounds, training with the per-agent learner the stacked
networks replaced (tests/marl/per_agent.py, so from a checkout: ``PYTHONPATH=.``), and times
its update beside the stacked one in alternating blocks: the before / after of issue 32 in
one run, with a check that both trained to the same records.
Timings are for reports, never for tests.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import platform
import time
from collections.abc import Callable, Iterator

import numpy as np
import torch

from hebbx.marl import train as train_module
from hebbx.marl.config import MARLConfig
from hebbx.marl.envs import env_spec, make_env, make_pettingzoo_env, run_episode
from hebbx.marl.networks import make_actor
from hebbx.marl.train import make_learner, train

Factory = Callable[..., object]  # make_learner's signature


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


@contextlib.contextmanager
def _learners_from(make: Factory | None) -> Iterator[None]:
    """train() builds its learner with ``make`` (None: hebbx's own) inside the block."""
    if make is None:
        yield
        return
    saved = train_module.make_learner
    train_module.make_learner = make
    try:
        yield
    finally:
        train_module.make_learner = saved


def train_steps(
    name: str, cfg: MARLConfig, steps: int, device: str, make: Factory | None = None
) -> dict[str, np.ndarray]:
    # evaluation kept out of the timing: one one-step evaluation at step 0 and at the end
    with _learners_from(make):
        return train(
            name,
            cfg,
            np.random.SeedSequence(0),
            steps,
            max(steps, 1),
            1,
            device=device,
            eval_max_steps=1,
        )


def update_costs(
    name: str, cfg: MARLConfig, device: str, makes: dict[str, Factory], repeats: int = 10
) -> dict[str, tuple[float, float]]:
    """Seconds per update by wall and CPU time for each learner factory, best of 5 blocks of
    ``repeats`` updates, the blocks of the factories alternating."""
    spec = _spec(name)
    learners = {
        label: make(
            cfg, spec.n_agents, spec.obs_dim, spec.act_dim, np.random.SeedSequence(0), device
        )
        for label, make in makes.items()
    }
    rng = np.random.default_rng(0)
    n, b = spec.n_agents, cfg.batch_size
    batch = {
        "obs": rng.normal(size=(b, n, spec.obs_dim)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (b, n, spec.act_dim)).astype(np.float32),
        "rewards": rng.normal(size=(b, n)).astype(np.float32),
        "next_obs": rng.normal(size=(b, n, spec.obs_dim)).astype(np.float32),
        "dones": np.zeros((b, n), np.float32),
    }
    best = {label: (float("inf"), float("inf")) for label in learners}
    for learner in learners.values():
        for _ in range(5):
            learner.update(batch, rng)
    for _ in range(5):
        for label, learner in learners.items():

            def block(learner=learner) -> None:
                for _ in range(repeats):
                    learner.update(batch, rng)
                if learner.device.type == "cuda":
                    torch.cuda.synchronize()

            wall, cpu = _timed(block)
            best[label] = (min(best[label][0], wall / repeats), min(best[label][1], cpu / repeats))
    return best


def acting_cost(name: str, cfg: MARLConfig, repeats: int = 2000) -> dict[str, float]:
    """Microseconds per step of acting: the learner's numpy actors, and one torch call per
    layer and agent as hebbx acted before (the same actors, float32)."""
    spec = _spec(name)
    learner = make_learner(
        cfg, spec.n_agents, spec.obs_dim, spec.act_dim, np.random.SeedSequence(0), "cpu"
    )
    obs = np.random.default_rng(0).normal(size=(spec.n_agents, spec.obs_dim)).astype(np.float32)
    actors = []
    for sd in learner.actors.state_dicts():
        actors.append(make_actor(spec.obs_dim, spec.act_dim, cfg))
        actors[-1].load_state_dict(sd)

    @torch.no_grad()
    def torch_act() -> np.ndarray:
        x = torch.as_tensor(obs)
        return torch.stack([a(x[i]) for i, a in enumerate(actors)]).numpy()

    out = {}
    for label, fn in (("numpy_actors_us", lambda: learner.act(obs)), ("torch_calls_us", torch_act)):
        fn()
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        out[label] = round(1e6 * (time.perf_counter() - t0) / repeats, 1)
    return out


def _spec(name: str):
    env = make_env(name)
    spec = env_spec(env)
    env.close()
    return spec


def _per_agent_factory() -> Factory:
    try:
        from tests.marl.per_agent import make_per_agent_learner
    except ImportError as exc:
        raise SystemExit(
            "--per-agent: the per-agent learner lives in tests/marl/per_agent.py; "
            "run from a hebbx checkout with PYTHONPATH=."
        ) from exc
    return make_per_agent_learner


def _same_records(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return all(
        np.array_equal(a[c], b[c], equal_nan=a[c].dtype.kind == "f") for c in a if c != "wall_time"
    )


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
    parser.add_argument(
        "--per-agent", action="store_true", help="time the per-agent learner beside (a checkout)"
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cfg = MARLConfig(algorithm=args.algorithm)
    if args.learn_step is not None:
        cfg = MARLConfig(**{**cfg.to_dict(), "learn_step": args.learn_step})
    makes: dict[str, Factory | None] = {"train": None}
    if args.per_agent:
        makes["per_agent_train"] = _per_agent_factory()
    best: dict[str, tuple[float, float]] = {}
    records: dict[str, dict[str, np.ndarray]] = {}

    def timed(label: str, fn) -> None:
        wall, cpu = _timed(fn)
        old = best.get(label, (float("inf"), float("inf")))
        best[label] = (min(old[0], wall), min(old[1], cpu))

    for make in makes.values():  # first-use costs (imports) outside the rounds
        train_steps(args.env, cfg, 0, args.device, make)
    for _ in range(args.rounds):
        timed("env", lambda: env_steps(args.env, args.steps))
        timed("pettingzoo", lambda: env_steps(args.env, args.steps, make=make_pettingzoo_env))
        for label, make in makes.items():
            timed(
                label,
                lambda label=label, make=make: records.__setitem__(
                    label, train_steps(args.env, cfg, args.steps, args.device, make)
                ),
            )
            # what a run pays once (two envs, the learner, two one-step evaluations)
            timed(
                f"{label}_setup", lambda make=make: train_steps(args.env, cfg, 0, args.device, make)
            )
    (env_wall, env_cpu), pz_cpu = best["env"], best["pettingzoo"][1]
    train_wall, train_cpu = best["train"]
    steps = args.steps
    report = {
        "cpu": _cpu_name(),
        "env": args.env,
        "algorithm": args.algorithm,
        "device": args.device,
        "threads": args.threads,
        "learn_step": cfg.learn_step,
        "steps": steps,
        "rounds": args.rounds,
        "updates": int(records["train"]["n_updates"][-1]),
        "env_only_steps_per_s": round(steps / env_wall, 1),
        "train_steps_per_s": round(steps / train_wall, 1),
        "cost_ratio_wall": round(train_wall / env_wall, 3),
        "env_only_steps_per_cpu_s": round(steps / env_cpu, 1),
        "train_steps_per_cpu_s": round(steps / train_cpu, 1),
        "cost_ratio_cpu": round(train_cpu / env_cpu, 3),
        "pettingzoo_env_steps_per_cpu_s": round(steps / pz_cpu, 1),
        "env_speedup_over_pettingzoo_cpu": round(pz_cpu / env_cpu, 3),
        "cost_ratio_vs_pettingzoo_env_cpu": round(train_cpu / pz_cpu, 3),
    }
    for label in makes:  # the rate of a long run: what one run pays once taken out
        cpu = best[label][1] - best[f"{label}_setup"][1]
        report[f"{label}_setup_cpu_s"] = round(best[f"{label}_setup"][1], 3)
        report[f"{label}_steps_per_cpu_s_without_setup"] = round(steps / cpu, 1)
    factories = {"update": make_learner}
    if args.per_agent:
        factories["per_agent_update"] = makes["per_agent_train"]
    for label, (wall, cpu) in update_costs(args.env, cfg, args.device, factories).items():
        report[f"{label}_ms"] = round(1e3 * wall, 3)
        report[f"{label}_cpu_ms"] = round(1e3 * cpu, 3)
    if args.per_agent:
        before_wall, before_cpu = best["per_agent_train"]
        report["per_agent_train_steps_per_cpu_s"] = round(steps / before_cpu, 1)
        report["train_speedup_cpu"] = round(before_cpu / train_cpu, 3)
        report["update_speedup_cpu"] = round(
            report["per_agent_update_cpu_ms"] / report["update_cpu_ms"], 3
        )
        report["same_records"] = _same_records(records["train"], records["per_agent_train"])
    report.update(acting_cost(args.env, cfg))
    print(json.dumps(report))


if __name__ == "__main__":
    main()
