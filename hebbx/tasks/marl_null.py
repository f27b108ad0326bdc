"""MARL null levels (issue 33): controllers that do not work, played as "runs" of the marl
task so that their finals sit in the same tables as the trained methods'.

A null job trains nothing: it plays its ``eval_episodes`` fixed evaluation episodes (seeded
as a trained run's are, from its own job seed) with one policy and stores one curve row
(``eval_at`` 0) and the final row. Over many runs, the finals' spread is that of the null's
controllers, as a trained method's is that of its runs:

- ``nothing``: every action 0;
- ``random_actions``: uniform in the action space, drawn at every step;
- ``random_static``: one Baseline network (the [evolved] shape), its genome drawn as
  generation 0's mean of a Baseline run with this seed (U[x0_low, x0_high]: CMA-ES's x0), so
  it is also the Baseline's generation-0 null;
- ``random_redrawn``: a Baseline network whose weights are drawn afresh at every episode
  reset (the controller's ``weight_init``), as ``acting_weights = "redrawn"`` plays it;
- ``x0_hebbian``: Hebbian rules drawn as generation 0's mean of a Hebbian run with this
  seed, its agents' weights drawn at every episode as the Hebbian's are.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hebbx.core.seeding import child

NULL_METHODS = ("nothing", "random_actions", "random_static", "random_redrawn", "x0_hebbian")
# the evolved kind whose network a null plays (None: no network)
NETWORK_OF = {"random_static": "baseline", "random_redrawn": "baseline", "x0_hebbian": "hebbian"}
# the [evolved] keys that shape a null's network; the rest (CMA-ES's) never act
NETWORK_KEYS = ("hidden", "x0_low", "x0_high", "mu", "rule_bound", "weight_init")
NETWORK_VARIANTS = {"output_activation": "tanh", "action_map": "identity"}  # kept off default
EPISODE_STEPS = 500  # for `hebbx plan` only: an episode's length when none is set


def canonical_null(top: dict, evolved: dict | None) -> dict:
    """A null job's canonical config: no budget (it trains nothing), and of [evolved] only
    what shapes its network (``evolved``: that table as its network's kind reads it)."""
    out = {k: v for k, v in top.items() if k not in ("budget_steps", "eval_every_steps")}
    if evolved is None:
        return out
    keys = NETWORK_KEYS + tuple(
        k for k, default in NETWORK_VARIANTS.items() if evolved.get(k, default) != default
    )
    return {**out, "evolved": {k: evolved[k] for k in keys if k in evolved}}


def cost_steps(config: dict) -> int:
    return config["eval_episodes"] * (config.get("episode_steps") or EPISODE_STEPS)


def run_null(cfg: dict, seed: np.random.SeedSequence, eval_seed_key: int):
    """-> (curve rows, extra) as the marl task's runs return them."""
    from hebbx.marl.envs import env_spec, make_env, run_episode
    from hebbx.marl.evolved import episode_start, play_episode

    method = cfg["method"]
    started = time.perf_counter()
    env = make_env(cfg["env"], **cfg["env_overrides"])
    try:
        spec = env_spec(env)
        seeds = [child(seed, eval_seed_key, e) for e in range(cfg["eval_episodes"])]
        controller, genome, acting = _network(cfg, spec, seed)
        returns = []
        for episode_seed in seeds:
            if controller is not None:
                ret, _ = play_episode(
                    env, controller, genome, episode_seed, cfg["episode_steps"], acting
                )
            else:
                reset_seed, rng = episode_start(episode_seed)
                policy = _action_policy(method, spec, rng)
                ret, _ = run_episode(env, policy, reset_seed, cfg["episode_steps"])
            returns.append(ret)
    finally:
        env.close()
    row = {
        "method": method,
        "env": cfg["env"],
        "eval_at": 0,
        "step": 0,
        "episode_return": float(np.mean(returns)),
        "train_return": None,
        "train_best": None,
        "generation": None,
        "n_updates": None,
        "wall_s": time.perf_counter() - started,
    }
    extra = {
        "optimizer": "none (a null level)",
        "best_fitness": None,
        "genome": None if genome is None else [float(g) for g in genome],
        "n_params": 0 if controller is None else controller.genome_size,
    }
    return [row], extra


def _action_policy(method: str, spec: Any, rng: np.random.Generator):
    shape = (spec.n_agents, spec.act_dim)
    if method == "nothing":
        zeros = np.zeros(shape)
        return lambda _obs: zeros
    return lambda _obs: rng.uniform(spec.act_low, spec.act_high, shape)


def _network(cfg: dict, spec: Any, seed: np.random.SeedSequence):
    """(controller, genome, acting) of a network null; (None, None, None) otherwise."""
    kind = NETWORK_OF.get(cfg["method"])
    if kind is None:
        return None, None, None
    from hebbx.core.cmaes import CMAConfig, initial_mean
    from hebbx.marl.evolved import Acting, controller_for

    ev = cfg["evolved"]
    options: dict[str, Any] = {"weight_init": ev["weight_init"]}
    if kind == "hebbian":
        options.update(mu=ev["mu"], rule_bound=ev["rule_bound"])
    activation = ev.get("output_activation", "tanh")
    if activation != "tanh":
        options["activations"] = ("tanh",) * len(ev["hidden"]) + (activation,)
    controller = controller_for(kind, spec, tuple(ev["hidden"]), **options)
    start = CMAConfig(x0_low=ev["x0_low"], x0_high=ev["x0_high"])
    genome = initial_mean(controller.genome_size, start, seed)  # as run_cmaes starts a run
    acting = Acting(
        redraw_weights=cfg["method"] == "random_redrawn",
        action_map=ev.get("action_map", "identity"),
    )
    return controller, genome, acting
