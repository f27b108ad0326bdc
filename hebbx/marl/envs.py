"""PettingZoo adapters: the two SISL benchmarks of the paper, seeding, and one episode metric.

Environments (PettingZoo 1.25.0, ``parallel_env``, default settings, no rendering; both are
stepped by ``hebbx.marl.direct``, which returns ``parallel_env``'s results without its
wrappers):

- ``"multiwalker"``: ``pettingzoo.sisl.multiwalker_v9``, 3 walkers, obs 31, action 4 in [-1, 1],
  500 steps. A falling walker ends the episode for all (``terminate_on_fall=True``); note that
  multiwalker reports its 500-step time limit as a *termination*, not a truncation.
- ``"waterworld"``: ``pettingzoo.sisl.waterworld_v4`` with ``n_pursuers=5`` (the paper's table;
  PettingZoo's default is 2), obs 242, action 2 in [-1, 1], 500 steps (truncation).

Agents are always stacked in ``env.possible_agents`` order into ``(n_agents, dim)`` arrays; an
agent that is no longer in ``env.agents`` gets a zero observation row, contributes reward 0, and
is sent no action.

The episode metric (``run_episode``), shared by the evolved controllers and MADDPG/MATD3 so that
one figure compares them: the return of agent i is the plain sum of its rewards over the
episode (no discount; steps after agent i is done add nothing), and the episode return is the
mean of those sums over ``possible_agents``.

Seeding: every ``reset`` receives an explicit integer seed, drawn by the caller from a numpy
Generator (``draw_reset_seed``); PettingZoo's SISL environments reseed their ``np_random``
from it, which makes a multiwalker (Box2D) episode a pure function of (seed, policy).

waterworld is not quite: pymunk's Chipmunk keys its cache of contacts by the shapes' memory
addresses (``CP_HASH_PAIR((cpHashValue)a, (cpHashValue)b)`` in cpSpaceStep.c) and fires the
"separate" callbacks, which waterworld's food/poison counters and respawns depend on, in that
hash order. So an episode can depend on where the allocator put the shapes: measured here,
one genome and seed replayed 4 times in a row on one env instance (30 steps, 5 pursuers)
gave returns 8.84, 8.84, 6.46, 8.84. Most episodes replay exactly (a fresh process replaying
the same calls gives the same numbers); those with simultaneous contacts on food may not.
Waterworld results are therefore reproducible in distribution, not always bit for bit, and a
resumed waterworld run may differ from an uninterrupted one. hebbx cannot fix this without
changing the environment.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hebbx.marl import direct

PolicyFn = Callable[[np.ndarray], np.ndarray]
"""Maps stacked observations ``(n_agents, obs_dim)`` to actions ``(n_agents, act_dim)``.

A stateful policy (e.g. a Hebbian network) must be reset by the caller before each episode.
"""


@dataclass(frozen=True)
class EnvEntry:
    module: str  # importable PettingZoo module exposing ``parallel_env``
    version: str  # PettingZoo's versioned name, recorded with every result
    defaults: Mapping[str, Any]  # hebbx's deviations from PettingZoo's defaults


ENVS: dict[str, EnvEntry] = {
    "multiwalker": EnvEntry("pettingzoo.sisl.multiwalker_v9", "multiwalker_v9", {}),
    # METHOD.md section 6: the paper's table has 5 agents, PettingZoo 1.25.0 defaults to 2.
    "waterworld": EnvEntry("pettingzoo.sisl.waterworld_v4", "waterworld_v4", {"n_pursuers": 5}),
}

# waterworld's candidate settings (issue 32; docs/marl.md, "The waterworld setting"): PettingZoo
# 1.25's waterworld docstring documents other defaults than its code has. Each is a set of
# PettingZoo kwargs on top of ENVS["waterworld"].defaults (5 pursuers), named by a marl job's
# `waterworld_setting`. "documented" keeps the code's 30 sensors: the paper's table gives 242
# inputs (8 x 30 + 2), where the docstring's 20 would give 162.
WATERWORLD_SETTINGS: dict[str, dict[str, Any]] = {
    "code": {},  # PettingZoo's code defaults: n_coop 1, max accel 0.5, speeds 0.1
    "coop2": {"n_coop": 2},  # food needs two pursuers (the paper: "aggregation of two agents")
    "documented": {
        "n_coop": 2,
        "obstacle_radius": 0.2,
        "pursuer_max_accel": 0.01,  # the paper's action space [-0.01, 0.01]
        "evader_speed": 0.01,
        "poison_speed": 0.01,
    },
}

# Reset seeds are drawn in [0, 2**31 - 1): valid for every seeding API on the way down.
_SEED_HIGH = 2**31 - 1


def env_kwargs(name: str, **overrides: Any) -> dict[str, Any]:
    """The keyword arguments ``make_env`` passes to ``parallel_env`` (defaults, then overrides)."""
    entry = _entry(name)
    if "render_mode" in overrides and overrides["render_mode"] is not None:
        raise ValueError(f"make_env({name!r}): rendering is not supported (render_mode=None)")
    return {**entry.defaults, **overrides, "render_mode": None}


def make_env(name: str, **overrides: Any) -> Any:
    """A ``ParallelEnv`` for ``name`` ("multiwalker" or "waterworld"): PettingZoo's, or where
    it gives the same results step for step, ``hebbx.marl.direct``'s cheaper driver of the same
    environment (waterworld's observations computed by ``hebbx.marl.waterworld_obs``, the
    same numbers); the drivers only under the pinned PettingZoo, whose code they follow."""
    kwargs = env_kwargs(name, **overrides)
    if direct.supports(name, kwargs):
        return direct.driver(name)(**kwargs)
    return make_pettingzoo_env(name, **overrides)


def make_pettingzoo_env(name: str, **overrides: Any) -> Any:
    """PettingZoo's own ``parallel_env`` for ``name``, wrappers and all."""
    entry = _entry(name)
    module = importlib.import_module(entry.module)
    return module.parallel_env(**env_kwargs(name, **overrides))


@dataclass(frozen=True)
class EnvSpec:
    """Shapes and bounds of a homogeneous multi-agent environment."""

    agents: tuple[str, ...]
    obs_dim: int
    act_dim: int
    act_low: float
    act_high: float

    @property
    def n_agents(self) -> int:
        return len(self.agents)


def env_spec(env: Any) -> EnvSpec:
    """Read the agents, obs/action sizes and action bounds; all agents must share them."""
    agents = tuple(env.possible_agents)
    obs_shapes = {tuple(env.observation_space(a).shape) for a in agents}
    act_spaces = [env.action_space(a) for a in agents]
    act_shapes = {tuple(s.shape) for s in act_spaces}
    if len(obs_shapes) != 1 or len(act_shapes) != 1:
        raise ValueError(f"env {type(env).__name__}: agents have different obs/action shapes")
    (obs_shape,), (act_shape,) = obs_shapes, act_shapes
    if len(obs_shape) != 1 or len(act_shape) != 1:
        raise ValueError(f"env {type(env).__name__}: only flat Box spaces are supported")
    lows = np.concatenate([np.asarray(s.low, dtype=np.float64).ravel() for s in act_spaces])
    highs = np.concatenate([np.asarray(s.high, dtype=np.float64).ravel() for s in act_spaces])
    if np.ptp(lows) != 0 or np.ptp(highs) != 0:
        raise ValueError(f"env {type(env).__name__}: action bounds differ between dimensions")
    return EnvSpec(agents, int(obs_shape[0]), int(act_shape[0]), float(lows[0]), float(highs[0]))


def env_metadata(name: str, env: Any | None = None, **overrides: Any) -> dict[str, Any]:
    """What a result must record about its environment (JSON-friendly)."""
    import pettingzoo

    entry = _entry(name)
    own = env is None
    env = make_env(name, **overrides) if own else env
    try:
        spec = env_spec(env)
    finally:
        if own:
            env.close()
    kwargs = env_kwargs(name, **overrides)
    kwargs.pop("render_mode")
    return {
        "env": name,
        "env_version": entry.version,
        "env_module": entry.module,
        "pettingzoo_version": pettingzoo.__version__,
        "n_agents": spec.n_agents,
        "agents": list(spec.agents),
        "obs_dim": spec.obs_dim,
        "act_dim": spec.act_dim,
        "act_low": spec.act_low,
        "act_high": spec.act_high,
        "env_kwargs": kwargs,
        "overrides": dict(overrides),
    }


def draw_reset_seed(rng: np.random.Generator) -> int:
    """One reset seed from the caller's Generator."""
    return int(rng.integers(0, _SEED_HIGH))


def stack_obs(
    obs: Mapping[str, Any],
    agents: tuple[str, ...] | list[str],
    obs_dim: int,
    dtype: type = np.float32,
    live: list[str] | None = None,
) -> np.ndarray:
    """``(n_agents, obs_dim)`` in ``agents`` order; zero rows for agents missing from ``obs``.

    ``live``: if given, agents not in it also get zero rows. PettingZoo returns a final
    observation for an agent on the step it finishes; it is no input for the next action.
    """
    out = np.zeros((len(agents), obs_dim), dtype=dtype)
    for i, agent in enumerate(agents):
        if agent in obs and (live is None or agent in live):
            out[i] = np.asarray(obs[agent], dtype=dtype).reshape(obs_dim)
    return out


def stack_values(
    values: Mapping[str, Any], agents: tuple[str, ...] | list[str], missing: float = 0.0
) -> np.ndarray:
    """Per-agent scalars (rewards, flags) as float64 ``(n_agents,)``; ``missing`` fills gaps."""
    return np.array([float(values.get(a, missing)) for a in agents], dtype=np.float64)


def action_dict(
    actions: np.ndarray, agents: tuple[str, ...] | list[str], live: list[str], spec: EnvSpec
) -> dict[str, np.ndarray]:
    """Actions for the live agents only, clipped to the action bounds, as float32."""
    actions = np.asarray(actions)
    if actions.shape != (len(agents), spec.act_dim):
        raise ValueError(
            f"policy returned actions of shape {actions.shape}, "
            f"expected {(len(agents), spec.act_dim)}"
        )
    clipped = np.clip(actions, spec.act_low, spec.act_high).astype(np.float32)
    index = {a: i for i, a in enumerate(agents)}
    return {a: clipped[index[a]] for a in live}


def run_episode(
    env: Any,
    policy_fn: PolicyFn,
    seed: int,
    max_steps: int | None = None,
) -> tuple[float, int]:
    """One episode from ``reset(seed=seed)``: (mean over agents of summed rewards, steps).

    The episode ends when no agent is left (terminated or truncated) or after ``max_steps``
    parallel steps. Actions are clipped to the action space.
    """
    spec = env_spec(env)
    obs, _ = env.reset(seed=int(seed))
    returns = np.zeros(spec.n_agents, dtype=np.float64)
    steps = 0
    while env.agents and (max_steps is None or steps < max_steps):
        live = list(env.agents)
        stacked = stack_obs(obs, spec.agents, spec.obs_dim, live=live)
        actions = action_dict(policy_fn(stacked), spec.agents, live, spec)
        obs, rewards, _, _, _ = env.step(actions)
        returns += stack_values(rewards, spec.agents)
        steps += 1
    return float(returns.mean()), steps


def _entry(name: str) -> EnvEntry:
    if name not in ENVS:
        raise ValueError(f"unknown MARL env {name!r}; known: {sorted(ENVS)}")
    return ENVS[name]
