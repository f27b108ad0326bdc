"""`hebbx run` with 1 worker against 2 (or more): wall time of one batch of evolutions.

Writes a spec of N short Hebbian evolutions (population 30, 3 trials, 20 robots, the paper's
batch; fewer generations and shorter trials than the paper so the batch takes a few minutes)
and runs it into a fresh store once per worker count, printing the wall times and the
speed-up. Each job is the same work, so the ideal speed-up is min(workers, jobs, cores).
Run it on a quiet machine: on a loaded one the figure measures the load.

    python benchmarks/bench_workers.py --jobs 6 --workers 1 2
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SPEC = """
[experiment]
name = "bench_workers"
kind = "evolve"
seed = 11
[settings]
controller = "hebbian"
population = 30
generations = {generations}
repeats = 3
swarm_size = 20
world = {{arena = "circular", trial_s = {trial_s}}}
[matrix]
run = {jobs}
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=6)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--generations", type=int, default=5)
    parser.add_argument("--trial-s", type=float, default=600.0)
    parser.add_argument(
        "--threads-per-worker",
        type=int,
        default=None,
        help="numba threads per worker (default: hebbx's, cores // workers: one worker then "
        "already uses every core)",
    )
    args = parser.parse_args()
    hebbx = Path(sys.executable).with_name("hebbx")
    print(f"cpu: {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f} at start")
    threads = args.threads_per_worker or "cores // workers"
    print(f"numba threads per worker: {threads}")
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "bench_workers.toml"
        spec.write_text(
            SPEC.format(generations=args.generations, trial_s=args.trial_s, jobs=args.jobs)
        )
        # compile the kernels once outside the timed runs (numba's cache), as a user's
        # second run would find them
        warm_spec = Path(tmp) / "warm.toml"
        warm_spec.write_text(SPEC.format(generations=1, trial_s=10.0, jobs=1))
        warm = [str(hebbx), "run", str(warm_spec), "--results", f"{tmp}/warm", "-j", "1", "-q"]
        subprocess.run(warm, check=True)
        for workers in args.workers:
            store = Path(tmp) / f"store-{workers}"
            cmd = [str(hebbx), "run", str(spec), "--results", str(store), "-j", str(workers)]
            if args.threads_per_worker is not None:
                cmd += ["--threads-per-worker", str(args.threads_per_worker)]
            started = time.perf_counter()
            subprocess.run([*cmd, "-q"], check=True)
            times[workers] = time.perf_counter() - started
            print(f"{workers} worker(s): {times[workers]:.1f} s for {args.jobs} evolutions")
    base = times[args.workers[0]]
    for workers, seconds in times.items():
        print(f"speed-up {args.workers[0]} -> {workers} workers: {base / seconds:.2f}x")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
