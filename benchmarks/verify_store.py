"""Re-run stored jobs from their metadata rows and compare the tables bit for bit.

    .venv/bin/python benchmarks/verify_store.py results/published reproduction_confirm_retest paper
    .venv/bin/python benchmarks/verify_store.py results/published scalability paper-code \
        --sample 4 --kind retest      (or --job ID, repeatable, for chosen jobs)
    .venv/bin/python benchmarks/verify_store.py results/published marl paper \
        --job 7fdf0e143b4b4b840367 --steps 100000    (a MARL job's first 100k steps)

Each job runs in this process through the runner's `execute_job`, from what its metadata
row stored (kind, config with the references resolved, seed entropy and spawn key, sources:
where a raster world's file was) and with a fresh checkpoint folder, and each of its tables
is compared with the stored one column by column; wall times (`*_s`) are skipped. A job
whose git_commit computed the simulator differently (docs: "Speed") may differ for that
reason; the commit is printed with every row.

``--steps N`` re-runs only the first N timesteps of MARL jobs (a multiwalker run at the
paper's budget takes hours) and compares what the two runs share: the curve rows up to
``eval_at`` N and every generation the shorter run made. The budget decides only where a run
stops (CMA-ES: its last generation; MADDPG/MATD3: the last timestep), so these rows are the
same computation in both; the ``final`` table is not compared.

Why: results are only as good as the code that made them. numba once served a kernel from
its cache after a callee in another file had changed (hebbx/_jit.py), so a run could use
older code than its git_commit says. This re-runs a sample with the current code and a
fresh compile.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile

import numpy as np
import pyarrow as pa

from hebbx.runner import JobPayload, execute_job
from hebbx.store import Store


def _bits(values: list) -> list:
    """Floats as their bit patterns (nan == nan), recursively through lists."""
    out = []
    for v in values:
        if isinstance(v, float):
            out.append(np.float64(v).view(np.int64).item())
        elif isinstance(v, list):
            out.append(_bits(v))
        else:
            out.append(v)
    return out


def _differs(stored: pa.Table, fresh: pa.Table) -> list[str]:
    """Column names whose values are not identical, floats compared by their bits. Rows the
    store holds as null where the fresh run has a value are left out: `hebbx compact --slim`
    keeps an evolution's genome only in its best generation."""
    out = []
    for name in fresh.column_names:
        if name == "job_id" or name.endswith("_s"):  # wall times
            continue
        if name not in stored.column_names:
            out.append(f"{name} (not stored)")
            continue
        a = stored.column(name).to_pylist()
        b = fresh.column(name).to_pylist()
        if len(a) != len(b):
            out.append(f"{name} ({len(a)} stored rows, {len(b)} now)")
            continue
        kept = [(x, y) for x, y in zip(a, b, strict=True) if x is not None or y is None]
        if _bits([x for x, _ in kept]) != _bits([y for _, y in kept]):
            out.append(name)
    return out


def _shared_rows(table: str, stored: pa.Table, fresh: pa.Table) -> pa.Table:
    """The stored rows a run truncated to ``fresh``'s budget also made, in stored order."""
    key = {"curve": "eval_at", "generations": "generation"}[table]
    made = set(fresh.column(key).to_pylist())
    keep = [v in made for v in stored.column(key).to_pylist()]
    return stored.filter(pa.array(keep))


def _truncated(config: dict, steps: int, job: str) -> dict:
    budget = config.get("budget_steps")
    if budget is None or "method" not in config:
        raise SystemExit(f"{job}: --steps applies to MARL jobs only")
    if not 0 < steps < budget:
        raise SystemExit(f"{job}: --steps must lie in 1..{budget - 1}, got {steps}")
    every = config["eval_every_steps"]
    if steps % every:
        raise SystemExit(f"{job}: --steps must be a multiple of eval_every_steps = {every}")
    return {**config, "budget_steps": steps}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results")
    ap.add_argument("experiment")
    ap.add_argument("profile")
    ap.add_argument("--sample", type=int, default=3, help="jobs to re-run (default 3)")
    ap.add_argument("--kind", help="only jobs of this task kind (retest, evolve, ...)")
    ap.add_argument("--seed", type=int, default=0, help="which jobs the sample draws")
    ap.add_argument(
        "--job", action="append", default=[], help="this job id (repeatable) instead of a sample"
    )
    ap.add_argument(
        "--steps", type=int, help="MARL jobs: re-run only this many timesteps (see above)"
    )
    args = ap.parse_args()

    store = Store(args.results)
    meta = store.metadata(args.experiment, args.profile).to_pylist()
    rows = [r for r in meta if r["status"] == "ok" and (not args.kind or r["kind"] == args.kind)]
    if not rows:
        print(f"{args.experiment}[{args.profile}]: no stored ok jobs to verify", file=sys.stderr)
        return 2
    if args.job:
        by_id = {r["job_id"]: r for r in rows}
        missing = [j for j in args.job if j not in by_id]
        if missing:
            print(
                f"{args.experiment}[{args.profile}]: no stored ok job {missing[0]}", file=sys.stderr
            )
            return 2
        picked = [by_id[j] for j in args.job]
    else:
        picked = random.Random(args.seed).sample(rows, min(args.sample, len(rows)))
    bad = 0
    for row in picked:
        job = row["job_id"]
        config = json.loads(row["config"])
        if args.steps is not None:
            config = _truncated(config, args.steps, job)
        with tempfile.TemporaryDirectory() as checkpoints:
            outcome = execute_job(
                JobPayload(
                    job,
                    row["kind"],
                    config,
                    int(row["seed_entropy"]),
                    tuple(json.loads(str(row["spawn_key"]))),
                    checkpoints,
                    (),
                    0,
                    sources=json.loads(row.get("sources") or "{}"),  # a raster world's file
                )
            )
        problems = []
        if outcome.status != "ok":
            problems.append("failed: " + (outcome.error or "no traceback").strip().splitlines()[-1])
        for table, got in outcome.tables.items():
            if args.steps is not None and table == "final":
                continue
            stored = store.read_table(args.experiment, args.profile, table, job_ids=[job])
            if stored is None:
                problems.append(f"{table}: not stored")
                continue
            if args.steps is not None:
                stored = _shared_rows(table, stored, got)
            problems += [f"{table}.{c}" for c in _differs(stored, got)]
        bad += bool(problems)
        verdict = "identical" if not problems else "DIFFERS: " + ", ".join(problems)
        commit = str(row.get("git_commit") or "?")[:9]
        took = outcome.end - outcome.start
        print(f"{job} {row['point']} (commit {commit}, {took:.0f} s): {verdict}", flush=True)
    print(f"{len(picked) - bad} of {len(picked)} identical")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
