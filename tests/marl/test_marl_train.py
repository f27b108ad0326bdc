"""Training: MADDPG/MATD3 learn a cooperative toy task; resume equals an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hebbx.marl.config import MARLConfig  # noqa: E402
from hebbx.marl.envs import run_episode  # noqa: E402
from hebbx.marl.train import RECORD_COLUMNS, make_learner, train  # noqa: E402
from tests.marl.toy import CooperativeTarget  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
TOY_LENGTH = 10
# The zero policy's expected return on the toy task: -length * E[g^2], g ~ U[-1.5, 1.5].
ZERO_POLICY_RETURN = -TOY_LENGTH * 1.5**2 / 3


PLAIN = dict(layer_norm=False, init="torch", output_scale=1.0, critic_actions="input")


def toy_cfg(algorithm: str, **kw) -> MARLConfig:
    base = dict(
        algorithm=algorithm,
        actor_hidden=(32, 32),
        critic_hidden=(64, 64),
        batch_size=64,
        learn_step=1,
        buffer_size=5000,
        noise="gaussian",
        expl_noise=0.3,
        lr_actor=1e-3,
        lr_critic=1e-3,
        # plain networks: this file tests the training loop, not AgileRL's construction
        # (whose action norm hides the summed action this toy task rewards)
        **PLAIN,
    )
    base.update(kw)
    return MARLConfig(**base)


def same_records(a: dict, b: dict) -> None:
    for col in RECORD_COLUMNS:
        if col != "wall_time":
            np.testing.assert_array_equal(a[col], b[col], err_msg=col)


def test_zero_policy_return_statement():
    """The toy task's reference value, checked by simulation (not by the trainer)."""
    env = CooperativeTarget(TOY_LENGTH)
    returns = [run_episode(env, lambda o: np.zeros((2, 1)), s)[0] for s in range(400)]
    assert np.mean(returns) == pytest.approx(ZERO_POLICY_RETURN, rel=0.05)


@pytest.mark.parametrize("algorithm", ["maddpg", "matd3"])
def test_learns_the_cooperative_toy_task(algorithm):
    rec = train(CooperativeTarget, toy_cfg(algorithm), np.random.SeedSequence(1), 1500, 1500, 20)
    assert rec["step"].tolist() == [0, 1500]
    untrained, trained = rec["episode_return"]
    # optimum 0, zero policy -7.5: the team must coordinate its summed action on the target
    assert trained > 0.2 * ZERO_POLICY_RETURN
    assert trained > untrained + 4.0
    assert rec["train_episodes"][1] == 150


def test_records_schedule_and_columns():
    rec = train(
        CooperativeTarget, toy_cfg("maddpg", learn_step=5), np.random.SeedSequence(2), 250, 100, 2
    )
    assert rec["step"].tolist() == [0, 100, 200, 250]
    assert rec["train_episodes"].tolist() == [0, 10, 10, 5]
    assert np.isnan(rec["train_return"][0]) and np.isfinite(rec["train_return"][1:]).all()
    # one update per 5 steps once a batch (64 transitions) is stored: steps 65, 70, ..., 250
    assert rec["n_updates"].tolist() == [0, 8, 28, 38]
    assert np.all(np.diff(rec["wall_time"]) >= 0)


def test_evaluation_is_the_run_episode_metric():
    """Records' episode_return = mean run_episode return of the noise-free actors."""
    cfg = toy_cfg("maddpg")
    seq = np.random.SeedSequence(3)
    rec = train(CooperativeTarget, cfg, seq, 0, 10, 3)
    learner = make_learner(cfg, 2, 2, 1, np.random.SeedSequence(seq.entropy, spawn_key=(0,)))
    eval_seeds = np.random.default_rng(np.random.SeedSequence(seq.entropy, spawn_key=(2,)))
    seeds = eval_seeds.integers(0, 2**31 - 1, size=3)
    env = CooperativeTarget()
    expected = np.mean([run_episode(env, learner.act, int(s))[0] for s in seeds])
    assert rec["episode_return"][0] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("algorithm", ["maddpg", "matd3"])
def test_split_run_equals_uninterrupted(tmp_path, algorithm):
    cfg = toy_cfg(algorithm)
    seq = np.random.SeedSequence(4)
    whole = train(CooperativeTarget, cfg, seq, 600, 100, 2)
    ckpt = tmp_path / "run.pt"
    # stop mid-episode (305): the last checkpoint is at an earlier episode boundary
    first = train(CooperativeTarget, cfg, seq, 305, 100, 2, ckpt, checkpoint_every_steps=50)
    assert ckpt.exists()
    assert first["step"].tolist() == [0, 100, 200, 300, 305]
    seen: list[int] = []
    second = train(
        CooperativeTarget,
        cfg,
        seq,
        600,
        100,
        2,
        ckpt,
        lambda s, b: seen.append(s),
        checkpoint_every_steps=50,
    )
    assert seen == [300, 400, 500, 600]  # continued from the step-300 checkpoint, not from 0
    same_records(whole, second)
    assert not list(tmp_path.glob("*.tmp"))  # atomic writes leave no temporary files


def test_resume_rejects_another_config(tmp_path):
    ckpt = tmp_path / "run.pt"
    seq = np.random.SeedSequence(5)
    train(CooperativeTarget, toy_cfg("maddpg"), seq, 20, 10, 1, ckpt)
    with pytest.raises(ValueError, match="cfg"):
        train(CooperativeTarget, toy_cfg("maddpg", tau=0.5), seq, 40, 10, 1, ckpt)
    with pytest.raises(ValueError, match="entropy"):
        train(CooperativeTarget, toy_cfg("maddpg"), np.random.SeedSequence(6), 40, 10, 1, ckpt)
    ckpt.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="run.pt"):
        train(CooperativeTarget, toy_cfg("maddpg"), seq, 40, 10, 1, ckpt)


KILLED_RUN = textwrap.dedent(
    """
    import os, signal, sys
    import numpy as np, torch
    torch.set_num_threads(1)
    from hebbx.marl.config import MARLConfig
    from tests.marl.toy import CooperativeTarget
    from hebbx.marl.train import train

    cfg = MARLConfig(**eval(sys.argv[2]))
    def die(step, budget):
        if step >= 400:
            os.kill(os.getpid(), signal.SIGKILL)
    train(CooperativeTarget, cfg, np.random.SeedSequence(7), 600, 100, 2, sys.argv[1],
          die, checkpoint_every_steps=30)
    """
)


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    cfg = toy_cfg("matd3")
    ckpt = tmp_path / "killed.pt"
    kwargs = {k: getattr(cfg, k) for k in cfg.to_dict()}
    proc = subprocess.run(
        [sys.executable, "-c", KILLED_RUN, str(ckpt), repr(kwargs)],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        timeout=120,
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    assert ckpt.exists()
    seen: list[int] = []
    resumed = train(
        CooperativeTarget,
        cfg,
        np.random.SeedSequence(7),
        600,
        100,
        2,
        ckpt,
        lambda s, b: seen.append(s),
        checkpoint_every_steps=30,
    )
    assert seen == [400, 500, 600]  # resumed from the step-390 checkpoint
    whole = train(CooperativeTarget, cfg, np.random.SeedSequence(7), 600, 100, 2)
    same_records(whole, resumed)


@pytest.mark.parametrize("name", ["multiwalker", "waterworld"])
def test_trains_on_the_sisl_envs(name):
    """End to end on the real envs with tiny nets: deterministic for a seed."""
    pytest.importorskip("pettingzoo")
    cfg = MARLConfig(
        algorithm="matd3", actor_hidden=(8,), critic_hidden=(8,), batch_size=8, learn_step=4
    )
    runs = [
        train(name, cfg, np.random.SeedSequence(8), 24, 12, 1, eval_max_steps=10) for _ in range(2)
    ]
    assert runs[0]["step"].tolist() == [0, 12, 24]
    assert runs[0]["n_updates"][-1] == 5  # updates at steps 8, 12, ..., 24 (8 stored by step 8)
    same_records(*runs)
