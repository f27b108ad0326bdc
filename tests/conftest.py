import sys
from pathlib import Path

# tests/sim/reference.py and friends are imported as plain modules
sys.path.insert(0, str(Path(__file__).parent / "sim"))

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
