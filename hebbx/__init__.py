"""hebbx: reproduce and extend "Emergent Heterogeneous Swarm Control Through Hebbian Learning".

The public API (hebbx.api; README "Python API"): Store, run, plan, best, retest, preset,
analyse, evolve, SpecError. They load on first use, so `import hebbx` (every worker process,
`hebbx --help`) stays cheap.

`hebbx.evolve` is also the CMA-ES module (hebbx/evolve.py): importing a submodule sets the
package attribute of its name, so the module itself is callable and calls hebbx.api.evolve.
"""

__version__ = "0.1.0"

__all__ = ["SpecError", "Store", "analyse", "best", "evolve", "plan", "preset", "retest", "run"]

_HOME = {
    "Store": "hebbx.store",
    "SpecError": "hebbx.spec",
    "evolve": None,  # the callable module hebbx.evolve
    **{name: "hebbx.api" for name in ("analyse", "best", "plan", "preset", "retest", "run")},
}


def __getattr__(name: str):
    if name in _HOME:
        import importlib

        if _HOME[name] is None:
            return importlib.import_module(f"hebbx.{name}")
        return getattr(importlib.import_module(_HOME[name]), name)
    raise AttributeError(f"module 'hebbx' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
