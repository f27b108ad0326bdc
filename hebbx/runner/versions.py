"""What made the records: the versions, the commit and the host that every metadata row
of a run carries (RunOptions-independent; computed once per run)."""

from __future__ import annotations

import functools
import importlib.metadata
import os
import platform
import socket
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

import hebbx
from hebbx.store import SCHEMA_VERSION


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


@functools.cache
def git_commit() -> str | None:
    """The commit of the hebbx code this process runs: HEAD when first asked, so a `hebbx
    run` of several specs records one commit even when commits land while it runs (its code
    was loaded at the start); "+dirty" when the package's own files differ from it (a
    changed store under results/ or README does not count)."""
    where = Path(hebbx.__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10
        )
        if head.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
            cwd=where,
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def provenance() -> dict[str, Any]:
    """What made the records: versions, commit, host. Computed once per run."""
    return {
        "hebbx_version": hebbx.__version__,
        "git_commit": git_commit(),
        "python_version": platform.python_version(),
        "numpy_version": np.__version__,
        "cma_version": _version("cma"),
        "pettingzoo_version": _version("pettingzoo"),
        "torch_version": _version("torch"),
        "pyarrow_version": pa.__version__,
        "host": socket.gethostname(),
        "runner_pid": os.getpid(),
        "schema_version": SCHEMA_VERSION,
    }
