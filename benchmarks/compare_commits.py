"""Simulator speed of a git commit against the working tree, interleaved, as ratios.

    python benchmarks/compare_commits.py main                      # old = main, new = here
    python benchmarks/compare_commits.py 81e1d67 --threads 1 2 --isa avx2 --repeats 7

The old commit is checked out in a temporary `git worktree` (removed afterwards). Each side
runs in its own persistent subprocess (benchmarks/_sim_worker.py with that side's `hebbx`
first on the path) and compiles once, into its own empty numba cache; then the requests
alternate old, new, old, new ... (who goes first rotating each round) and each side keeps
its best time, which cancels most of the noise of a shared machine; the median of the
rounds' ratios is printed beside it. Ratios are old / new (> 1: the working tree is faster), of
wall time and of the process's CPU time: on a machine loaded past its cores the CPU-time
ratio holds better, since wall time then counts the waits for a core. The
fitness sums of the timed steps are compared too: "identical" means bit for bit.

--control adds a third side, a second process of the working tree, timed in the same
alternation: its ratio to the new side (A/A) is what identical code reads in this run, the
noise floor below which an old / new ratio measures nothing (process layout and a shared
machine move it by a few percent).

--isa avx2 compiles both sides for an AVX2-only CPU (NUMBA_CPU_NAME=haswell and the
haswell feature set), so AVX2 code can be timed on an AVX-512 machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORKER = Path(__file__).resolve().parent / "_sim_worker.py"
DEFAULT = ["batch", "world20", "world100", "world1000", "pile1000"]
STEPS = {
    "batch": 300,
    "world20": 2000,
    "world100": 600,
    "world1000": 60,
    "world10000": 5,
    # 20, not 5: over 5 steps (about 25 ms a request) two processes of the same code read
    # 0.83-1.20 apart at 2 threads on a 2-core VM; over 20 the A/A stays near 1
    "pile1000": 20,
}
ISA_ENV = {"native": {}, "avx2": {"NUMBA_CPU_NAME": "haswell", "NUMBA_CPU_FEATURES": ""}}


class Side:
    def __init__(self, label: str, src: Path, env: dict):
        self.label = label
        run_env = {**os.environ, **env, "PYTHONPATH": str(src)}
        self.proc = subprocess.Popen(
            [sys.executable, str(WORKER)],
            cwd=src,
            env=run_env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )

    def ask(self, workload: str, threads: int, steps: int) -> dict:
        self.proc.stdin.write(f"{workload} {threads} {steps}\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"{self.label}: worker died")
        return json.loads(line)

    def close(self):
        self.proc.stdin.close()
        self.proc.wait()


def compare(
    old: Side, new: Side, workloads, threads, repeats, steps_scale, echo=print, control=None
):
    sides = [("old", old), ("new", new)] + ([("control", control)] if control else [])
    rows = []
    for workload in workloads:
        steps = max(1, int(STEPS.get(workload, 100) * steps_scale))
        for t in threads:
            best = {key: float("inf") for key, _ in sides}
            cpu = dict(best)
            fit = {}
            rounds = {key: [] for key, _ in sides}
            for r in range(repeats):
                # who goes first rotates: a side that always follows the same one reads up to
                # 15% slower at 2 threads on a 2-core VM, whatever its code
                for key, side in sides[r % len(sides) :] + sides[: r % len(sides)]:
                    reply = side.ask(workload, t, steps)
                    best[key] = min(best[key], reply["s_per_step"])
                    cpu[key] = min(cpu[key], reply["cpu_s_per_step"])
                    rounds[key].append(reply["s_per_step"])
                    fit[key] = reply["fitness"]
            same = fit["old"] == fit["new"]
            pairs = zip(fit["old"], fit["new"], strict=True)
            diff = max(abs(a - b) / max(abs(a), 1e-300) for a, b in pairs)
            row = {
                "workload": workload,
                "threads": t,
                "old_ms": best["old"] * 1e3,
                "new_ms": best["new"] * 1e3,
                "ratio": best["old"] / best["new"],
                # the median of the rounds' old / new: a slow round on either side moves it
                # less than it moves a best time
                "median_ratio": statistics.median(
                    o / n for o, n in zip(rounds["old"], rounds["new"], strict=True)
                ),
                "old_cpu_ms": cpu["old"] * 1e3,
                "new_cpu_ms": cpu["new"] * 1e3,
                "cpu_ratio": cpu["old"] / cpu["new"],
                "fitness": "identical" if same else f"max rel diff {diff:.1e}",
            }
            if control:
                row["control_ms"] = best["control"] * 1e3
                row["aa_ratio"] = best["control"] / best["new"]
                row["aa_cpu_ratio"] = cpu["control"] / cpu["new"]
                if fit["control"] != fit["new"]:
                    raise RuntimeError(f"{workload}: the working tree's two processes differ")
            rows.append(row)
            echo(
                f"{workload:11s} {t} thr  old {row['old_ms']:9.3f} ms/step  new "
                f"{row['new_ms']:9.3f} ms/step  x{row['ratio']:6.2f} (median x"
                f"{row['median_ratio']:.2f})  (CPU time "
                f"{row['old_cpu_ms']:.3f} -> {row['new_cpu_ms']:.3f}, x{row['cpu_ratio']:.2f})  "
                f"fitness {row['fitness']}"
                + (
                    f"  A/A x{row['aa_ratio']:.2f} (CPU x{row['aa_cpu_ratio']:.2f})"
                    if control
                    else ""
                )
            )
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("base", nargs="?", default="main", help="old commit (default: main)")
    ap.add_argument(
        "--workloads",
        nargs="+",
        default=DEFAULT,
        help=f"from {sorted(STEPS)} (default: {' '.join(DEFAULT)})",
    )
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--repeats", type=int, default=5, help="alternations per figure")
    ap.add_argument("--steps-scale", type=float, default=1.0, help="scale the timed steps")
    ap.add_argument("--isa", choices=sorted(ISA_ENV), default="native")
    ap.add_argument(
        "--control",
        action="store_true",
        help="also time a second process of the working tree (A/A: the run's noise floor)",
    )
    ap.add_argument("--json", type=Path, help="also write the rows here")
    args = ap.parse_args(argv)
    env = ISA_ENV[args.isa]
    sha = subprocess.run(
        ["git", "rev-parse", "--short", args.base],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="hebbx-compare-") as tmp:
        tree = Path(tmp) / "old"
        subprocess.run(
            ["git", "worktree", "add", "--detach", "--quiet", str(tree), sha], cwd=ROOT, check=True
        )
        try:
            # every side compiles in its own process into its own empty numba cache: a side
            # that loaded its kernels from a cache read up to 5% slower on the pile than one
            # that compiled them (75aff8f against main, 2026-12-25), with the same code
            def side(label, src, name):
                return Side(label, src, {**env, "NUMBA_CACHE_DIR": str(Path(tmp) / name)})

            old = side(f"old {sha}", tree, "cache-old")
            new = side("new (working tree)", ROOT, "cache-new")
            control = (
                side("control (working tree)", ROOT, "cache-control") if args.control else None
            )
            print(
                f"old = {sha}, new = working tree; isa {args.isa}; best of {args.repeats} "
                "interleaved; ratio = old / new"
                + ("; A/A = control / new (the same code)" if control else "")
            )
            rows = compare(
                old,
                new,
                args.workloads,
                args.threads,
                args.repeats,
                args.steps_scale,
                control=control,
            )
            for side in (old, new, control):
                if side is not None:
                    side.close()
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT)
    if args.json:
        args.json.write_text(json.dumps({"base": sha, "isa": args.isa, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
