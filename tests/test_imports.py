"""No import circle in hebbx: the module-level import graph is acyclic, and every module
imports first in a fresh interpreter, in either order."""

import ast
import subprocess
import sys
from pathlib import Path

import hebbx

ROOT = Path(hebbx.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _top_level_imports(name: str, path: Path, known: set[str]) -> set[str]:
    """hebbx modules that importing ``name`` imports at once (statements at module level,
    in try/if blocks too, not inside functions)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    todo = list(ast.parse(path.read_text()).body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.If | ast.Try):
            todo.extend(node.body + node.orelse + getattr(node, "finalbody", []))
            todo.extend(h for handler in getattr(node, "handlers", []) for h in handler.body)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1]
                    + ([base] if base else [])
                )
            for alias in node.names:  # a submodule, else a name that base must define
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in known else base)
    deps = set()
    for dep in found & known:
        deps.add(dep)
        # importing a.b.c runs the packages above it first, unless they contain the importer
        parts = dep.split(".")
        for i in range(2, len(parts)):
            parent = ".".join(parts[:i])
            if not name.startswith(parent + "."):
                deps.add(parent)
    deps.discard(name)
    return deps


def test_the_module_level_import_graph_has_no_cycle():
    modules = _modules()
    graph = {n: _top_level_imports(n, p, set(modules)) for n, p in modules.items()}
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                cycle = path[path.index(dep) :] + [dep]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep, [*path, dep])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])


def test_every_module_imports_in_a_fresh_interpreter_in_either_order():
    names = sorted(_modules())
    for order in (names, names[::-1]):
        code = f"import importlib\nfor n in {order!r}:\n    importlib.import_module(n)\n"
        subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT.parent)


def test_spec_and_tasks_import_first_each_alone():
    # the old circle: spec -> tasks -> marl_task -> spec
    for name in (
        "hebbx.spec",
        "hebbx.tasks.marl_task",
        "hebbx.tasks.retest_task",
        "hebbx.tasks.evolve_task",
        "hebbx.spec.plan",
        "hebbx.api",
    ):
        subprocess.run([sys.executable, "-c", f"import {name}"], check=True, cwd=ROOT.parent)


def test_planning_a_swarm_spec_imports_neither_numba_nor_scipy(tmp_path):
    """Checking controller and world tables needs their option lists, not the compiled
    kernels: `hebbx plan` of the evolution spec runs without numba (nor scipy, cma)."""
    spec = ROOT.parent / "experiments" / "evolution.toml"
    code = (
        "import sys\n"
        "from hebbx.cli import app\n"
        f"sys.argv = ['hebbx', 'plan', {str(spec)!r}, '--profile', 'ci', "
        f"'--results', {str(tmp_path / 'results')!r}]\n"
        "try:\n"
        "    app()\n"
        "except SystemExit as exc:\n"
        "    assert not exc.code, exc.code\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'scipy', 'cma'))\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path)


# The pipeline's layers, lowest first: a module imports (at module level) only from its own
# layer or those below it. The root package `hebbx` is exempt: it is a lazy namespace that
# every import of a submodule runs first anyway.
LAYERS = {
    "science": (  # the simulator, controllers, learning: knows nothing of specs or stores
        "hebbx.sim",
        "hebbx.control",
        "hebbx.cmaes",
        "hebbx.marl",
        "hebbx.seeding",
        "hebbx._fastmath",
        "hebbx._jit",
        "hebbx._simd",
        "hebbx.budget",
        "hebbx.methods",
        "hebbx.switching",
        "hebbx.atomic",
    ),
    "pipeline": (  # specs to jobs, jobs through the runner into the store
        "hebbx.spec",
        "hebbx.tasks",
        "hebbx.runner",
        "hebbx.store",
        "hebbx.store_check",
        "hebbx.store_damage",
        "hebbx.experiments",
        "hebbx.progress",
        "hebbx.slim",
        "hebbx.genomes",
        "hebbx.adhoc",
    ),
    "analysis": (  # stored rows to tests and tables
        "hebbx.stats",
        "hebbx.tables",
        "hebbx.experiment_tables",
        "hebbx.claims",
        "hebbx.report",
        "hebbx.study",
        "hebbx.analysis",
    ),
    "faces": ("hebbx.api", "hebbx.cli", "hebbx.figures", "hebbx.bench", "hebbx.bench_phases"),
}


def _layer(module: str) -> int | None:
    """The index of the module's layer (the longest matching prefix), None if unassigned."""
    best, rank = "", None
    for i, prefixes in enumerate(LAYERS.values()):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > len(best):
                best, rank = p, i
    return rank


def test_every_module_has_a_layer():
    missing = [m for m in _modules() if m != "hebbx" and _layer(m) is None]
    assert not missing, f"give these modules a layer in LAYERS: {missing}"


def test_imports_flow_down_the_layers():
    modules = _modules()
    names = list(LAYERS)
    upward = []
    for name, path in modules.items():
        if name == "hebbx":
            continue
        for dep in _top_level_imports(name, path, set(modules)):
            if dep != "hebbx" and _layer(dep) > _layer(name):
                upward.append(
                    f"{name} ({names[_layer(name)]}) imports {dep} ({names[_layer(dep)]})"
                )
    assert not upward, "imports against the layer order: " + "; ".join(sorted(upward))
