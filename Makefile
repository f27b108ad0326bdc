# Every target bootstraps the project venv itself, so one command works on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# torch is pinned inside the `marl` extra (torch==2.13.0, the CPU build on local disk), so pip
# never resolves an unpinned torch.
STAMP := $(VENV)/.installed-all
CORE_STAMP := $(VENV)/.installed-core
PROFILE ?= ci

.PHONY: demo test bench bench-compare lint paper-tables clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(CORE_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $@

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[marl,dist,dev]'
	touch $@ $(CORE_STAMP)

# The main job on its small profile: evolve every method, retest the best at 10-100 robots
# (local worker processes, parquet in results/), then print the Scalability table.
demo: $(CORE_STAMP)
	$(BIN)/hebbx run experiments/scalability.toml --profile ci
	$(BIN)/hebbx stats experiments/scalability.toml --profile ci

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(CORE_STAMP)
	$(BIN)/hebbx bench

# The simulator's speed against another commit, interleaved, as ratios (docs/speed.md):
# make bench-compare REF=75aff8f [THREADS="1 2"] [REPEATS=7] [CONTROL=1: an A/A side too]
THREADS ?= 1 2
REPEATS ?= 7
bench-compare: $(CORE_STAMP)
	$(if $(REF),,$(error REF is required: make bench-compare REF=<commit>))
	$(BIN)/python benchmarks/compare_commits.py $(REF) --threads $(THREADS) --repeats $(REPEATS) \
		$(if $(CONTROL),--control)

# Every paper experiment (references run first), then every table and figure, into results/.
# PROFILE=ci (default) is the small budget CI runs; PROFILE=paper is the paper's budget;
# PROFILE=paper-code the paper's budget under the authors' code's reading (swarm specs only:
# the MARL benchmarks do not depend on the reading).
PAPER_SPECS := experiments/evolution.toml experiments/evolution_single.toml \
	experiments/architecture.toml experiments/scalability.toml experiments/flexibility.toml \
	experiments/reality_gap.toml experiments/ratios.toml experiments/ratios_reservoir.toml \
	experiments/dynamics.toml \
	$(if $(filter paper-code,$(PROFILE)),,experiments/marl.toml)
# The paper's budgets use the published store (results/published, committed: what is stored is
# not run again, unfinished evolutions resume); the tables and figures go to results/ either way.
RESULTS ?= $(if $(filter paper paper-code,$(PROFILE)),results/published,results)
# RUN=stored redraws the tables and figures from what is stored, running nothing (an
# experiment with nothing stored at this profile is reported and skipped).
RUN ?= all
STORED_ONLY := $(filter stored,$(RUN))
paper-tables: $(STAMP)
	$(if $(STORED_ONLY),,$(BIN)/hebbx run $(PAPER_SPECS) --profile $(PROFILE) --results $(RESULTS))
	$(BIN)/hebbx tables $(PAPER_SPECS) --profile $(PROFILE) --results $(RESULTS) \
		--out results/tables/$(PROFILE) $(if $(STORED_ONLY),--skip-unstored)
	$(BIN)/hebbx figures paper --profile $(PROFILE) --results $(RESULTS) \
		--out results/figures/$(PROFILE) $(if $(filter ci,$(PROFILE)),--trial-s 60)

lint: $(CORE_STAMP)
	$(BIN)/ruff check hebbx tests benchmarks
	$(BIN)/ruff format --check hebbx tests benchmarks

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
