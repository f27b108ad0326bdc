"""The one compile setting of hebbx's kernels, and where their compiled code is cached.

error_model="numpy" drops Python's zero-division checks (a branch in every division that
stops LLVM from vectorising the loops); fastmath "contract" only allows fused multiply-adds,
keeping IEEE semantics for inf and nan (Hebbian weights are unbounded by design).

Numba checks a cached function against its own file only, but a kernel's compiled code
also holds every function it calls (network.py inside kernel.py's step) and the module
constants it read. Edit network.py alone, or check out a commit that changes only it, and
numba would keep running the old network inside the cached kernel. So the cache lives in a
folder named by a hash of every source that compiled code is built from: any change there
starts a fresh cache (a day unused, a folder is removed). numba has one cache setting per
process, so other cached numba code in a process that imports hebbx's kernels is cached
there too, under its own path.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from functools import partial
from pathlib import Path

import numba
from numba import njit

PACKAGE = Path(__file__).resolve().parent.parent  # the hebbx package
# Everything numba compiles, or whose module constants compiled code freezes (paths under
# PACKAGE).
COMPILED_SOURCES = (
    "core/_jit.py",
    "core/_fastmath.py",
    "core/_simd.py",
    "faces/bench_phases.py",
    "control",
    "sim",
)
CACHE_PREFIX = "numba-"
UNUSED_S = 24 * 3600


def sources_key(root: Path = PACKAGE) -> str:
    """A hash of the compiled sources under root: their paths and contents."""
    digest = hashlib.sha256()
    for entry in COMPILED_SOURCES:
        path = root / entry
        for source in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            digest.update(source.relative_to(root).as_posix().encode() + b"\0")
            digest.update(source.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def _cache_dir() -> Path:
    """The folder for this version's compiled code: under the user's NUMBA_CACHE_DIR when
    set, else in the package's __pycache__, else (a read-only install) in the user's cache
    folder. Folders are content-addressed, so one is reused whenever its sources come back;
    a folder no hebbx process has used for a day is removed (another checkout's process may
    still be compiling into a recent one)."""
    folder = CACHE_PREFIX + sources_key()
    if numba.config.CACHE_DIR:
        base = Path(numba.config.CACHE_DIR)
    else:
        base = PACKAGE / "__pycache__"
        if not os.access(base if base.exists() else PACKAGE, os.W_OK):
            base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "hebbx"
    current = base / folder
    try:
        current.mkdir(parents=True, exist_ok=True)
        os.utime(current)  # marks it in use
        for old in base.glob(CACHE_PREFIX + "*"):
            if old != current and time.time() - old.stat().st_mtime > UNUSED_S:
                shutil.rmtree(old, ignore_errors=True)
    except OSError:
        pass  # numba then finds its own place, as it would without hebbx's folder
    return current


numba.config.CACHE_DIR = str(_cache_dir())

jit = partial(njit, cache=True, error_model="numpy", fastmath={"contract"})
