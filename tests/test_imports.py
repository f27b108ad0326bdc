"""No import circle in hebbx: the module-level import graph is acyclic, and every module
imports first in a fresh interpreter, in either order."""

import ast
import importlib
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
        "hebbx.faces.api",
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
        "hebbx.marl",
        "hebbx.core",
    ),
    "pipeline": (  # specs to jobs, jobs through the runner into the store
        "hebbx.spec",
        "hebbx.tasks",
        "hebbx.runner",
        "hebbx.store",
        "hebbx.pipeline",
    ),
    "analysis": (  # stored rows to tests and tables
        "hebbx.stats",
        "hebbx.analysis",
    ),
    "faces": ("hebbx.faces", "hebbx.cli", "hebbx.figures"),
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
        # what importing it runs at once, and every import in its functions too (run later,
        # but a dependency all the same)
        later = _all_imports(path) & set(modules)
        for dep in _top_level_imports(name, path, set(modules)) | later:
            if dep != "hebbx" and _layer(dep) > _layer(name):
                upward.append(
                    f"{name} ({names[_layer(name)]}) imports {dep} ({names[_layer(dep)]})"
                )
    assert not upward, "imports against the layer order: " + "; ".join(sorted(upward))


def _all_imports(path: Path) -> set[str]:
    """Every module named by an import anywhere in the file (function bodies too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
    return found


def test_the_package_root_holds_no_module_but_itself():
    """No alias modules beside the packages (an old checkpoint's class paths are mapped by
    the checkpoint reader, hebbx.core.cmaes.OLD_PATHS)."""
    loose = sorted(n for n, p in _modules().items() if p.parent == ROOT and n != "hebbx")
    assert loose == [], loose


def test_every_class_carries_its_own_module():
    """Tracebacks and pickles name the file a class is defined in."""
    wrong = []
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "__module__" for t in node.targets
            ):
                wrong.append(f"{name}:{node.lineno}")
            if (
                isinstance(node, ast.Attribute)
                and node.attr == "__module__"
                and isinstance(getattr(node, "ctx", None), ast.Store)
            ):
                wrong.append(f"{name}:{node.lineno}")
    assert not wrong, f"classes named after another module: {wrong}"


def test_the_old_weight_dynamics_module_names_still_load():
    import hebbx.analysis
    from hebbx.analysis import weights

    public = [n for n in vars(weights) if not n.startswith("__")]
    assert public and all(getattr(hebbx.analysis, n) is getattr(weights, n) for n in public)
    from hebbx.analysis import across_robot_std, tables  # an old name, and a submodule

    assert across_robot_std is weights.across_robot_std
    assert tables.__name__ == "hebbx.analysis.tables"


def test_the_public_names_stay_where_they_were():
    from hebbx.faces import api

    for name in hebbx.__all__:
        assert getattr(hebbx, name) is getattr(importlib.import_module(hebbx._HOME[name]), name)
    assert hebbx.run is api.run and hebbx.Store is importlib.import_module("hebbx.store").Store
