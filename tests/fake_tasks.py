"""Small tasks for the runner tests, registered on import (spec: plugins = ["tests.fake_tasks"]).

``fake``: `steps` slow steps, each drawing `rows` numbers from the job's seed; checkpoints
after every step (the random generator's state included) and resumes from the checkpoint,
so an interrupted job ends with the numbers of an uninterrupted one. It appends to the file
named by $HEBBX_FAKE_LOG one line when it starts or resumes and one when it finishes, which
is how the tests see how often a job really ran. It raises when the file named by its
`fail_if_exists` setting exists (``{tag}`` in the name is replaced by the job's tag). When
the file named by `die_if_exists` exists, the worker process itself ends after the first
step, the way `die` says: "sigkill" (what the OOM killer sends), "exit" (os._exit(3)),
"segv" (a real segmentation fault) or "hang" (sleeps for ever). With `rendezvous` (a folder)
and `peers` (a count), a job first leaves its tag there and waits until `peers` jobs have
(raising after a minute): jobs that only finish when that many run at once.

``normal``: `n` samples of N(means[method] + shift[condition] (+ blind[method] when sight is
"blind"), 1) as a "trials" table.
"""

from __future__ import annotations

import faulthandler
import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

from hebbx.tasks import JobContext, register


def _log(line: str) -> None:
    path = os.environ.get("HEBBX_FAKE_LOG")
    if path:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(line + "\n")


@register("fake")
def fake(config: dict, seed: np.random.SeedSequence, ctx: JobContext) -> dict[str, pa.Table]:
    tag = config.get("tag", "job")
    rng = np.random.default_rng(seed)
    state_file = ctx.checkpoint_dir / "state.json" if ctx.checkpoint_dir else None
    step, values = 0, []
    if state_file is not None and state_file.exists():
        saved = json.loads(state_file.read_text())
        step, values = saved["step"], saved["values"]
        rng.bit_generator.state = saved["rng"]
    _log(f"start {tag} {step}")
    if config.get("rendezvous"):
        _meet(Path(config["rendezvous"]), tag, config["peers"])
    while step < config.get("steps", 3):
        time.sleep(config.get("sleep", 0.0))
        values.extend(rng.random(config.get("rows", 2)).tolist())
        step += 1
        if state_file is not None:
            tmp = state_file.with_suffix(".tmp")
            tmp.write_text(
                json.dumps({"step": step, "values": values, "rng": rng.bit_generator.state})
            )
            os.replace(tmp, state_file)
        ctx.report({"step": step, "steps": config.get("steps", 3)})
        die = config.get("die_if_exists")
        if die and Path(die.format(tag=tag)).exists():
            _die(config.get("die", "sigkill"))
    fail = config.get("fail_if_exists")
    if fail and Path(fail.format(tag=tag)).exists():
        raise RuntimeError(f"fake failure in {tag}")
    _log(f"done {tag}")
    rows = config.get("rows", 2)
    return {
        "samples": pa.table(
            {
                "step": pa.array([i // rows for i in range(len(values))], pa.int64()),
                "value": pa.array(values, pa.float64()),
                "genome": pa.array([[v, -v] for v in values], pa.list_(pa.float64())),
            }
        )
    }


def _meet(folder: Path, tag: str, peers: int, wait_s: float = 60.0) -> None:
    (folder / tag).touch()
    deadline = time.monotonic() + wait_s
    while len(list(folder.iterdir())) < peers:
        if time.monotonic() > deadline:
            raise RuntimeError(f"rendezvous: {tag} waited {wait_s:.0f} s for {peers} jobs")
        time.sleep(0.05)


def _die(how: str) -> None:
    _log(f"die {how} {os.getpid()}")  # the pid: tests check that a hung worker ends
    if how == "sigkill":
        os.kill(os.getpid(), signal.SIGKILL)
    elif how == "exit":
        os._exit(3)
    elif how == "segv":
        import ctypes

        faulthandler.disable()  # no traceback dump: just the crash
        ctypes.string_at(0)  # reads address 0: SIGSEGV
    elif how == "hang":
        while True:
            time.sleep(3600)


@register("normal")
def normal(config: dict, seed: np.random.SeedSequence, ctx: JobContext) -> dict[str, pa.Table]:
    rng = np.random.default_rng(seed)
    mu = config["means"][config["method"]] + config.get("shift", {}).get(config["condition"], 0)
    if config.get("sight") == "blind":  # a per-method effect of blinding (study tests)
        mu += config.get("blind", {}).get(config["method"], 0.0)
    n = config["n"]
    return {
        "trials": pa.table(
            {"rep": pa.array(range(n), pa.int64()), "fitness": rng.normal(mu, 1.0, size=n)}
        )
    }
