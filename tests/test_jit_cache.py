"""Compiled code is cached per version of the compiled sources: a changed callee in another
file must not leave its caller's cached machine code in use (numba alone checks only the
caller's own file)."""

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import hebbx
from hebbx.core._jit import sources_key

PACKAGE = Path(hebbx.__file__).resolve().parent

# A cached function in a file of its own that calls fast_tanh from the package: numba
# stamps only this file, which never changes below.
PROBE = textwrap.dedent(
    """
    import numba
    from hebbx.core._fastmath import fast_tanh
    from hebbx.core._jit import jit

    @jit()
    def probe(x):
        return fast_tanh(x)

    print(probe(0.5), sum(probe.stats.cache_hits.values()), numba.config.CACHE_DIR)
    """
)


def _copy_package(tmp_path):
    root = tmp_path / "src"
    shutil.copytree(PACKAGE, root / "hebbx", ignore=shutil.ignore_patterns("__pycache__"))
    (root / "probe.py").write_text(PROBE)
    return root


def _run_probe(root):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(root)
    out = subprocess.run(
        [sys.executable, str(root / "probe.py")],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    value, hits, cache_dir = float(out[0]), int(out[1]), out[2]
    return value, hits, cache_dir


def test_a_changed_callee_is_recompiled_not_served_from_the_cache(tmp_path):
    root = _copy_package(tmp_path)
    value, hits, first_dir = _run_probe(root)
    assert hits == 0
    assert abs(value - 0.46211715726000974) < 1e-15  # math.tanh(0.5)
    again, hits, same_dir = _run_probe(root)
    assert (again, same_dir) == (value, first_dir) and hits == 1  # from the cache
    fastmath = root / "hebbx" / "core" / "_fastmath.py"
    src = fastmath.read_text()
    edited = src.replace(
        "    return math.copysign(t, v)\n", "    return math.copysign(t, v) + 1.0\n"
    )
    assert edited != src
    fastmath.write_text(edited)
    changed, hits, new_dir = _run_probe(root)
    assert hits == 0
    assert changed == value + 1.0  # the edited tanh runs, not the cached old one
    assert new_dir != first_dir


def test_the_key_follows_every_compiled_source_and_nothing_else(tmp_path):
    root = _copy_package(tmp_path) / "hebbx"
    key = sources_key(root)
    assert sources_key(root) == key
    (root / "cli" / "__init__.py").write_text("# not compiled\n")
    assert sources_key(root) == key
    for source in [
        "core/_simd.py",
        "core/_fastmath.py",
        "core/_jit.py",
        "faces/bench_phases.py",
        "control/network.py",
        "sim/kernel.py",
        "sim/maps.py",
    ]:
        path = root / source
        original = path.read_bytes()
        path.write_bytes(original + b"\n")
        assert sources_key(root) != key, source
        path.write_bytes(original)
        assert sources_key(root) == key
