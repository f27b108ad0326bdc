"""The analysis layer: stored rows to tables, tests and reports, on top of the statistics
(hebbx.stats). The weight dynamics of one trial (weights), the Markdown and LaTeX tables
(tables), each experiment's analyses from its stored results (experiment_tables), the
paper's claims checked (claims), the paper-vs-hebbx report (report) and the reproduction
study (study). It reads the store and never runs jobs.

This package also answers to the old module hebbx.analysis (the weight dynamics, now
hebbx/analysis/weights.py): its names load from there on first use, so
`from hebbx.analysis import weight_histograms` works as before.
"""


def __getattr__(name: str):
    if not name.startswith("__") and name != "weights":
        import importlib

        weights = importlib.import_module("hebbx.analysis.weights")
        if hasattr(weights, name):
            return getattr(weights, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
