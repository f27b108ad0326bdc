"""The pipeline layer's glue between a spec (hebbx.spec, hebbx.tasks), the runner
(hebbx.runner) and the store (hebbx.store): expanding experiments into jobs with their
profiles and budgets (experiments), following a run's progress (progress), slimming stored
genomes (slim), finding a genome wherever it is stored (genomes), Baseline-A's switch table
from a stored ratio experiment (switch_tables), and `hebbx evolve`'s one-job spec built in
memory (adhoc). It reads and writes results but computes no statistics.
"""
