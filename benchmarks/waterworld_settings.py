"""What controllers that do not work score in each candidate waterworld setting, beside the
paper's four numbers (issue 32, item 1):

    .venv/bin/python benchmarks/waterworld_settings.py [--episodes 10] [--draws 30]

For each candidate setting (hebbx.marl.envs.WATERWORLD_SETTINGS; the ``ww-setting-*``
profiles of experiments/marl.toml train the four methods in each): a policy that does nothing (zero
thrust), uniform random actions in the action space, and random static networks of the
Baseline's shape (242-16-2 tanh, bias-free, genome U[-1, 1]: one draw per episode), each
played through hebbx's own episode loop (``run_episode``: the per-agent mean of summed
rewards, the metric every MARL table uses) on fixed seeds. Prints one Markdown table, per
agent and summed over the 5 agents (the paper's numbers are sums), with each level's mean,
standard deviation and 95% interval of the mean (Student t).

``--trained RESULTS`` prints instead the short trainings stored in RESULTS (the ``ww-setting-*``
profiles of experiments/marl.toml: each method's final evaluation return per run), in the
same units.
"""

from __future__ import annotations

import argparse
import platform
import time
import tomllib
from pathlib import Path

import numpy as np
from scipy import stats

from hebbx.marl.envs import WATERWORLD_SETTINGS, env_spec, make_env, run_episode
from hebbx.marl.evolved import controller_for, play_episode

PAPER_VALUES = Path(__file__).resolve().parents[1] / "hebbx" / "paper_values.toml"


def paper_waterworld() -> dict[str, tuple[float, float]]:
    """The paper's waterworld finals (sums over agents; mean, STD over 30 runs)."""
    marl = tomllib.loads(PAPER_VALUES.read_text())["marl"]
    column = marl["conditions"].index("waterworld")
    return {method: tuple(cells[column]) for method, cells in marl["values"].items()}


def levels(overrides: dict, episodes: int, draws: int, seed: int) -> dict[str, np.ndarray]:
    env = make_env("waterworld", **overrides)
    spec = env_spec(env)
    root = np.random.SeedSequence(seed)
    seeds = [int(s.generate_state(1)[0] % (2**31 - 1)) for s in root.spawn(episodes)]
    out: dict[str, list[float]] = {"nothing": [], "random actions": [], "random static": []}
    shape = (spec.n_agents, spec.act_dim)
    zeros = np.zeros(shape)
    for s in seeds:
        out["nothing"].append(run_episode(env, lambda o: zeros, s)[0])
        action_rng = np.random.default_rng(s)
        out["random actions"].append(
            run_episode(
                env, lambda o, g=action_rng: g.uniform(spec.act_low, spec.act_high, shape), s
            )[0]
        )
    baseline = controller_for("baseline", spec)
    for draw in np.random.SeedSequence(seed + 1).spawn(draws):
        genome = np.random.default_rng(draw).uniform(-1, 1, baseline.genome_size)
        out["random static"].append(play_episode(env, baseline, genome, draw)[0])
    env.close()
    return {k: np.asarray(v) for k, v in out.items()}


def _cell(values: np.ndarray, scale: float) -> str:
    v = values * scale
    half = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))
    return f"{v.mean():+.1f} ± {v.std(ddof=1):.1f} [{v.mean() - half:+.1f}, {v.mean() + half:+.1f}]"


def trained(results: str) -> None:
    """The stored ww-setting-* runs' finals: per setting and method, per agent and summed."""
    from hebbx.store import Store

    store = Store(results)
    print("| setting | method | runs | per agent, each run | mean per agent | mean sum |")
    print("|---|---|---|---|---|---|")
    for name in WATERWORLD_SETTINGS:
        profile = f"ww-setting-{name}"
        if (store.exp_dir("marl", profile) / "plan.json").is_file():
            final = store.read_table("marl", profile, "final")
        else:
            final = None
        if final is None:
            print(f"| {name} | (not run) | 0 | | | |")
            continue
        rows = final.to_pylist()
        for method in ("hebbian", "baseline", "maddpg", "matd3"):
            values = np.array([r["episode_return"] for r in rows if r["method"] == method])
            each = ", ".join(f"{v:+.1f}" for v in values)
            mean = values.mean() if len(values) else float("nan")
            print(f"| {name} | {method} | {len(values)} | {each} | {mean:+.1f} | {5 * mean:+.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=10, help="episodes per fixed policy")
    ap.add_argument("--draws", type=int, default=30, help="random static networks")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trained", metavar="RESULTS", help="print the stored short trainings")
    args = ap.parse_args()
    if args.trained:
        trained(args.trained)
        return
    print(f"{platform.processor() or platform.machine()}; {args.episodes} episodes, ", end="")
    print(f"{args.draws} random networks; mean ± SD [95% CI of the mean]\n")
    print("| setting | level | per agent | sum over 5 agents |")
    print("|---|---|---|---|")
    for name, overrides in WATERWORLD_SETTINGS.items():
        start = time.perf_counter()
        found = levels(overrides, args.episodes, args.draws, args.seed)
        for level, values in found.items():
            print(f"| {name} | {level} | {_cell(values, 1)} | {_cell(values, 5)} |", flush=True)
        print(f"<!-- {name}: {time.perf_counter() - start:.0f} s -->", flush=True)
    for method, (mean, sd) in paper_waterworld().items():
        print(f"| paper | {method} | {mean / 5:+.2f} ± {sd / 5:.2f} | {mean:+.2f} ± {sd:.2f} |")


if __name__ == "__main__":
    main()
