"""One way to write a file so that no reader ever sees it half-written.

Write to a temporary name beside the target (starting with "." so pyarrow.dataset, pandas and
DuckDB globs skip it), flush and fsync, rename over the target, fsync the directory. Used by
the store, checkpoints and tables alike. The file gets the mode a plain ``open()`` would give
(0o666 less the umask), not mkstemp's private 0o600, so a group-shared store stays readable.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO


def fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):  # some filesystems cannot fsync a directory
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def current_umask() -> int:
    """The process umask, read without changing it (os.umask can only set it, which races
    with other threads creating files)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """A binary file handle to write ``path`` through: a temp file that is fsynced and
    renamed onto ``path`` when the block ends, or removed if it raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def atomic_write(path: str | os.PathLike[str], write: Callable[[BinaryIO], object]) -> None:
    """Call write(binary file handle) into a temp file, then move it onto `path`."""
    with atomic_file(path) as fh:
        write(fh)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


@contextlib.contextmanager
def staged_dir(target: str | os.PathLike[str]) -> Iterator[Path]:
    """A folder to write a set of files into that appear in ``target`` together when the
    block ends, or not at all if it raises (a command refused half-way writes nothing).
    The stage is a dot-folder beside the nearest existing ancestor of ``target`` (one
    filesystem: the files are renamed, not copied); ``target`` is made only at the end."""
    target = Path(target)
    anchor = target.parent
    while not anchor.exists() and anchor != anchor.parent:
        anchor = anchor.parent
    stage = Path(tempfile.mkdtemp(prefix=".hebbx-stage-", dir=anchor))
    try:
        yield stage
        for path in sorted(stage.rglob("*")):
            if path.is_file():
                dest = target / path.relative_to(stage)
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(path, dest)
                fsync_dir(dest.parent)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
