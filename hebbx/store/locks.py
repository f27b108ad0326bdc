"""Job locks: an flock()ed locks/<job_id>.lock per running job (dropped by the kernel when
its holder dies, touched by it as a heartbeat, taken over once stale), and the one
compaction lock of a store."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import socket
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from hebbx.core.atomic import current_umask


@dataclass(eq=False)
class JobLock:
    """An exclusive flock on locks/<job_id>.lock; the kernel drops it if the holder dies.
    The holder touches the file (``touch``) to show it is alive; see Store.try_lock."""

    path: Path
    fd: int
    took_over: str | None = None  # whose stale lock this replaced, if it did

    def touch(self) -> None:
        if self.fd >= 0:
            try:
                os.utime(self.fd)
            except OSError:  # a heartbeat is best effort
                pass

    def release(self) -> None:
        if self.fd >= 0:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = -1


class JobLocks:
    """Store mixin: taking, taking over, dropping and listing job locks."""

    def try_lock(
        self, experiment: str, profile: str, job_id: str, stale_s: float | None = None
    ) -> JobLock | None:
        """Take the job's lock without waiting; None when another process holds it.

        With ``stale_s``, a lock whose file has not been touched for that long (its holder
        is stopped, frozen, or died on a host whose locks outlive it) is taken over."""
        path = self.exp_dir(experiment, profile) / "locks" / f"{job_id}.lock"
        path.parent.mkdir(parents=True, exist_ok=True)
        # Lock files are never unlinked: removing one while another process opens it would
        # let two processes lock different inodes under the same name. A take-over renames
        # a new, locked file over it, so a lock counts only if its inode is still the name's.
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                return None if stale_s is None else self._take_over(path, stale_s)
            if _names(fd, path):
                break
            os.close(fd)  # taken over meanwhile: try the new file
        _write_holder(fd)
        return JobLock(path, fd)

    def _take_over(self, path: Path, stale_s: float) -> JobLock | None:
        # One take-over at a time per folder, so two runners cannot both replace one lock.
        mutex = os.open(path.parent / ".takeover", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        try:
            fcntl.flock(mutex, fcntl.LOCK_EX)
            try:
                age = time.time() - path.stat().st_mtime
                holder = path.read_text(errors="replace").strip() or "an unknown process"
            except FileNotFoundError:
                return None
            if age <= stale_s:
                return None
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a new file: no one else has it
            os.fchmod(fd, 0o666 & ~current_umask())
            _write_holder(fd)
            os.replace(tmp, path)
            return JobLock(
                path, fd, took_over=f"pid/host {holder} (no sign of life for {age:.0f} s)"
            )
        finally:
            os.close(mutex)

    def _drop_lock(self, experiment: str, profile: str, job_id: str) -> None:
        """Remove a stored job's lock file, so that locks/ does not grow with the store.
        Only while holding it, and only if it is still the file the name points to: a
        runner that opened it before the unlink finds, once it holds it, that the name is
        no longer its file (try_lock checks) and makes a new one."""
        path = self.exp_dir(experiment, profile) / "locks" / f"{job_id}.lock"
        try:
            fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
        except OSError:
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if _names(fd, path):
                path.unlink()
        except OSError:
            pass  # held: someone is at it; leave it
        finally:
            os.close(fd)

    def running(self, experiment: str, profile: str) -> set[str]:
        """Job ids whose lock some process holds right now."""
        locks = self.exp_dir(experiment, profile) / "locks"
        held = set()
        for path in locks.glob("*.lock") if locks.is_dir() else []:
            fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
                fcntl.flock(fd, fcntl.LOCK_UN)
            except OSError:
                held.add(path.stem)
            finally:
                os.close(fd)
        return held


def _names(fd: int, path: Path) -> bool:
    try:
        return os.fstat(fd).st_ino == os.stat(path).st_ino
    except FileNotFoundError:
        return False


def _write_holder(fd: int) -> None:
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)


@contextlib.contextmanager
def try_flock(path: Path) -> Iterator[bool]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            yield False
            return
        yield True
    finally:
        os.close(fd)
