import sys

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


def pytest_runtest_setup(item):
    """The MARL tests (tests/marl, tests/tasks/test_marl_task.py) run torch on one thread:
    fast on small nets, and bit-reproducible across processes. Their modules import torch
    (or skip) at collection, so it is loaded by now exactly when a test needs it."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
