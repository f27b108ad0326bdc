"""Task "marl": one run of one method on one PettingZoo SISL env, logged against env steps.

Config (``validate_config`` gives the canonical form, every default explicit, only the table
of the job's method kept, so a MADDPG setting never changes a Hebbian job's id)::

    env = "multiwalker" | "waterworld"
    env_overrides = {}            # PettingZoo kwargs beyond hebbx's (waterworld n_pursuers=5)
    waterworld_setting = "code"   # hebbx.marl.envs.WATERWORLD_SETTINGS: folded into waterworld
                                  # jobs' env_overrides (not kept itself)
    method = "hebbian" | "baseline" | "maddpg" | "matd3"
    budget_steps = 5_400_000      # env steps (one parallel_env step = one timestep)
    eval_every_steps = 100_000
    eval_episodes = 10
    episode_steps = <int>         # optional cap on every episode (training and evaluation)
    [evolved]                     # hebbian, baseline: separable CMA-ES
    population, sigma0, x0_low, x0_high, hidden, episodes, eval_workers, mu, rule_bound,
    and the variants (kept only where not at their defaults): covariance, genome_bound,
    weight_init, output_activation, action_map, acting_weights (EvolvedSettings)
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
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
from pydantic import TypeAdapter

from hebbx.core.atomic import atomic_write_text
from hebbx.core.budget import POPULATION
from hebbx.core.seeding import child
from hebbx.spec.errors import Problem, format_key
from hebbx.spec.schemas import nested, plain, validated
from hebbx.tasks import ConfigSchema, JobContext, register
from hebbx.tasks.marl_null import NETWORK_OF, NULL_METHODS, canonical_null, cost_steps, run_null

ENVS = ("multiwalker", "waterworld")
EVOLVED = ("hebbian", "baseline")
RL = ("maddpg", "matd3")
METHODS = EVOLVED + RL + NULL_METHODS  # the nulls train nothing (hebbx.tasks.marl_null)
if TYPE_CHECKING:
    from hebbx.core.cmaes import Generation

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

# The config types, validated by pydantic at the spec boundary (no unknown keys, finite
# numbers); each __post_init__ names the field it is about first.
_PYDANTIC = {"extra": "forbid", "allow_inf_nan": False}


def _at_least_one(owner: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(owner, name)
        if value is not None and value < 1:
            raise ValueError(f"{name}: must be >= 1, got {value}")


@dataclass(frozen=True)
class MarlJob:
    """A marl job's top-level settings; its method's table is EvolvedSettings or
    MARLConfig + TrainerSettings."""

    env: str
    method: str
    env_overrides: dict[str, Any] = field(default_factory=dict)  # PettingZoo kwargs
    budget_steps: int = 5_400_000
    eval_every_steps: int = 100_000
    eval_episodes: int = 10
    episode_steps: int | None = None
    __pydantic_config__ = _PYDANTIC

    def __post_init__(self) -> None:
        if self.env not in ENVS:
            raise ValueError(f"env: unknown env {self.env!r} (known: {', '.join(ENVS)})")
        if self.method not in METHODS:
            known = ", ".join(METHODS)
            raise ValueError(f"method: unknown method {self.method!r} (known: {known})")
        _at_least_one(self, ("budget_steps", "eval_every_steps", "eval_episodes", "episode_steps"))


@dataclass(frozen=True)
class EvolvedSettings:
    """[evolved] (hebbian, baseline): separable CMA-ES over one network shared by the agents."""

    population: int = POPULATION
    sigma0: float = 1.0
    x0_low: float = -1.0
    x0_high: float = 1.0
    hidden: tuple[int, ...] = (16,)
    episodes: int = 1  # per genome per generation
    eval_workers: int = 1
    mu: float = 0.1  # hebbian only (HEBBIAN_ONLY)
    rule_bound: float = 5.0  # hebbian only
    # Variants (issue 32: why the paper's Baseline never learned), kept out of the canonical
    # config at their defaults (VARIANT_DEFAULTS), so the jobs made before them keep their ids.
    covariance: str = "diagonal"  # "full": pycma's full covariance (the authors' copy)
    genome_bound: float | None = None  # CMA-ES box [-b, b]; None: the controller's own
    weight_init: str = "uniform"  # Hebbian's starting weights, a redrawing Baseline's
    output_activation: str = "tanh"  # or "sigmoid": actions in (0, 1)
    action_map: str = "identity"  # or "2a-1": the output a sent as 2a - 1
    acting_weights: str = "genome"  # baseline: "redrawn" every episode, or only when evaluated
    __pydantic_config__ = _PYDANTIC

    def __post_init__(self) -> None:
        _at_least_one(self, ("episodes", "eval_workers"))
        from hebbx.control.registry import WEIGHT_INITS
        from hebbx.marl.evolved import ACTION_MAPS

        choices = {
            "covariance": COVARIANCES,
            "weight_init": WEIGHT_INITS,
            "output_activation": OUTPUT_ACTIVATIONS,
            "action_map": ACTION_MAPS,
            "acting_weights": ACTING_WEIGHTS,
        }
        for name, known in choices.items():
            if getattr(self, name) not in known:
                raise ValueError(f"{name}: unknown {getattr(self, name)!r} (known {known})")
        if self.genome_bound is not None and not self.genome_bound > 0:
            raise ValueError(f"genome_bound: must be > 0, got {self.genome_bound}")
        if self.genome_bound is not None and max(-self.x0_low, self.x0_high) > self.genome_bound:
            raise ValueError(
                f"genome_bound: the start [x0_low, x0_high] = [{self.x0_low}, {self.x0_high}] "
                f"must lie in the box [-{self.genome_bound}, {self.genome_bound}]"
            )
        if self.population < 2:
            raise ValueError(f"population: must be >= 2, got {self.population}")
        if not self.sigma0 > 0:
            raise ValueError(f"sigma0: must be > 0, got {self.sigma0}")
        if not self.x0_low < self.x0_high:
            raise ValueError("x0_low: must be < x0_high")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden: need positive layer sizes, got {list(self.hidden)}")


HEBBIAN_ONLY = ("mu", "rule_bound")
BASELINE_ONLY = ("acting_weights",)
COVARIANCES = ("diagonal", "full")
OUTPUT_ACTIVATIONS = ("tanh", "sigmoid")
ACTING_WEIGHTS = ("genome", "redrawn", "redrawn_in_evaluation")
VARIANT_DEFAULTS = {
    name: getattr(EvolvedSettings, name)
    for name in (
        "covariance",
        "genome_bound",
        "weight_init",
        "output_activation",
        "action_map",
        "acting_weights",
    )
}


@dataclass(frozen=True)
class TrainerSettings:
    """The [maddpg] / [matd3] keys beyond MARLConfig: how the trainer runs."""

    device: str = "cpu"
    keep_buffer: bool = True
    checkpoint_every_steps: int | None = None
    __pydantic_config__ = _PYDANTIC

    def __post_init__(self) -> None:
        _at_least_one(self, ("checkpoint_every_steps",))


@cache
def _adapter(config_type: type) -> TypeAdapter:
    return TypeAdapter(config_type)


def _fields(config_type: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(config_type))


def _settings(config_type: type, table: dict) -> dict[str, Any]:
    """A table as ``config_type`` reads it, every default explicit, as JSON types."""
    valid = validated(_adapter(config_type), table, _fields(config_type))
    return plain(dataclasses.asdict(valid))


def _rl_settings(method: str, table: Any) -> dict[str, Any]:
    from hebbx.marl.config import MARLConfig

    if not isinstance(table, dict):
        raise Problem((), "must be a table")
    trainer_keys = _fields(TrainerSettings)
    rl_keys = tuple(name for name in _fields(MARLConfig) if name != "algorithm")
    known = trainer_keys + rl_keys
    for name in table:
        if name not in known:
            raise Problem((name,), f"unknown key (known: {', '.join(sorted(known))})")
    rl = _settings(MARLConfig, {"algorithm": method, **_pick(table, rl_keys)})
    del rl["algorithm"]  # the job's method
    return {**rl, **_settings(TrainerSettings, _pick(table, trainer_keys))}


def _pick(table: dict, names: tuple[str, ...]) -> dict:
    return {k: v for k, v in table.items() if k in names}


def _waterworld_setting(config: dict) -> dict:
    """``config`` with ``waterworld_setting`` (a name of hebbx.marl.envs.WATERWORLD_SETTINGS)
    folded into a waterworld job's ``env_overrides`` and dropped: the canonical config holds
    the kwargs themselves, so "code" (no kwargs, the default) keeps the ids of jobs made
    before the key, and a multiwalker job's id never depends on it (``env_overrides`` wins
    where both set a kwarg)."""
    if "waterworld_setting" not in config:
        return config
    from hebbx.marl.envs import WATERWORLD_SETTINGS

    name = config["waterworld_setting"]
    if name not in WATERWORLD_SETTINGS:
        known = ", ".join(WATERWORLD_SETTINGS)
        raise Problem(("waterworld_setting",), f"unknown setting {name!r} (known: {known})")
    rest = {k: v for k, v in config.items() if k != "waterworld_setting"}
    overrides = rest.get("env_overrides", {})
    if rest.get("env") == "waterworld" and isinstance(overrides, dict):
        rest["env_overrides"] = {**WATERWORLD_SETTINGS[name], **overrides}
    return rest


def _canonical(config: dict) -> dict:
    method_tables = ("evolved", *RL)
    config = _waterworld_setting(config)
    top = _settings(MarlJob, {k: v for k, v in config.items() if k not in method_tables})
    if "render_mode" in top["env_overrides"]:
        raise Problem(("env_overrides", "render_mode"), "rendering is not supported")
    method = top["method"]
    if method in NULL_METHODS:
        kind = NETWORK_OF.get(method)
        evolved = None if kind is None else _evolved_table(config, kind)
        return canonical_null(top, evolved)
    if method in EVOLVED:
        evolved = _evolved_table(config, method)
        for name, default in VARIANT_DEFAULTS.items():
            if evolved.get(name, default) == default:
                evolved.pop(name, None)
        return {**top, "evolved": evolved}
    return {
        **top,
        method: nested(method, lambda t: _rl_settings(method, t), config.get(method, {})),
    }


def _evolved_table(config: dict, kind: str) -> dict:
    """The [evolved] table as an evolved method of ``kind`` reads it, every default
    explicit, without the other kind's keys."""
    evolved = nested("evolved", lambda t: _settings(EvolvedSettings, t), config.get("evolved", {}))
    for name in HEBBIAN_ONLY if kind != "hebbian" else BASELINE_ONLY:
        if name in BASELINE_ONLY and evolved[name] != VARIANT_DEFAULTS[name]:
            raise Problem(("evolved", name), "applies to the baseline only")
        del evolved[name]
    return evolved


def validate_config(config: dict) -> dict:
    """The canonical config of a marl job; ValueError ``key: problem`` on the first problem."""
    try:
        return _canonical(config)
    except Problem as p:
        raise ValueError(f"{format_key(p.key)}: {p.message}") from None


def _marl_config(method: str, table: dict):
    from hebbx.marl.config import MARLConfig

    kw = {k: v for k, v in table.items() if k not in _fields(TrainerSettings)}
    for key in ("actor_hidden", "critic_hidden"):
        kw[key] = tuple(kw[key])
    return MARLConfig(algorithm=method, **kw)


# CPU seconds per env step of one process by env and method: `python -m hebbx.marl.bench`
# (MADDPG / MATD3 training, updates included) and benchmarks/bench_marl.py (the evolved
# methods: one CMA-ES population, env + controller + glue), on the 2-core AMD EPYC (AVX2) VM,
# 2026-12-18, torch 1 thread, with hebbx's multiwalker driver and waterworld observations.
# `hebbx plan` scales them by the wall time of stored jobs where there are any.
STEP_SECONDS = {
    ("multiwalker", "hebbian"): 0.55e-3,
    ("multiwalker", "baseline"): 0.55e-3,
    ("multiwalker", "maddpg"): 0.96e-3,
    ("multiwalker", "matd3"): 1.01e-3,
    # waterworld without PettingZoo's wrappers (hebbx.marl.direct), 2026-12-24, AVX2:
    # benchmarks/bench_marl.py's population rate and hebbx.marl.bench's training rates
    ("waterworld", "hebbian"): 0.61e-3,
    ("waterworld", "baseline"): 0.61e-3,
    ("waterworld", "maddpg"): 1.17e-3,
    ("waterworld", "matd3"): 1.42e-3,
}


def _cost(config: dict) -> float:
    """A job's env steps weighted by what a step of its env and method costs (STEP_SECONDS):
    core-seconds on the benchmark machine."""
    if config["method"] in NULL_METHODS:  # episodes only, about as dear as the evolved's
        return float(cost_steps(config)) * STEP_SECONDS[(config["env"], "baseline")]
    return float(config["budget_steps"]) * STEP_SECONDS[(config["env"], config["method"])]


SCHEMA = ConfigSchema(
    _canonical,
    cost=_cost,
    cost_unit="benchmark core-seconds",
    rate=1.0,
    rate_from="the benchmarked step rates (hebbx/tasks/marl_task.py STEP_SECONDS, AMD EPYC)",
)


# ----------------------------------------------------------------------------- task


@register("marl", schema=SCHEMA)
def marl_task(config: dict, seed: np.random.SeedSequence, ctx: JobContext) -> dict[str, pa.Table]:
    """Run one marl job (see the module docstring for config, tables and checkpoints)."""
    from hebbx.marl.envs import env_metadata

    cfg = validate_config(config)
    meta = env_metadata(cfg["env"], **cfg["env_overrides"])
    if cfg["method"] in NULL_METHODS:
        rows, extra = run_null(cfg, seed, EVAL_SEED_KEY)
        tables = {}
    elif cfg["method"] in EVOLVED:
        rows, extra, tables = _run_evolved(cfg, seed, ctx)
    else:
        rows, extra, tables = _run_rl(cfg, seed, ctx)
    info = {"env": meta, "optimizer": extra["optimizer"], "method": cfg["method"]}
    schema_meta = {"hebbx.marl": json.dumps(info, sort_keys=True)}
    last = rows[-1]
    final = {
        **last,
        "budget_steps": cfg.get("budget_steps", 0),  # a null trains nothing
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
    from hebbx.marl.evolved import PopulationEvaluator

    ev, method = cfg["evolved"], cfg["method"]
    probe = make_env(cfg["env"], **cfg["env_overrides"])
    try:
        spec = env_spec(probe)
    finally:
        probe.close()
    variant = {**VARIANT_DEFAULTS, **{k: ev[k] for k in VARIANT_DEFAULTS if k in ev}}
    controller, acting, eval_acting = _evolved_controller(method, ev, variant, spec)
    bound = variant["genome_bound"]
    bounds = controller.bounds if bound is None else (-bound, bound)
    separable = variant["covariance"] == "diagonal"
    budget, per_gen_min = cfg["budget_steps"], ev["population"] * ev["episodes"]
    # imported here: cma imports scipy.stats and matplotlib, which planning never needs
    from hebbx.core.cmaes import CMAConfig, run_cmaes

    cma = CMAConfig(
        population=ev["population"],
        generations=max(1, math.ceil(budget / per_gen_min)),
        sigma0=ev["sigma0"],
        x0_low=ev["x0_low"],
        x0_high=ev["x0_high"],
        separable=separable,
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
        cfg["env"],
        controller,
        ev["eval_workers"],
        cfg["episode_steps"],
        cfg["env_overrides"],
        acting,
    ) as evaluator:

        def evaluate_genome(genome: list[float]) -> float:
            rows = np.repeat(np.asarray(genome)[None, :], len(eval_seeds), axis=0)
            returns, _ = evaluator.episodes(rows, eval_seeds, eval_acting)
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
            bounds,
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
    generations = [_generation_row(r) for r in records]
    last = records[-1]
    extra = {
        "optimizer": "sep-CMA-ES (pycma CMA_diagonal)" if separable else "CMA-ES (pycma)",
        "best_fitness": last.best_so_far,
        "genome": list(last.best_genome),
        "n_params": controller.genome_size,
    }
    return rows, extra, {"generations": generations}


def _evolved_controller(method: str, ev: dict, variant: dict, spec):
    """(controller, how the genome acts in training, how it acts in evaluation) of an
    evolved method's [evolved] table and its variants."""
    from hebbx.marl.evolved import Acting, controller_for

    options = {k: ev[k] for k in HEBBIAN_ONLY if k in ev}
    options["weight_init"] = variant["weight_init"]
    if variant["output_activation"] != "tanh":
        options["activations"] = ("tanh",) * len(ev["hidden"]) + (variant["output_activation"],)
    controller = controller_for(method, spec, tuple(ev["hidden"]), **options)
    redrawn = variant["acting_weights"]
    acting = Acting(redraw_weights=redrawn == "redrawn", action_map=variant["action_map"])
    # what the evaluation episodes play: a fresh network where the variant says so
    return controller, acting, dataclasses.replace(acting, redraw_weights=redrawn != "genome")


def _generation_row(r: Generation) -> dict:
    return {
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
    from hebbx.marl.networks import parameter_count

    return parameter_count(cfg, n_agents, obs_dim, act_dim)
