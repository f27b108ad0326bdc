"""What a Recurrent robot reads as its previous outputs (issue 33's probe of the paper's
Recurrent collapse): each feedback mode against the network written out by hand."""

import numpy as np
import pytest

from hebbx.control.registry import make_controller
from hebbx.sim.config import preset
from hebbx.tasks.swarm import record_trial

N = 7


def outputs(genome: np.ndarray, sizes, x: np.ndarray) -> np.ndarray:
    """The bias-free tanh network, W[post, pre] row-major, on inputs x (robots, n_in)."""
    off = 0
    for pre, post in zip(sizes[:-1], sizes[1:], strict=True):
        w = genome[off : off + pre * post].reshape(post, pre)
        off += pre * post
        x = np.tanh(x @ w.T)
    return x


def fed_back(feedback: str, **options):
    ctrl = make_controller("recurrent", feedback=feedback, **options)
    genome = np.random.default_rng(3).uniform(-1, 1, ctrl.genome_size)
    _, rec = record_trial(ctrl, genome, preset("circular", trial_s=2.0), 4, N, inputs=True)
    x = rec["inputs"][0]  # (steps, robots, 11)
    before = np.stack([outputs(genome, ctrl.sizes, x[t]) for t in range(len(x) - 1)])
    return x[1:, :, 9:], before  # what step t read, and what step t - 1 put out


def test_own_feedback_is_the_robot_s_previous_outputs():
    read, out = fed_back("own")
    np.testing.assert_allclose(read, out, rtol=0, atol=1e-12)
    assert np.abs(read).max() > 0.1


@pytest.mark.parametrize(
    ("mode", "source"),
    [
        ("none", lambda out: np.zeros_like(out)),
        ("shared", lambda out: np.broadcast_to(out[:, :1], out.shape)),
        ("swapped", lambda out: out[:, :, ::-1]),
        ("tiled", lambda out: out[:, np.arange(N) % 3]),
    ],
)
def test_the_fault_modes_read_what_they_say(mode, source):
    read, out = fed_back(mode, feedback_tile=3)
    np.testing.assert_allclose(read, source(out), rtol=0, atol=1e-12)


def test_feedback_is_for_recurrent_controllers_only():
    with pytest.raises(ValueError, match="feedback"):
        make_controller("baseline", feedback="none")
    with pytest.raises(ValueError, match="feedback"):
        make_controller("recurrent", feedback="bogus")
