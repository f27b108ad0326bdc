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

Each job runs in a child process started with the variables that give it the CPU kernels it
was made on (hebbx.core.kernels): those its metadata's ``kernels`` column records, or, for a
job stored before that record, each of LEGACY in turn until one reproduces it. A CPU that
cannot provide them (AVX-512 kernels on an AVX2 machine) is said so, and not counted as a
match.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile

import numpy as np
import pyarrow as pa

from hebbx.core import kernels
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


# Where a job's metadata has no `kernels` record (jobs stored before 2026-12-24), the CPU
# kernels it ran on are not known; these are the ones hebbx's machines gave, tried in order.
# Each is (name, what it is, its variables, the CPU level it needs).
LEGACY = (
    (
        "avx2",
        "an AVX2 machine's own kernels (OpenBLAS Haswell, numpy up to X86_V3, torch AVX2)",
        {
            "OPENBLAS_CORETYPE": "Haswell",
            "NPY_DISABLE_CPU_FEATURES": kernels.NUMPY_AVX512,
            "ATEN_CPU_CAPABILITY": "avx2",
            "MKL_ENABLE_INSTRUCTIONS": "AVX2",
        },
        "AVX2",
    ),
    ("avx512", "an AVX-512 machine's own kernels (OpenBLAS SkylakeX, numpy X86_V4)", {}, "AVX-512"),
    (
        "avx512-haswell",
        "an AVX-512 machine with OPENBLAS_CORETYPE=Haswell (numpy X86_V4)",
        {"OPENBLAS_CORETYPE": "Haswell"},
        "AVX-512",
    ),
)
CANNOT = 3  # a child's exit code: this CPU cannot provide the kernels it was asked for


def _child_env(under: dict[str, str | None]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in kernels.KERNEL_VARS}
    env.pop("MKL_ENABLE_INSTRUCTIONS", None)
    env.update({k: v for k, v in under.items() if v is not None})
    env[kernels.MODE_VAR] = kernels.NATIVE  # the variables above decide, not the pin
    return env


def _cannot(row: dict, under: str) -> str | None:
    """Why this process does not run the kernels ``under`` asks for, else None."""
    now = kernels.record()
    if under == "forced":  # --env: other kernels on purpose
        return None
    if under == "recorded":
        changed = kernels.same_kernels(json.loads(row["kernels"]), now)
        return "; ".join(changed) or None
    need = next(level for name, _, _, level in LEGACY if name == under)
    if now["cpu"] == "other":
        return f"needs {need}, and this CPU has no AVX2"
    if need == "AVX-512" and now["cpu"] != "AVX-512":
        return "needs AVX-512, and this CPU has AVX2 only"
    numpy_wide = now["numpy"] == "X86_V4" or "512" in str(now["numpy"])
    if need == "AVX-512" and not numpy_wide:
        return f"needs numpy's AVX-512 loops; it dispatches to {now['numpy']}"
    return None


def _verify_here(args: argparse.Namespace, store: Store, row: dict) -> int:
    """Re-run one job in this process (a child started with its kernels' variables)."""
    cannot = _cannot(row, args.under)
    if cannot:
        print(f"cannot: {cannot}", flush=True)
        return CANNOT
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
                args.threads,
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
    verdict = "identical" if not problems else "DIFFERS: " + ", ".join(problems)
    print(f"took {outcome.end - outcome.start:.0f} s", flush=True)
    print(verdict, flush=True)
    return 1 if problems else 0


def _in_child(args: argparse.Namespace, job: str, under: str, env: dict) -> tuple[int, str, str]:
    """(exit code, its verdict line, how long the job took: "12 s" or "")"""
    cmd = [sys.executable, __file__, args.results, args.experiment, args.profile]
    cmd += ["--job", job, "--under", under]
    if args.steps is not None:
        cmd += ["--steps", str(args.steps)]
    cmd += ["--threads", str(args.threads)]
    done = subprocess.run(cmd, env=_child_env(env), capture_output=True, text=True)
    lines = [ln for ln in done.stdout.strip().splitlines() if ln.strip()]
    said = lines[-1] if lines else (done.stderr.strip().splitlines() or ["no output"])[-1]
    took = next((ln[len("took ") :] for ln in lines if ln.startswith("took ")), "")
    return done.returncode, said, took


def _verify(args: argparse.Namespace, row: dict) -> bool:
    """Re-run one job under its recorded kernels, or (no record) under each candidate of
    LEGACY until one reproduces it; prints one line. True: identical."""
    job, commit = row["job_id"], str(row.get("git_commit") or "?")[:9]
    head = f"{job} {row['point']} (commit {commit})"
    if args.env:  # its kernels (or an AVX2 machine's) with these variables changed
        base = kernels.env_for(json.loads(row["kernels"])) if row.get("kernels") else LEGACY[0][2]
        forced = dict(arg.split("=", 1) for arg in args.env)
        code, said, took = _in_child(args, job, "forced", {**base, **forced})
        base_name = "its recorded kernels" if row.get("kernels") else "avx2"
        print(f"{head} {took}, under {base_name} with {' '.join(args.env)}: {said}", flush=True)
        return code == 0
    if row.get("kernels"):
        made = json.loads(row["kernels"])
        code, said, took = _in_child(args, job, "recorded", kernels.env_for(made))
        where = f"its recorded kernels ({made.get('mode')}, made on {made.get('cpu')})"
        if code == CANNOT:
            print(f"{head}: not re-run: this CPU cannot provide {where}: {said[8:]}", flush=True)
        else:
            print(f"{head} {took}, under {where}: {said}", flush=True)
        return code == 0
    tried, skipped = [], []
    for name, about, env, _ in LEGACY:
        code, said, took = _in_child(args, job, name, env)
        if code == 0:
            print(f"{head} {took}, under {name} ({about}; none recorded): {said}", flush=True)
            return True
        (skipped if code == CANNOT else tried).append(f"{name}: {said}")
    verdict = "DIFFERS under every candidate this CPU provides" if tried else "not re-run"
    print(f"{head}: {verdict} (no kernels recorded)", flush=True)
    for line in tried:
        print(f"    {line}", flush=True)
    for line in skipped:
        print(f"    not tried, {line.replace('cannot: ', 'this CPU cannot: ')}", flush=True)
    return False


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
    ap.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="VAR=VALUE",
        help="re-run under the job's kernels with this variable changed (repeatable): how "
        "much a library's kernels move the numbers",
    )
    ap.add_argument(
        "--threads", type=int, default=0, help="numba threads in the job (default: leave)"
    )
    ap.add_argument("--under", help=argparse.SUPPRESS)  # a child: re-run here, under these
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
    if args.steps is not None:
        for row in picked:
            _truncated(json.loads(row["config"]), args.steps, row["job_id"])
    if args.under:
        return _verify_here(args, store, picked[0])
    good = sum(_verify(args, row) for row in picked)
    print(f"{good} of {len(picked)} identical")
    return 0 if good == len(picked) else 1


if __name__ == "__main__":
    raise SystemExit(main())
