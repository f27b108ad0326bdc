"""The store at scale: build synthetic stores of N jobs, then time the commands on them.

    python benchmarks/bench_store.py 1000 10000 100000 [--keep DIR] [--json out.json]
        [--compact | --build-compacted 10000] [--source OTHER_CHECKOUT]

Each store is the `normals` test experiment (tests/fake_tasks.py: 3 methods x 2 conditions x
N/6 runs, a 25-row "trials" table per job, one [[analysis]]), committed through
`Store.commit` exactly as the runner does, except that fsync is skipped while building (it
only makes the build slow). Each command runs as a fresh `hebbx` process; the figures are
its CPU seconds (user + system, from wait4) and its peak resident memory, not wall time, so
that other load on the machine counts less. The metadata index is built the way the runner
builds it (Store.refresh_index) and timed too.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

HEBBX = Path(sys.executable).parent / "hebbx"

SPEC = """
[experiment]
name = "normals"
kind = "normal"
seed = 9
plugins = ["tests.fake_tasks"]

[settings]
n = 25
means = {{A = 0.0, B = 0.6, C = 0.1}}
shift = {{c1 = 0.0, c2 = 1.0}}

[matrix]
method = ["A", "B", "C"]
condition = ["c1", "c2"]
run = {runs}

[[analysis]]
name = "normal_table"
table = "trials"
value = "fitness"
method = "method"
condition = "condition"
reference = "B"
"""


SOURCE: list[str] = []  # --source: run another checkout's hebbx (e.g. main) instead


def env() -> dict[str, str]:
    path = os.pathsep.join([*SOURCE, str(ROOT), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path, "COLUMNS": "120"}


def build(root: Path, n_jobs: int, compact_every: int = 0) -> tuple[Path, dict]:
    """Write the spec and a complete store of about n_jobs jobs; returns (spec, figures).
    With ``compact_every``, compact every that many jobs and at the end (what
    `hebbx run --compact-every` does), so the per-job files never pile up."""
    sys.path.insert(0, str(ROOT))  # tests.fake_tasks
    import numpy as np

    import hebbx.core.atomic
    import tests.fake_tasks  # noqa: F401  (registers "normal")
    from hebbx.runner import provenance
    from hebbx.spec import build_plan, load_spec
    from hebbx.store import Store
    from hebbx.tasks import TASKS, JobContext

    spec_path = root / "normals.toml"
    spec_path.write_text(SPEC.format(runs=max(1, n_jobs // 6)))
    plan = build_plan(load_spec(spec_path))
    store = Store(root / "results")
    store.write_plan("normals", "default", plan.manifest())
    base = provenance()
    real_fsync = hebbx.core.atomic.os.fsync
    hebbx.core.atomic.os.fsync = lambda fd: None  # building only; the timed commands fsync
    t0 = time.process_time()
    try:
        for job in plan.jobs:
            seed = np.random.SeedSequence(job.entropy, spawn_key=job.spawn_key)
            tables = TASKS["normal"](dict(job.config), seed, JobContext())
            meta = dict(
                base,
                experiment="normals",
                profile="default",
                kind="normal",
                attempt=1,
                index=job.index,
                position=list(job.position),
                point=json.dumps(job.labels),
                config=json.dumps(job.config),
                sources="{}",
                seed_entropy=str(job.entropy),
                spawn_key=list(job.spawn_key),
                wall_s=0.01,
            )
            store.commit("normals", "default", job.id, tables, meta, job.labels)
            if compact_every and (job.index + 1) % compact_every == 0:
                store.compact("normals", "default")
        if compact_every:
            store.compact("normals", "default")
    finally:
        hebbx.core.atomic.os.fsync = real_fsync
    built = time.process_time() - t0
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.process_time()
    store.refresh_index("normals", "default")
    index = time.process_time() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return spec_path, {
        "jobs": len(plan.jobs),
        "built_compacted": bool(compact_every),
        "build_cpu_s": round(built, 1),
        "refresh_index_cpu_s": round(index, 2),
        "refresh_index_peak_rss_mb": round(max(rss0, rss1) / 1024),
    }


def timed(args: list[str]) -> dict:
    proc = subprocess.Popen(
        [str(HEBBX), *args], env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    start = time.perf_counter()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    err = proc.stderr.read().decode()
    proc.stderr.close()
    code = os.waitstatus_to_exitcode(status)
    proc.returncode = code
    return {
        "cpu_s": round(usage.ru_utime + usage.ru_stime, 2),
        "wall_s": round(wall, 2),
        "peak_rss_mb": round(usage.ru_maxrss / 1024),
        "exit": code,
        **({"stderr": err.strip().splitlines()[-1]} if code else {}),
    }


def commands(root: Path) -> dict[str, list[str]]:
    spec, results = root / "normals.toml", str(root / "results")
    return {
        "--help": ["--help"],
        "ls": ["ls", "--results", results],
        "plan": ["plan", str(spec), "--results", results],
        "stats": ["stats", "normals", "--results", results],
        "export": [
            "export",
            "normals",
            "--results",
            results,
            "--format",
            "parquet",
            "--out",
            str(root / "export"),
        ],
        "run (no-op)": ["run", str(spec), "--results", results, "-q"],
    }


BUILD_COMPACT_EVERY: list[int] = []  # --build-compacted N


def bench(n_jobs: int, keep: Path | None, compact: bool) -> dict:
    """Build (or, with --keep, reuse) a store of n_jobs and time the commands on it; with
    ``compact``, then `hebbx compact` it (timed) and time the commands again."""
    if keep is not None:
        root = keep / f"store-{n_jobs}"
        built = root / "built.json"
    else:
        root = Path(tempfile.mkdtemp(prefix=f"bench-store-{n_jobs}-"))
        built = None
    try:
        if built is not None and built.is_file():
            figures = json.loads(built.read_text())
        else:
            root.mkdir(parents=True, exist_ok=True)
            # Built in a child: this process stays small, and a child's peak RSS starts
            # from its parent's (Linux keeps it across fork and exec).
            done = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--build",
                    str(n_jobs),
                    str(root),
                    *(
                        ["--build-compacted", str(BUILD_COMPACT_EVERY[0])]
                        if BUILD_COMPACT_EVERY
                        else []
                    ),
                ],
                env=env(),
                capture_output=True,
                text=True,
                check=True,
            )
            figures = json.loads(done.stdout.strip().splitlines()[-1])
            if built is not None:
                built.write_text(json.dumps(figures))
        figures = dict(figures, source=SOURCE[0] if SOURCE else str(ROOT))
        figures["commands"] = {name: timed(args) for name, args in commands(root).items()}
        if compact and not figures.get("built_compacted"):
            figures["compact"] = timed(["compact", "normals", "--results", str(root / "results")])
            figures["compacted"] = {name: timed(args) for name, args in commands(root).items()}
        return figures
    finally:
        if keep is None:
            shutil.rmtree(root, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sizes", nargs="*", type=int, default=[1000, 10000])
    parser.add_argument(
        "--keep",
        type=Path,
        help="build the stores here (store-N/) and keep them; a store built before is reused",
    )
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument(
        "--source",
        help="time the hebbx found in this source tree (a "
        "checkout of another commit) instead of this one",
    )
    parser.add_argument(
        "--compact",
        action="store_true",
        help="then run `hebbx compact` and time every command again",
    )
    parser.add_argument(
        "--build-compacted",
        type=int,
        metavar="N",
        help="build the stores compacted (compact every N jobs while building and at the "
        "end); the commands are then timed on the compacted store only",
    )
    parser.add_argument("--build", nargs=2, metavar=("N", "DIR"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.source:
        SOURCE.append(str(Path(args.source).resolve()))
    if args.build_compacted:
        BUILD_COMPACT_EVERY.append(args.build_compacted)
    if args.build:
        _spec, figures = build(Path(args.build[1]), int(args.build[0]), args.build_compacted or 0)
        print(json.dumps(figures))
        return
    out = {}
    for n in args.sizes:
        out[n] = bench(n, args.keep, args.compact)
        print(json.dumps({n: out[n]}, indent=1), flush=True)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
