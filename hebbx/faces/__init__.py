"""The faces a user touches, besides the CLI (hebbx.cli) and the figures (hebbx.figures):
the Python API that `import hebbx` exposes (api: Store, run, plan, best, retest, preset,
analyse, evolve) and the speed benchmarks behind `hebbx bench` (bench, bench_phases). The
top layer: it imports from every layer below and nothing imports it but the CLI.
"""
