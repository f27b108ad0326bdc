"""The evolved Baseline's candidate failures on multiwalker (issue 32, item 4), from the store:

    .venv/bin/python benchmarks/baseline_variants.py [--results results/published] [--profile paper]

Reads experiments/baseline-variants.toml's stored runs and prints one Markdown table, per
agent (the mean over the 3 walkers of their summed rewards, the metric of every MARL table):
for each variant the runs stored, the evaluation return of the first curve point (the best
genome after the first 20k steps) and of the last (the budget), each as the mean and
standard deviation over runs, the mean rise from first to last with its 95% interval
(Student t over runs), and the best training fitness reached; beside the paper's Baseline
(-275.6 +- 32.6 summed over 3 agents: -91.9 +- 10.9 per agent, "rarely improves") and Hebbian
(-38.9 +- 55.3: -13.0 +- 18.4).
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import numpy as np

from hebbx.stats import describe
from hebbx.store import Store

ROOT = Path(__file__).resolve().parents[1]


def paper_multiwalker() -> dict[str, tuple[float, float]]:
    """The paper's multiwalker finals per agent (mean, STD over 30 runs)."""
    marl = tomllib.loads((ROOT / "hebbx" / "paper_values.toml").read_text())["marl"]
    column = marl["conditions"].index("multiwalker")
    n = marl["divide_by"]["multiwalker"]
    return {m: (v[column][0] / n, v[column][1] / n) for m, v in marl["values"].items()}


def _mean_sd(values: np.ndarray) -> str:
    if values.size == 0:
        return "-"
    sd = f" ± {values.std(ddof=1):.1f}" if values.size > 1 else ""
    return f"{values.mean():.1f}{sd}"


def _rise(values: np.ndarray) -> str:
    if values.size < 2:
        return f"{values.mean():+.1f}" if values.size else "-"
    cell = describe(values)
    return f"{cell.mean:+.1f} [{cell.ci_low:+.1f}, {cell.ci_high:+.1f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default=str(ROOT / "results" / "published"))
    ap.add_argument("--profile", default="paper")
    args = ap.parse_args()
    spec = tomllib.loads((ROOT / "experiments" / "baseline-variants.toml").read_text())
    variants = [v["label"] for v in spec["matrix"]["variant"]]
    curve = Store(args.results).read_table("baseline-variants", args.profile, "curve").to_pylist()
    paper = paper_multiwalker()
    print("| variant | runs | first point | at the budget | rise, 95% CI | best training fitness |")
    print("|---|---|---|---|---|---|")
    for variant in variants:
        rows = [r for r in curve if r["variant"] == variant]
        runs = sorted({r["run"] for r in rows})
        first, last, best = [], [], []
        for run in runs:
            points = sorted((r for r in rows if r["run"] == run), key=lambda r: r["eval_at"])
            first.append(points[0]["episode_return"])
            last.append(points[-1]["episode_return"])
            best.append(max(r["train_best"] for r in points))
        first, last, best = np.array(first), np.array(last), np.array(best)
        print(
            f"| {variant} | {len(runs)} | {_mean_sd(first)} | {_mean_sd(last)} | "
            f"{_rise(last - first)} | {_mean_sd(best)} |"
        )
    for method in ("baseline", "hebbian"):
        mean, sd = paper[method]
        print(f"| paper's {method} (final, 30 runs) | 30 | | {mean:.1f} ± {sd:.1f} | | |")


if __name__ == "__main__":
    main()
