"""Evolved controllers (Hebbian, Baseline) on the PettingZoo envs, and their parallel evaluation.

One network per agent, bias-free tanh, ``obs -> 16 -> act`` (multiwalker 31-16-4, 560 weights;
waterworld 242-16-2, 3904): the registry's generic ``hebbian`` / ``baseline`` kinds with the
env's sizes, no new code path. All agents get one copy of the genome (rules or weights).
``EvolvedPolicy`` keeps the agents' weights as ``(P, n_agents)`` (members innermost, the
layout of ``batch_forward_update``) and steps the compiled forward + ABCD update once per env
step for all agents together.

Episode seeding (``episode_start``): one SeedSequence per episode gives one Generator, which
first draws the env's reset seed and then the initial weights (``Controller.init_robots``;
Hebbian: every agent its own U[-1, 1] weights, redrawn every episode). An episode is thus a
pure function of (genome, episode SeedSequence).

How a genome acts (``Acting``, issue 32's test of why the paper's Baseline never learned): by
default as the paper says; ``redraw_weights`` gives a Baseline's agents fresh random weights
(the controller's ``weight_init``) at every episode, so that the genome never acts, and
``action_map = "2a-1"`` sends the network's output ``a`` as ``2a - 1`` (then clipped to the
action space, as every action is). The controller's own ``activations`` (a sigmoid output,
say) hold as everywhere.

Fitness = ``run_episode``'s return (per-agent summed rewards, mean over agents), averaged over
``episodes`` episodes per genome; the steps it reports are the env steps spent, which is what
the MARL budget counts.

Parallelism (``PopulationEvaluator``): ``workers`` processes (spawned, one env instance each)
play the episodes; each episode depends on its own seed only, so results are identical for
any number of workers. ``workers=1`` plays in the calling process. Inside a runner job keep 1
(the runner already runs jobs in parallel on all cores); raise it for a single long run.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hebbx.control.network import forward_update, scratch
from hebbx.control.registry import Controller, make_controller
from hebbx.core.seeding import child
from hebbx.marl.envs import EnvSpec, draw_reset_seed, env_spec, make_env, run_episode

EVOLVED_KINDS = ("hebbian", "baseline")
DEFAULT_HIDDEN = (16,)  # paper: the Hebbian/Baseline nets are obs -> 16 -> act


def controller_for(
    kind: str, spec: EnvSpec, hidden: Sequence[int] = DEFAULT_HIDDEN, **options: Any
) -> Controller:
    """The registry's ``kind`` ("hebbian" or "baseline") sized ``obs -> hidden... -> act``."""
    if kind not in EVOLVED_KINDS:
        raise ValueError(f"evolved controller: kind must be one of {EVOLVED_KINDS}, got {kind!r}")
    return make_controller(kind, sizes=(spec.obs_dim, *hidden, spec.act_dim), **options)


ACTION_MAPS = ("identity", "2a-1")


@dataclass(frozen=True)
class Acting:
    """How a genome reaches the agents (defaults: as the paper says)."""

    redraw_weights: bool = False  # static kinds: fresh random weights every episode instead
    action_map: str = "identity"  # or "2a-1": output a sent as 2a - 1

    def __post_init__(self) -> None:
        if self.action_map not in ACTION_MAPS:
            raise ValueError(f"action_map: unknown {self.action_map!r} (known {ACTION_MAPS})")


class EvolvedPolicy:
    """A ``PolicyFn`` for ``run_episode``: one network per agent, one genome for all.

    Call ``reset(rng)`` before every episode: it draws the agents' starting weights.
    ``weights`` is ``(P, n_agents)``, updated in place every step when the kind is plastic.
    """

    def __init__(
        self, controller: Controller, genome: np.ndarray, n_agents: int, acting: Acting = Acting()
    ) -> None:
        if controller.recurrent or controller.groups != 1:
            raise ValueError(f"EvolvedPolicy: kind {controller.kind!r} is not supported")
        genome = np.asarray(genome, dtype=np.float64)
        if genome.shape != (controller.genome_size,):
            raise ValueError(
                f"EvolvedPolicy: genome has shape {genome.shape}, "
                f"{controller.kind} needs ({controller.genome_size},)"
            )
        self.controller, self.genome, self.n_agents = controller, genome, n_agents
        self.acting = acting
        self.sizes = np.asarray(controller.sizes, dtype=np.int64)
        self.weights = np.zeros((controller.n_weights, n_agents))
        self.rules = np.zeros(0)
        # batch_forward_update's arguments and buffers, made once: the kernel writes every
        # buffer entry before it reads it, so reusing them changes no result
        self._acts = np.array(controller.activation_codes, dtype=np.int64)
        self._act, self._acc = scratch(self.sizes, n_agents)
        self._out = np.empty((int(self.sizes[-1]), n_agents))
        self._plastic, self._mu = bool(controller.plastic), float(controller.mu)

    def reset(self, rng: np.random.Generator) -> None:
        weights, rules, _, _ = self.controller.init_robots(self.genome, self.n_agents, rng)
        if self.acting.redraw_weights and not self._plastic:
            weights = self.controller.draw_weights(rng, weights.shape)
        self.weights = np.ascontiguousarray(weights.T)
        self.rules = np.ascontiguousarray(rules, dtype=np.float64)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """``batch_forward_update(obs, weights, rules, ...)``, without its per-call setup."""
        xt = np.ascontiguousarray(np.asarray(obs, dtype=np.float64).T)
        forward_update(
            xt, self.weights, self.rules, self.sizes, self._acts, self._plastic, self._mu,
            self._act, self._acc, self._out,
        )  # fmt: skip
        if self.acting.action_map == "2a-1":
            return 2.0 * self._out.T - 1.0
        return self._out.T.copy()


def episode_start(seed: np.random.SeedSequence) -> tuple[int, np.random.Generator]:
    """(reset seed, Generator for the initial weights) of the episode with this seed."""
    rng = np.random.default_rng(seed)
    return draw_reset_seed(rng), rng


def play_episode(
    env: Any,
    controller: Controller,
    genome: np.ndarray,
    seed: np.random.SeedSequence,
    max_steps: int | None = None,
    acting: Acting = Acting(),
) -> tuple[float, int]:
    """One episode of ``genome`` on ``env``: (``run_episode`` return, env steps)."""
    policy = EvolvedPolicy(controller, genome, env_spec(env).n_agents, acting)
    reset_seed, rng = episode_start(seed)
    policy.reset(rng)
    return run_episode(env, policy, reset_seed, max_steps)


@dataclass(frozen=True)
class EpisodeJob:
    """What a worker needs to play a batch of episodes (picklable)."""

    controller: Controller
    max_steps: int | None
    genomes: np.ndarray  # (n, G)
    seeds: tuple[np.random.SeedSequence, ...]  # one per genome row
    acting: Acting = Acting()


_worker_env: dict[str, Any] = {}  # the env instance of a worker process (set by _init_worker)


def _init_worker(env_name: str, overrides: dict[str, Any]) -> None:
    _worker_env["env"] = make_env(env_name, **overrides)


def _play(job: EpisodeJob, env: Any | None = None) -> tuple[np.ndarray, np.ndarray]:
    env = env if env is not None else _worker_env["env"]
    out = [
        play_episode(env, job.controller, g, s, job.max_steps, job.acting)
        for g, s in zip(job.genomes, job.seeds, strict=True)
    ]
    returns = np.array([r for r, _ in out], dtype=np.float64)
    steps = np.array([n for _, n in out], dtype=np.int64)
    return returns, steps


@dataclass
class PopulationEvaluator:
    """Plays episodes of many genomes, in ``workers`` processes (1: in this process).

    Use as a context manager (or call ``close``): it owns the env instances and the pool.
    """

    env_name: str
    controller: Controller
    workers: int = 1
    max_steps: int | None = None
    env_overrides: dict[str, Any] = field(default_factory=dict)
    acting: Acting = Acting()
    _env: Any = field(default=None, init=False, repr=False)
    _pool: ProcessPoolExecutor | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"eval_workers: must be >= 1, got {self.workers}")
        if self.workers == 1:
            self._env = make_env(self.env_name, **self.env_overrides)
        else:
            # spawn: no forked torch/numba threads; each worker builds its own env once
            self._pool = ProcessPoolExecutor(
                self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker,
                initargs=(self.env_name, dict(self.env_overrides)),
            )

    def episodes(
        self,
        genomes: np.ndarray,
        seeds: Sequence[np.random.SeedSequence],
        acting: Acting | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Episode ``i`` plays ``genomes[i]`` from ``seeds[i]``: (returns, steps), each (n,).
        ``acting``: this call's (default: the evaluator's)."""
        genomes = np.atleast_2d(np.asarray(genomes, dtype=np.float64))
        acting = self.acting if acting is None else acting
        if len(seeds) != len(genomes):
            raise ValueError(f"episodes: {len(genomes)} genomes but {len(seeds)} seeds")
        if self._pool is None:
            job = EpisodeJob(self.controller, self.max_steps, genomes, tuple(seeds), acting)
            return _play(job, self._env)
        # contiguous chunks, about two per worker; order of results = order of episodes
        n_chunks = min(len(genomes), 2 * self.workers)
        bounds = np.linspace(0, len(genomes), n_chunks + 1).astype(int)
        jobs = [
            EpisodeJob(self.controller, self.max_steps, genomes[a:b], tuple(seeds[a:b]), acting)
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)
            if b > a
        ]
        parts = list(self._pool.map(_play, jobs))
        return (
            np.concatenate([r for r, _ in parts]),
            np.concatenate([s for _, s in parts]),
        )

    def fitness(
        self, genomes: np.ndarray, seed: np.random.SeedSequence, episodes: int = 1
    ) -> tuple[np.ndarray, int]:
        """Mean return over ``episodes`` episodes per genome, and the env steps spent.

        Genome ``m``'s ``r``-th episode has seed ``child(seed, m, r)``.
        """
        genomes = np.atleast_2d(np.asarray(genomes, dtype=np.float64))
        n = len(genomes)
        rows = np.repeat(genomes, episodes, axis=0)
        seeds = [child(seed, m, r) for m in range(n) for r in range(episodes)]
        returns, steps = self.episodes(rows, seeds)
        return returns.reshape(n, episodes).mean(axis=1), int(steps.sum())

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        if self._env is not None:
            self._env.close()
            self._env = None

    def __enter__(self) -> PopulationEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
