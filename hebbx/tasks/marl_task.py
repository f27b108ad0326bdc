"""Task "marl": one run of one method on one PettingZoo SISL env, logged against env steps.

Config (``validate_config`` gives the canonical form, every default explicit, only the table
of the job's method kept, so a MADDPG setting never changes a Hebbian job's id)::

    env = "multiwalker" | "waterworld"
    env_overrides = {}            # PettingZoo kwargs beyond hebbx's (waterworld n_pursuers=5)
    method = "hebbian" | "baseline" | "maddpg" | "matd3"
    budget_steps = 5_400_000      # env steps (one parallel_env step = one timestep)
    eval_every_steps = 100_000
    eval_episodes = 10
    episode_steps = <int>         # optional cap on every episode (training and evaluation)
    [evolved]                     # hebbian, baseline: separable CMA-ES
    population, sigma0, x0_low, x0_high, hidden, episodes, eval_workers, mu, rule_bound
    [maddpg] / [matd3]            # MARLConfig fields (not `algorithm`), and
    device, keep_buffer, checkpoint_every_steps

Tables (one schema for all methods, so one figure and one table compare them):

- ``curve``: ``method, env, eval_at, step, episode_return, train_return, train_best,
  generation, n_updates, wall_s``. ``episode_return`` is the shared metric: the mean
  ``run_episode`` return over ``eval_episodes`` evaluation episodes whose seeds are fixed per
  run. ``eval_at`` is the grid 0 (RL only), ``eval_every_steps``, 2 x ..., and the budget;
  ``step`` is the env steps spent when the evaluated policy was made: equal to ``eval_at``
  for MADDPG/MATD3, and the end of the first generation at or past ``eval_at`` for the
  evolved methods, whose evaluated policy is that generation's best genome (its agents start
  from fresh random weights in every evaluation episode). ``train_return``: mean return of
  the training episodes since the previous row (RL) or of that generation's population;
  ``train_best``: that generation's best fitness (evolved only). ``wall_s``: seconds so far,
  summed over resumed sessions (evolved: the generations' fitness evaluations; MADDPG/MATD3:
  the trainer's wall time, evaluations included).
- ``final``: one row, the last curve row plus what a results table needs: ``budget_steps``,
  ``best_fitness`` (evolved: best training fitness of the run), ``genome`` (evolved: the last
  evaluated genome), ``optimizer``, ``n_params``, and the env's ``env_version``,
  ``pettingzoo_version``, ``n_agents``, ``env_kwargs`` (JSON).
- ``generations`` (evolved only): CMA-ES statistics per generation, with ``step`` = env steps
  used so far.

Every table's schema metadata also holds ``hebbx.marl`` (JSON: env metadata and optimizer).

Budget: MADDPG/MATD3 stop exactly at ``budget_steps``. CMA-ES checks the budget before each
generation, so an evolved run ends with the first generation at or past the budget
(overshoot < one generation: population x episode length). Evaluation episodes are never
counted. Evolved runs use pycma's separable (diagonal) CMA-ES (``CMA_diagonal``).

``eval_workers`` (evolved): processes playing a generation's episodes. Results do not depend
on it (every episode has its own seed), but it is part of the config and so of the job id.
Keep 1 inside a runner job: the runner already runs one job per core.

Checkpoints in ``ctx.checkpoint_dir``: ``cmaes.pkl`` (every generation) and ``evals.json``
(evaluations done) for the evolved methods; ``marl.pt`` (networks, optimisers, replay
buffer, random state, records; at episode ends every ``checkpoint_every_steps``) for
MADDPG/MATD3. A resumed job returns the tables an uninterrupted one does (wall_s aside).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from hebbx.atomic import atomic_write_text
from hebbx.evolve import CMAConfig, Generation, run_cmaes
from hebbx.seeding import child
from hebbx.spec.errors import Problem
from hebbx.tasks import ConfigSchema, JobContext, register

ENVS = ("multiwalker", "waterworld")
EVOLVED = ("hebbian", "baseline")
RL = ("maddpg", "matd3")
METHODS = EVOLVED + RL
EVAL_SEED_KEY = 3  # run_cmaes uses children 0, 1 and 2 of the job seed
EVALS_FILE = "evals.json"
RL_CHECKPOINT = "marl.pt"

CURVE_SCHEMA = pa.schema(
    [
        ("method", pa.string()),
        ("env", pa.string()),
        ("eval_at", pa.int64()),
        ("step", pa.int64()),
        ("episode_return", pa.float64()),
        ("train_return", pa.float64()),
        ("train_best", pa.float64()),
        ("generation", pa.int64()),
        ("n_updates", pa.int64()),
        ("wall_s", pa.float64()),
    ]
)
FINAL_SCHEMA = pa.schema(
    [
        *CURVE_SCHEMA,
        ("budget_steps", pa.int64()),
        ("best_fitness", pa.float64()),
        ("genome", pa.list_(pa.float64())),
        ("optimizer", pa.string()),
        ("n_params", pa.int64()),
        ("env_version", pa.string()),
        ("pettingzoo_version", pa.string()),
        ("n_agents", pa.int64()),
        ("env_kwargs", pa.string()),
    ]
)
GENERATIONS_SCHEMA = pa.schema(
    [
        ("generation", pa.int64()),
        ("step", pa.int64()),
        ("best", pa.float64()),
        ("median", pa.float64()),
        ("mean", pa.float64()),
        ("std", pa.float64()),
        ("sigma", pa.float64()),
        ("best_so_far", pa.float64()),
        ("wall_s", pa.float64()),
    ]
)

# ----------------------------------------------------------------------------- config

_TOP: dict[str, tuple[str, Any]] = {
    "env": ("str", None),
    "method": ("str", None),
    "env_overrides": ("dict", {}),
    "budget_steps": ("int", 5_400_000),
    "eval_every_steps": ("int", 100_000),
    "eval_episodes": ("int", 10),
    "episode_steps": ("int|None", None),
}
_EVOLVED: dict[str, tuple[str, Any]] = {
    "population": ("int", 30),
    "sigma0": ("float", 1.0),
    "x0_low": ("float", -1.0),
    "x0_high": ("float", 1.0),
    "hidden": ("ints", [16]),
    "episodes": ("int", 1),
    "eval_workers": ("int", 1),
    "mu": ("float", 0.1),
    "rule_bound": ("float", 5.0),
}
_HEBBIAN_ONLY = ("mu", "rule_bound")
_TRAINER: dict[str, tuple[str, Any]] = {
    "device": ("str", "cpu"),
    "keep_buffer": ("bool", True),
    "checkpoint_every_steps": ("int|None", None),
}


def _rl_fields() -> dict[str, tuple[str, Any]]:
    from hebbx.marl.config import MARLConfig

    kinds = {int: "int", float: "float", str: "str", bool: "bool", tuple: "ints"}
    out = {}
    for f in dataclasses.fields(MARLConfig):
        if f.name != "algorithm":
            out[f.name] = (kinds[type(f.default)], f.default)
    return out


def _conform(kind: str, value: Any) -> tuple[bool, Any]:
    if kind.endswith("|None"):
        if value is None:
            return True, None
        kind = kind[: -len("|None")]
    if kind == "bool":
        return isinstance(value, bool), value
    if isinstance(value, bool):
        return False, value
    if kind == "int":
        return isinstance(value, int), value
    if kind == "float":
        ok = isinstance(value, int | float) and math.isfinite(value)
        return ok, float(value) if ok else value
    if kind == "str":
        return isinstance(value, str), value
    if kind == "dict":
        return isinstance(value, dict), dict(value) if isinstance(value, dict) else value
    if kind == "ints":
        ok = isinstance(value, list | tuple) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        )
        return ok, list(value) if ok else value
    raise AssertionError(kind)


def _table(raw: Any, fields: dict[str, tuple[str, Any]], where: str) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: must be a table")
    out = {}
    for name, value in raw.items():
        if name not in fields:
            raise ValueError(f"{where}{name}: unknown key (known: {', '.join(sorted(fields))})")
        ok, value = _conform(fields[name][0], value)
        if not ok:
            raise ValueError(f"{where}{name}: expected {fields[name][0]}, got {value!r}")
        out[name] = value
    for name, (_, default) in fields.items():
        if name not in out:
            if default is None and name in ("env", "method"):
                raise ValueError(f"{where}{name}: required key is missing")
            out[name] = json.loads(json.dumps(default))
    return out


def _positive(table: dict, names: tuple[str, ...], where: str) -> None:
    for name in names:
        if table[name] is not None and table[name] < 1:
            raise ValueError(f"{where}{name}: must be >= 1, got {table[name]}")


def validate_config(config: dict) -> dict:
    """The canonical config of a marl job; ValueError ``key: problem`` on the first problem."""
    method_tables = {"evolved": _EVOLVED, "maddpg": None, "matd3": None}
    top = _table({k: v for k, v in config.items() if k not in method_tables}, _TOP, "")
    if top["env"] not in ENVS:
        raise ValueError(f"env: unknown env {top['env']!r} (known: {', '.join(ENVS)})")
    method = top["method"]
    if method not in METHODS:
        raise ValueError(f"method: unknown method {method!r} (known: {', '.join(METHODS)})")
    _positive(top, ("budget_steps", "eval_every_steps", "eval_episodes", "episode_steps"), "")
    if "render_mode" in top["env_overrides"]:
        raise ValueError("env_overrides.render_mode: rendering is not supported")
    if method in EVOLVED:
        ev = _table(config.get("evolved", {}), _EVOLVED, "evolved.")
        _positive(ev, ("episodes", "eval_workers"), "evolved.")
        if ev["population"] < 2:
            raise ValueError(f"evolved.population: must be >= 2, got {ev['population']}")
        if not ev["sigma0"] > 0:
            raise ValueError(f"evolved.sigma0: must be > 0, got {ev['sigma0']}")
        if not ev["x0_low"] < ev["x0_high"]:
            raise ValueError("evolved.x0_low: must be < x0_high")
        if not ev["hidden"] or min(ev["hidden"]) < 1:
            raise ValueError(f"evolved.hidden: need positive layer sizes, got {ev['hidden']}")
        if method != "hebbian":
            for name in _HEBBIAN_ONLY:
                del ev[name]
        return {**top, "evolved": ev}
    fields = {**_rl_fields(), **_TRAINER}
    rl = _table(config.get(method, {}), fields, f"{method}.")
    _positive(rl, ("checkpoint_every_steps",), f"{method}.")
    try:
        _marl_config(method, rl)
    except ValueError as exc:  # "MARLConfig: invalid value for 'tau': 2.0"
        found = re.search(r"invalid value for '(\w+)': (.*)", str(exc))
        name, value = found.groups() if found else ("", str(exc))
        raise ValueError(f"{method}.{name}: invalid value {value}") from None
    return {**top, method: rl}


def _marl_config(method: str, table: dict):
    from hebbx.marl.config import MARLConfig

    kw = {k: v for k, v in table.items() if k not in _TRAINER}
    for key in ("actor_hidden", "critic_hidden"):
        kw[key] = tuple(kw[key])
    return MARLConfig(algorithm=method, **kw)


def _validate(config: dict) -> dict:
    """validate_config for the spec layer: its ``key: problem`` at that key."""
    try:
        return validate_config(config)
    except ValueError as exc:
        head, sep, rest = str(exc).partition(": ")
        key = tuple(head.split(".")) if sep and head else ()
        raise Problem(key, rest if sep else str(exc)) from None


SCHEMA = ConfigSchema(_validate, cost=lambda c: float(c["budget_steps"]), cost_unit="env steps")


# ----------------------------------------------------------------------------- task


@register("marl", schema=SCHEMA)
def marl_task(config: dict, seed: np.random.SeedSequence, ctx: JobContext) -> dict[str, pa.Table]:
    """Run one marl job (see the module docstring for config, tables and checkpoints)."""
    from hebbx.marl.envs import env_metadata

    cfg = validate_config(config)
    meta = env_metadata(cfg["env"], **cfg["env_overrides"])
    if cfg["method"] in EVOLVED:
        rows, extra, tables = _run_evolved(cfg, seed, ctx)
    else:
        rows, extra, tables = _run_rl(cfg, seed, ctx)
    info = {"env": meta, "optimizer": extra["optimizer"], "method": cfg["method"]}
    schema_meta = {"hebbx.marl": json.dumps(info, sort_keys=True)}
    last = rows[-1]
    final = {
        **last,
        "budget_steps": cfg["budget_steps"],
        "best_fitness": extra["best_fitness"],
        "genome": extra["genome"],
        "optimizer": extra["optimizer"],
        "n_params": extra["n_params"],
        "env_version": meta["env_version"],
        "pettingzoo_version": meta["pettingzoo_version"],
        "n_agents": meta["n_agents"],
        "env_kwargs": json.dumps(meta["env_kwargs"], sort_keys=True),
    }
    out = {
        "curve": _rows_table(rows, CURVE_SCHEMA.with_metadata(schema_meta)),
        "final": _rows_table([final], FINAL_SCHEMA.with_metadata(schema_meta)),
    }
    out.update(
        {
            k: pa.Table.from_pylist(v, schema=GENERATIONS_SCHEMA.with_metadata(schema_meta))
            for k, v in tables.items()
        }
    )
    return out


def _rows_table(rows: list[dict], schema: pa.Schema) -> pa.Table:
    return pa.Table.from_pylist([{k: r.get(k) for k in schema.names} for r in rows], schema=schema)


def _eval_grid(budget: int, every: int) -> list[int]:
    grid = list(range(every, budget + 1, every))
    return grid if grid and grid[-1] == budget else [*grid, budget]


# ----- evolved ---------------------------------------------------------------------------


def _run_evolved(cfg: dict, seed: np.random.SeedSequence, ctx: JobContext):
    from hebbx.marl.envs import env_spec, make_env
    from hebbx.marl.evolved import PopulationEvaluator, controller_for

    ev, method = cfg["evolved"], cfg["method"]
    probe = make_env(cfg["env"], **cfg["env_overrides"])
    try:
        spec = env_spec(probe)
    finally:
        probe.close()
    options = {k: ev[k] for k in _HEBBIAN_ONLY if k in ev}
    controller = controller_for(method, spec, tuple(ev["hidden"]), **options)
    budget, per_gen_min = cfg["budget_steps"], ev["population"] * ev["episodes"]
    cma = CMAConfig(
        population=ev["population"],
        generations=max(1, math.ceil(budget / per_gen_min)),
        sigma0=ev["sigma0"],
        x0_low=ev["x0_low"],
        x0_high=ev["x0_high"],
        separable=True,
        max_evaluations=budget,
    )
    grid = _eval_grid(budget, cfg["eval_every_steps"])
    eval_seeds = [child(seed, EVAL_SEED_KEY, e) for e in range(cfg["eval_episodes"])]
    ckpt_dir = Path(ctx.checkpoint_dir) if ctx.checkpoint_dir is not None else None
    # generation -> evaluation return, and the last grid point evaluated while running; the
    # pass over run_cmaes's records at the end decides which generation stands for which
    # grid point, and evaluates whatever a killed session left out.
    evals, covered = _load_evals(ckpt_dir)

    with PopulationEvaluator(
        cfg["env"], controller, ev["eval_workers"], cfg["episode_steps"], cfg["env_overrides"]
    ) as evaluator:

        def evaluate_genome(genome: list[float]) -> float:
            rows = np.repeat(np.asarray(genome)[None, :], len(eval_seeds), axis=0)
            returns, _ = evaluator.episodes(rows, eval_seeds)
            return float(returns.mean())

        def fitness(genomes: np.ndarray, gen_seed: np.random.SeedSequence):
            return evaluator.fitness(genomes, gen_seed, ev["episodes"])

        def on_generation(rec: Generation) -> None:
            nonlocal covered
            due = [b for b in grid if covered < b <= rec.evaluations]
            if due:
                if rec.generation not in evals:
                    evals[rec.generation] = evaluate_genome(rec.best_genome)
                covered = due[-1]
                _save_evals(ckpt_dir, evals, covered)
            message = {
                "step": rec.evaluations,
                "budget_steps": budget,
                "generation": rec.generation + 1,
                "best": rec.best_so_far,
            }
            if rec.generation in evals:
                message["episode_return"] = evals[rec.generation]
            ctx.report(message)

        records = run_cmaes(
            fitness,
            controller.genome_size,
            controller.bounds,
            cma,
            seed,
            ckpt_dir,
            on_generation,
            note=ctx.note,
        )
        rows = []
        wall = np.cumsum([r.wall_s for r in records])
        previous = 0
        for rec, wall_s in zip(records, wall, strict=True):
            for b in (b for b in grid if previous < b <= rec.evaluations):
                if rec.generation not in evals:  # evaluated in a session that was killed
                    evals[rec.generation] = evaluate_genome(rec.best_genome)
                rows.append(
                    {
                        "method": method,
                        "env": cfg["env"],
                        "eval_at": b,
                        "step": rec.evaluations,
                        "episode_return": evals[rec.generation],
                        "train_return": rec.mean,
                        "train_best": rec.best,
                        "generation": rec.generation,
                        "n_updates": None,
                        "wall_s": float(wall_s),
                    }
                )
            previous = rec.evaluations
    generations = [
        {
            "generation": r.generation,
            "step": r.evaluations,
            "best": r.best,
            "median": r.median,
            "mean": r.mean,
            "std": r.std,
            "sigma": r.sigma,
            "best_so_far": r.best_so_far,
            "wall_s": r.wall_s,
        }
        for r in records
    ]
    last = records[-1]
    extra = {
        "optimizer": "sep-CMA-ES (pycma CMA_diagonal)",
        "best_fitness": last.best_so_far,
        "genome": list(last.best_genome),
        "n_params": controller.genome_size,
    }
    return rows, extra, {"generations": generations}


def _load_evals(ckpt_dir: Path | None) -> tuple[dict[int, float], int]:
    path = ckpt_dir / EVALS_FILE if ckpt_dir is not None else None
    if path is None or not path.exists():
        return {}, 0
    try:
        saved = json.loads(path.read_text())
        return {int(k): float(v) for k, v in saved["evals"].items()}, int(saved["covered"])
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: not a hebbx marl evaluation record ({exc})") from None


def _save_evals(ckpt_dir: Path | None, evals: dict[int, float], covered: int) -> None:
    if ckpt_dir is None:
        return
    payload = {"evals": {str(k): v for k, v in sorted(evals.items())}, "covered": covered}
    atomic_write_text(ckpt_dir / EVALS_FILE, json.dumps(payload))


# ----- MADDPG / MATD3 --------------------------------------------------------------------


def _run_rl(cfg: dict, seed: np.random.SeedSequence, ctx: JobContext):
    from hebbx.marl.envs import env_spec, make_env
    from hebbx.marl.train import train

    method = cfg["method"]
    table = cfg[method]
    marl_cfg = _marl_config(method, table)
    ckpt = Path(ctx.checkpoint_dir) / RL_CHECKPOINT if ctx.checkpoint_dir is not None else None
    budget = cfg["budget_steps"]
    progress: Callable[[int, int], None] = lambda step, total: ctx.report(  # noqa: E731
        {"step": step, "budget_steps": total}
    )
    rec = train(
        cfg["env"],
        marl_cfg,
        seed,
        budget,
        cfg["eval_every_steps"],
        cfg["eval_episodes"],
        ckpt,
        progress,
        checkpoint_every_steps=table["checkpoint_every_steps"],
        env_overrides=cfg["env_overrides"],
        device=table["device"],
        keep_buffer=table["keep_buffer"],
        eval_max_steps=cfg["episode_steps"],
        max_episode_steps=cfg["episode_steps"],
    )
    rows = [
        {
            "method": method,
            "env": cfg["env"],
            "eval_at": int(s),
            "step": int(s),
            "episode_return": float(r),
            "train_return": float(t),
            "train_best": None,
            "generation": None,
            "n_updates": int(n),
            "wall_s": float(w),
        }
        for s, r, t, n, w in zip(
            rec["step"],
            rec["episode_return"],
            rec["train_return"],
            rec["n_updates"],
            rec["wall_time"],
            strict=True,
        )
    ]
    probe = make_env(cfg["env"], **cfg["env_overrides"])
    try:
        spec = env_spec(probe)
    finally:
        probe.close()
    extra = {
        "optimizer": method,
        "best_fitness": None,
        "genome": None,
        "n_params": _rl_param_count(marl_cfg, spec.n_agents, spec.obs_dim, spec.act_dim),
    }
    return rows, extra, {}


def _rl_param_count(cfg, n_agents: int, obs_dim: int, act_dim: int) -> int:
    """Actor and critic parameters of all agents, targets not counted (the paper's count)."""

    def mlp(sizes: list[int]) -> int:
        return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))

    actor = mlp([obs_dim, *cfg.actor_hidden, act_dim])
    critic = mlp([n_agents * (obs_dim + act_dim), *cfg.critic_hidden, 1])
    return n_agents * (actor + (2 if cfg.algorithm == "matd3" else 1) * critic)
