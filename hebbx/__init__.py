"""hebbx: reproduce and extend "Emergent Heterogeneous Swarm Control Through Hebbian Learning".

The public API (hebbx.faces.api; README "Python API"): Store, run, plan, best, retest, preset,
analyse, evolve, SpecError. They load on first use, so `import hebbx` (every worker process,
`hebbx --help`) stays cheap.

The CMA-ES module is hebbx.core.cmaes (its checkpoints of older names load: OLD_PATHS).
"""

__version__ = "0.1.0"

# Before anything loads numpy, torch or numba: their CPU kernels pinned (hebbx.core.kernels).
from hebbx.core import kernels as _kernels  # noqa: E402

_kernels.apply()

__all__ = ["SpecError", "Store", "analyse", "best", "evolve", "plan", "preset", "retest", "run"]

_HOME = {
    "Store": "hebbx.store",
    "SpecError": "hebbx.spec",
    **{
        name: "hebbx.faces.api"
        for name in ("analyse", "best", "evolve", "plan", "preset", "retest", "run")
    },
}


def __getattr__(name: str):
    if name in _HOME:
        import importlib

        return getattr(importlib.import_module(_HOME[name]), name)
    raise AttributeError(f"module 'hebbx' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
