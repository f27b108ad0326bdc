"""Train MADDPG or MATD3 on a PettingZoo parallel env; evaluate; checkpoint and resume.

Counting and schedule (AgileRL's, one environment): a *timestep* is one ``parallel_env`` step
with all agents. After timestep t (counted from 1) the learner updates once on a batch of
``batch_size`` sampled uniformly from the replay buffer when ``t % learn_step == 0``,
``t > learning_delay`` and the buffer holds a batch. Exploration noise is added to the actor
outputs and the sum clipped to [-1, 1]; OU noise restarts at 0 with every episode. Each
transition stores every agent's row (zeros for agents already done) and ``done`` = the env's
termination flag (1 for agents already done); truncations bootstrap. ``max_episode_steps``
(optional) also ends a training episode after that many steps, as a truncation.

Evaluation, at timestep 0, every ``eval_every_steps`` and at the end of the budget: the mean of
``run_episode`` returns (per agent summed rewards, mean over agents: the metric of the evolved
controllers) of the noise-free actors over ``eval_episodes`` episodes. The evaluation seeds are
drawn once per run and reused at every evaluation, so the curve compares policies on the same
episodes. Evaluation runs on its own env instance and consumes no training randomness.

Randomness: from the caller's SeedSequence (children by ``hebbx.core.seeding.child``), child 0
seeds the network initialisation (a forked torch RNG; the global torch RNG is never touched
and training draws nothing from torch), child 1 a numpy Generator for reset seeds,
exploration noise, batch sampling and MATD3's target smoothing, child 2 the evaluation seeds.

Checkpoints (``checkpoint_path``): at the first episode end at least
``checkpoint_every_steps`` after the previous one, written with ``torch.save`` to a temporary
file and moved into place with ``os.replace``. They hold the networks, targets, optimisers,
the replay buffer (``keep_buffer=True``), the numpy Generator state, the counters and the
records so far. A simulator's state cannot be saved, so checkpoints sit at episode
boundaries: a killed run restarts from the last one and replays the partial episode exactly.
``train`` resumes whenever the file exists, so a resumed run returns the same records as an
uninterrupted one (bit for bit on the same machine and torch thread count; wall_time differs).
With ``keep_buffer=False`` the buffer restarts empty on resume and the runs diverge.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hebbx.core.atomic import atomic_write
from hebbx.core.seeding import child
from hebbx.marl.config import MARLConfig
from hebbx.marl.envs import (
    action_dict,
    draw_reset_seed,
    env_spec,
    make_env,
    run_episode,
    stack_obs,
    stack_values,
)
from hebbx.marl.experience import ActionNoise, ReplayBuffer
from hebbx.marl.maddpg import MADDPG
from hebbx.marl.matd3 import MATD3

CHECKPOINT_FORMAT = 1
RECORD_COLUMNS = (
    "step",
    "episode_return",
    "train_return",
    "train_episodes",
    "n_updates",
    "wall_time",
)
Progress = Callable[[int, int], None]


def make_learner(
    cfg: MARLConfig,
    n_agents: int,
    obs_dim: int,
    act_dim: int,
    seed_sequence: np.random.SeedSequence,
    device: str | torch.device = "cpu",
) -> MADDPG:
    """A MADDPG or MATD3 learner, as ``cfg.algorithm`` says."""
    cls = {"maddpg": MADDPG, "matd3": MATD3}[cfg.algorithm]
    return cls(n_agents, obs_dim, act_dim, cfg, seed_sequence, device=device)


def evaluate(learner: MADDPG, env: Any, seeds: np.ndarray, max_steps: int | None = None) -> float:
    """Mean ``run_episode`` return of the noise-free actors over the given reset seeds."""
    returns = [run_episode(env, learner.act, int(s), max_steps)[0] for s in seeds]
    return float(np.mean(returns))


def train(
    env: str | Callable[[], Any],
    cfg: MARLConfig,
    seed_sequence: np.random.SeedSequence,
    budget_steps: int,
    eval_every_steps: int,
    eval_episodes: int,
    checkpoint_path: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    *,
    checkpoint_every_steps: int | None = None,
    env_overrides: dict[str, Any] | None = None,
    device: str | torch.device = "cpu",
    keep_buffer: bool = True,
    eval_max_steps: int | None = None,
    max_episode_steps: int | None = None,
) -> dict[str, np.ndarray]:
    """Train for ``budget_steps`` timesteps; return the evaluation records as numpy columns.

    ``env`` is a name for ``make_env`` (with ``env_overrides``) or a factory returning a
    parallel env (called twice: training and evaluation instances). Columns: ``step``,
    ``episode_return`` (evaluation), ``train_return`` (mean return of the training episodes
    finished since the previous record, NaN if none), ``train_episodes``, ``n_updates``,
    ``wall_time`` (seconds since the run began, summed over resumed sessions).
    ``progress(step, budget_steps)`` is called after every evaluation.
    ``max_episode_steps`` caps training episodes (the cap is a truncation: no ``done``);
    ``eval_max_steps`` caps evaluation episodes.
    """
    if max_episode_steps is not None and max_episode_steps < 1:
        raise ValueError(f"train: max_episode_steps must be >= 1, got {max_episode_steps}")
    if budget_steps < 0 or eval_every_steps < 1 or eval_episodes < 1:
        raise ValueError(
            "train: need budget_steps >= 0, eval_every_steps >= 1 and eval_episodes >= 1"
        )
    factory = _env_factory(env, env_overrides or {})
    train_env, eval_env = factory(), factory()
    try:
        spec = env_spec(train_env)
        if (spec.act_low, spec.act_high) != (-1.0, 1.0):
            raise ValueError(
                f"train: actions must lie in [-1, 1], got [{spec.act_low}, {spec.act_high}]"
            )
        run = _Run(cfg, spec, seed_sequence, device, keep_buffer, max_episode_steps)
        ckpt = Path(checkpoint_path) if checkpoint_path is not None else None
        every = checkpoint_every_steps if checkpoint_every_steps is not None else eval_every_steps
        if ckpt is not None and ckpt.exists():
            run.load(ckpt)
        eval_seeds = np.random.default_rng(child(seed_sequence, 2)).integers(
            0, 2**31 - 1, size=eval_episodes
        )
        run.loop(
            train_env,
            eval_env,
            eval_seeds,
            budget_steps,
            eval_every_steps,
            eval_max_steps,
            ckpt,
            every,
            progress,
        )
        return run.columns()
    finally:
        train_env.close()
        eval_env.close()


class _Run:
    """The mutable state of one training run, and the loop that advances it."""

    def __init__(
        self,
        cfg: MARLConfig,
        spec: Any,
        seed_sequence: np.random.SeedSequence,
        device: str | torch.device,
        keep_buffer: bool,
        max_episode_steps: int | None = None,
    ) -> None:
        self.cfg, self.spec, self.keep_buffer = cfg, spec, keep_buffer
        self.max_episode_steps = max_episode_steps
        self.learner = make_learner(
            cfg, spec.n_agents, spec.obs_dim, spec.act_dim, child(seed_sequence, 0), device
        )
        self.buffer = ReplayBuffer(cfg.buffer_size, spec.n_agents, spec.obs_dim, spec.act_dim)
        self.rng = np.random.default_rng(child(seed_sequence, 1))
        self.noise = ActionNoise(cfg, spec.n_agents, spec.act_dim)
        self.fingerprint = {
            "cfg": cfg.to_dict(),
            "entropy": str(seed_sequence.entropy),
            "spawn_key": list(seed_sequence.spawn_key),
            "agents": list(spec.agents),
            "obs_dim": spec.obs_dim,
            "act_dim": spec.act_dim,
            "max_episode_steps": max_episode_steps,
        }
        self.step = 0
        self.episodes = 0
        self.last_eval_step = -1
        self.last_ckpt_step = 0
        self.records: list[dict[str, float]] = []
        self.pending_returns: list[float] = []
        self.wall_time = 0.0

    # ----- the loop -------------------------------------------------------------------------
    def loop(
        self,
        env: Any,
        eval_env: Any,
        eval_seeds: np.ndarray,
        budget: int,
        eval_every: int,
        eval_max_steps: int | None,
        ckpt: Path | None,
        ckpt_every: int,
        progress: Progress | None,
    ) -> None:
        cfg, spec, agents = self.cfg, self.spec, self.spec.agents
        started, wall_before = time.perf_counter(), self.wall_time
        obs: dict[str, Any] | None = None  # None: an episode must start
        episode_return = np.zeros(spec.n_agents)
        episode_steps = 0
        cap = self.max_episode_steps
        while True:
            if (self.step % eval_every == 0 or self.step >= budget) and (
                self.step != self.last_eval_step
            ):
                value = evaluate(self.learner, eval_env, eval_seeds, eval_max_steps)
                self.wall_time = wall_before + time.perf_counter() - started
                self._record(value)
                if progress is not None:
                    progress(self.step, budget)
            if self.step >= budget:
                break
            if obs is None:
                obs, _ = env.reset(seed=draw_reset_seed(self.rng))
                self.noise.reset()
                episode_return = np.zeros(spec.n_agents)
                episode_steps = 0
                stacked_next = stack_obs(obs, agents, spec.obs_dim)
            live = list(env.agents)
            alive = np.array([a in live for a in agents])
            # the previous step's stacked next observations (the buffer holds its own copy);
            # an agent that finished on it gives no input now (stack_obs's `live`)
            stacked = stacked_next
            stacked[~alive] = 0.0
            actions = self.learner.act(stacked, self.noise.sample(self.rng))
            actions[~alive] = 0.0
            next_obs, rewards, terms, _, _ = env.step(action_dict(actions, agents, live, spec))
            reward = stack_values(rewards, agents)
            done = np.where(alive, stack_values(terms, agents, missing=1.0), 1.0)
            stacked_next = stack_obs(next_obs, agents, spec.obs_dim)
            self.buffer.add(
                obs=stacked, actions=actions, rewards=reward, next_obs=stacked_next, dones=done
            )
            episode_return += reward
            self.step += 1
            episode_steps += 1
            if (
                self.step % cfg.learn_step == 0
                and self.step > cfg.learning_delay
                and len(self.buffer) >= cfg.batch_size
            ):
                self.learner.update(self.buffer.sample(cfg.batch_size, self.rng), self.rng)
            obs = next_obs
            if not env.agents or (cap is not None and episode_steps >= cap):
                obs = None
                self.pending_returns.append(float(episode_return.mean()))
                self.episodes += 1
                if ckpt is not None and self.step - self.last_ckpt_step >= ckpt_every:
                    self.wall_time = wall_before + time.perf_counter() - started
                    self.save(ckpt)
        if ckpt is not None and obs is None and self.step > self.last_ckpt_step:
            self.save(ckpt)  # the budget ended on an episode boundary: resumable further

    def _record(self, value: float) -> None:
        pending = self.pending_returns
        self.records.append(
            {
                "step": self.step,
                "episode_return": value,
                "train_return": float(np.mean(pending)) if pending else math.nan,
                "train_episodes": len(pending),
                "n_updates": self.learner.n_updates,
                "wall_time": self.wall_time,
            }
        )
        self.pending_returns = []
        self.last_eval_step = self.step

    def columns(self) -> dict[str, np.ndarray]:
        ints = {"step", "train_episodes", "n_updates"}
        return {
            c: np.array([r[c] for r in self.records], dtype=np.int64 if c in ints else np.float64)
            for c in RECORD_COLUMNS
        }

    # ----- persistence ------------------------------------------------------------------------
    def save(self, path: Path) -> None:
        self.last_ckpt_step = self.step
        state = {
            "format": CHECKPOINT_FORMAT,
            "fingerprint": self.fingerprint,
            "learner": self.learner.state_dict(),
            "buffer": self.buffer.state_dict() if self.keep_buffer else None,
            "rng": self.rng.bit_generator.state,
            "counters": {
                "step": self.step,
                "episodes": self.episodes,
                "last_eval_step": self.last_eval_step,
                "last_ckpt_step": self.last_ckpt_step,
            },
            "records": self.records,
            "pending_returns": self.pending_returns,
            "wall_time": self.wall_time,
        }
        atomic_write(path, lambda fh: torch.save(state, fh))

    def load(self, path: Path) -> None:
        try:
            state = torch.load(path, map_location=self.learner.device, weights_only=True)
        except Exception as exc:  # a torn or foreign file: say which
            raise ValueError(f"{path}: not a readable hebbx MARL checkpoint ({exc})") from exc
        if state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: checkpoint format {state.get('format')!r}, expected 1")
        for key, value in self.fingerprint.items():
            if state["fingerprint"].get(key) != value:
                raise ValueError(f"{path}: checkpoint was made with another {key!r}")
        self.learner.load_state_dict(state["learner"])
        if state["buffer"] is not None:
            self.buffer.load_state_dict(state["buffer"])
        self.rng.bit_generator.state = state["rng"]
        c = state["counters"]
        self.step, self.episodes = int(c["step"]), int(c["episodes"])
        self.last_eval_step, self.last_ckpt_step = (
            int(c["last_eval_step"]),
            int(c["last_ckpt_step"]),
        )
        self.records = list(state["records"])
        self.pending_returns = list(state["pending_returns"])
        self.wall_time = float(state["wall_time"])


def _env_factory(env: str | Callable[[], Any], overrides: dict[str, Any]) -> Callable[[], Any]:
    if isinstance(env, str):
        return lambda: make_env(env, **overrides)
    if overrides:
        raise ValueError("train: env_overrides apply only to an env given by name")
    return env
