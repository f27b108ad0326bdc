"""benchmarks/compare_commits.py's alternation: who goes first rotates every round, each side
keeps its best time, and the printed median is that of the rounds' old / new ratios."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "compare_commits.py"
_spec = importlib.util.spec_from_file_location("compare_commits", SCRIPT)
compare_commits = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compare_commits)


class ScriptedSide:
    """Answers each request with the next of its scripted times; logs who was asked."""

    def __init__(self, label: str, times: list[float], log: list[str]):
        self.label, self.times, self.log = label, list(times), log

    def ask(self, workload: str, threads: int, steps: int) -> dict:
        self.log.append(self.label)
        t = self.times.pop(0)
        return {"s_per_step": t, "cpu_s_per_step": 2 * t, "fitness": [1.0]}


def test_the_order_rotates_and_the_figures_are_the_rounds_best_and_median():
    rng = np.random.default_rng(5)
    repeats = 7
    times = {k: rng.uniform(1.0, 2.0, repeats) for k in ("old", "new", "control")}
    log: list[str] = []
    sides = {k: ScriptedSide(k, list(v), log) for k, v in times.items()}
    (row,) = compare_commits.compare(
        sides["old"],
        sides["new"],
        ["batch"],
        [1],
        repeats,
        1.0,
        echo=lambda _line: None,
        control=sides["control"],
    )
    order = ["old", "new", "control"]
    expected = []
    for r in range(repeats):
        expected += order[r % 3 :] + order[: r % 3]
    assert log == expected
    assert row["old_ms"] == pytest.approx(times["old"].min() * 1e3)
    assert row["new_ms"] == pytest.approx(times["new"].min() * 1e3)
    assert row["ratio"] == pytest.approx(times["old"].min() / times["new"].min())
    assert row["median_ratio"] == pytest.approx(np.median(times["old"] / times["new"]))
    assert row["aa_ratio"] == pytest.approx(times["control"].min() / times["new"].min())
    assert row["cpu_ratio"] == pytest.approx(times["old"].min() / times["new"].min())
    assert row["fitness"] == "identical"
