"""A short real MARL run: `python benchmarks/marl_short_run.py [--workers 2] [--out DIR]`.

The jobs of ``experiments/marl.toml``'s ``short`` profile (multiwalker_v9, 100k timesteps,
3 runs of each of Hebbian, Baseline, MADDPG, MATD3; seeds as the runner derives them), run
with the marl task directly in ``--workers`` processes (one job each, torch on one thread).
Writes, under ``--out`` (default results/marl_short/):

- ``jobs/<env>_<method>_<run>.<table>.parquet``: each finished job's tables (a rerun skips them;
  an unfinished job resumes from ``checkpoints/<job id>/``);
- ``curve.parquet``, ``final.parquet``: all jobs, with a ``run`` column;
- ``marl_short.png``: mean evaluation return over runs vs timesteps per method (band: min to
  max over runs);
- prints the final returns per method (mean +- std over runs) and each job's wall time.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

REPO = Path(__file__).resolve().parents[1]
SPEC = REPO / "experiments" / "marl.toml"
ORDER = ("maddpg", "matd3", "hebbian", "baseline")  # longest first, so the cores stay busy


def _init() -> None:
    import torch

    torch.set_num_threads(1)


def run_job(job_config: dict, entropy: int, spawn_key: tuple, ckpt: str) -> tuple[dict, float]:
    from hebbx.tasks import JobContext
    from hebbx.tasks.marl_task import marl_task

    started = time.perf_counter()
    seed = np.random.SeedSequence(entropy, spawn_key=spawn_key)
    tables = marl_task(job_config, seed, JobContext(checkpoint_dir=Path(ckpt)))
    return tables, time.perf_counter() - started


def with_run(table: pa.Table, run: str) -> pa.Table:
    return table.append_column("run", pa.array([run] * table.num_rows, pa.string()))


def plot(curve: pa.Table, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = curve.column("env").to_numpy(zero_copy_only=False)
    methods = curve.column("method").to_numpy(zero_copy_only=False)
    at = curve.column("eval_at").to_numpy()
    ret = curve.column("episode_return").to_numpy()
    runs = curve.column("run").to_numpy(zero_copy_only=False)
    env_names = sorted(set(envs))
    fig, axes = plt.subplots(1, len(env_names), figsize=(6.4 * len(env_names), 4.0), squeeze=False)
    for ax, env in zip(axes[0], env_names, strict=True):
        for method in ORDER:
            sel = (methods == method) & (envs == env)
            if not sel.any():
                continue
            grid = np.unique(at[sel])
            per_run = np.array(
                [
                    [ret[sel & (runs == r) & (at == g)][0] for g in grid]
                    for r in np.unique(runs[sel])
                ]
            )
            (line,) = ax.plot(grid, per_run.mean(axis=0), label=f"{method} (n={len(per_run)})")
            ax.fill_between(
                grid, per_run.min(axis=0), per_run.max(axis=0), alpha=0.15, color=line.get_color()
            )
        ax.set_xlabel("timesteps (eval_at)")
        ax.set_ylabel("evaluation return (mean over agents)")
        ax.set_title(f"{env}, {title}: mean over runs, band min-max", fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    from hebbx.spec import build_plan, load_spec

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=REPO / "results" / "marl_short")
    parser.add_argument("--profile", default="short")
    args = parser.parse_args()
    plan = build_plan(load_spec(SPEC), args.profile)
    jobs_dir = args.out / "jobs"
    jobs_dir.mkdir(parents=True, exist_ok=True)
    todo = []
    for job in sorted(
        plan.jobs, key=lambda j: (ORDER.index(j.labels["method"]), int(j.labels["run"]))
    ):
        stem = f"{job.labels['env']}_{job.labels['method']}_{job.labels['run']}"
        if not (jobs_dir / f"{stem}.final.parquet").exists():
            todo.append((stem, job))
    print(f"{len(plan.jobs)} jobs, {len(todo)} to run, {args.workers} workers", flush=True)
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=ctx, initializer=_init) as pool:
        futures = {
            pool.submit(
                run_job,
                job.config,
                job.entropy,
                job.spawn_key,
                str(args.out / "checkpoints" / job.id),
            ): (stem, job)
            for stem, job in todo
        }
        for future in as_completed(futures):
            stem, job = futures[future]
            tables, wall = future.result()
            for name, table in tables.items():
                pq.write_table(
                    with_run(table, job.labels["run"]), jobs_dir / f"{stem}.{name}.parquet"
                )
            last = tables["final"].to_pylist()[0]
            print(
                f"{stem}: {wall / 60:.1f} min, steps {last['step']}, "
                f"final return {last['episode_return']:.2f}",
                flush=True,
            )
    combined = {}
    for name in ("curve", "final"):
        parts = [pq.read_table(p) for p in sorted(jobs_dir.glob(f"*.{name}.parquet"))]
        combined[name] = pa.concat_tables(parts, promote_options="default")
        pq.write_table(combined[name], args.out / f"{name}.parquet")
    plot(combined["curve"], args.out / "marl_short.png", f"profile {args.profile}")
    final = combined["final"].to_pylist()
    print("env          method     n   final return (mean +- std over runs)   wall_s per run")
    for env in sorted({r["env"] for r in final}):
        for method in ORDER:
            rows = [r for r in final if r["method"] == method and r["env"] == env]
            if rows:
                values = np.array([r["episode_return"] for r in rows])
                std = values.std(ddof=1) if len(rows) > 1 else 0.0
                wall = np.mean([r["wall_s"] for r in rows])
                print(
                    f"{env:12s} {method:9s} {len(rows):2d}   {values.mean():9.2f} +- "
                    f"{std:6.2f}   {wall:8.0f}"
                )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
