# hebbx first: it pins numpy's, OpenBLAS's, torch's and numba's CPU kernels before they load
# (hebbx.core.kernels), as in every hebbx process; inline jobs refuse to run off the pin.
import hebbx  # noqa: F401, I001

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

# The smallest evolution experiment with a Hebbian and a Baseline method: what retest,
# report and figure tests reference as `best:evolution/...`.
TINY_EVOLUTION = """
[experiment]
name = "evolution"
kind = "evolve"
seed = 1
[settings]
population = 4
generations = 2
repeats = 1
swarm_size = 5
world = {arena = "circular", trial_s = 10.0}
[matrix]
controller = ["hebbian", "baseline"]
run = 2
"""


@pytest.fixture(scope="session")
def tiny_evolution_spec() -> str:
    return TINY_EVOLUTION


SMALL_EVOLUTION = (
    TINY_EVOLUTION
    + """
[[analysis]]
name = "evolution_best"
table = "generations"
value = "best_so_far"
per_job = "last"
method = "controller"
reference = "hebbian"
"""
)
# A retest of its best controllers, named as the paper's so that `hebbx report` reads it.
SMALL_SCALABILITY = """
[experiment]
name = "scalability"
kind = "retest"
seed = 3
[settings]
repetitions = 3
world = {arena = "circular", trial_s = 2.0}
[matrix]
controller = ["best:evolution/hebbian", "best:evolution/baseline"]
swarm_size = [2, 3]
[[analysis]]
name = "scalability"
table = "trials"
value = "fitness"
method = "controller"
condition = "swarm_size"
reference = "hebbian"
"""
HEBBX = Path(sys.executable).parent / "hebbx"
REPO = Path(__file__).resolve().parents[1]


def hebbx_cli(cwd: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """The `hebbx` command as a user runs it, in ``cwd``; COLUMNS unset (as in a pipe)."""
    env = dict(os.environ if env is None else env)
    env.pop("COLUMNS", None)
    env["PYTHONPATH"] = f"{REPO}{os.pathsep}{env.get('PYTHONPATH', '')}"
    return subprocess.run(
        [str(HEBBX), *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=300
    )


@pytest.fixture(scope="session")
def small_store_made(tmp_path_factory) -> Path:
    """A folder with evolution.toml, scalability.toml and their store results/, made by
    `hebbx run` (4 evolutions, 4 retests: seconds); use ``small_store`` for a copy."""
    place = tmp_path_factory.mktemp("small_store")
    (place / "evolution.toml").write_text(SMALL_EVOLUTION)
    (place / "scalability.toml").write_text(SMALL_SCALABILITY)
    done = hebbx_cli(place, "run", "scalability.toml", "-j", "1", "-q", "--compact-every", "0")
    assert done.returncode == 0, done.stderr
    return place


@pytest.fixture
def small_store(small_store_made, tmp_path) -> Path:
    """A copy of the small store's folder, the test's to damage."""
    copy = tmp_path / "place"
    shutil.copytree(small_store_made, copy)
    return copy


def pytest_runtest_setup(item):
    """The MARL tests (tests/marl, tests/tasks/test_marl_task.py) run torch on one thread:
    fast on small nets, and bit-reproducible across processes. Their modules import torch
    (or skip) at collection, so it is loaded by now exactly when a test needs it."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
