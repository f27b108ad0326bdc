"""The commit a job's metadata records: the code the process loaded, and "+dirty" only for
changes to the package itself."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import hebbx

PACKAGE = Path(hebbx.__file__).resolve().parent
ASK = "import hebbx.runner as r; print(r.git_commit())"
# asks, commits a change, asks again in the same process
ASK_TWICE = """
import subprocess, hebbx.runner as r
first = r.git_commit()
open("README.md", "a").write("more\\n")
who = ["-c", "user.name=t", "-c", "user.email=t@t"]
subprocess.run(["git", *who, "commit", "-qam", "b"], check=True)
print(first, r.git_commit())
"""


def _git(repo: Path, *args: str) -> str:
    cmd = ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args]
    return subprocess.run(cmd, cwd=repo, check=True, capture_output=True, text=True).stdout


def _python(repo: Path, code: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=repo,
        env={"PYTHONPATH": str(repo), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=True,
    )
    return done.stdout.strip()


def _repo(tmp_path: Path) -> Path:
    repo = tmp_path / "repo"
    shutil.copytree(PACKAGE, repo / "hebbx", ignore=shutil.ignore_patterns("__pycache__"))
    (repo / "README.md").write_text("hebbx\n")
    _git(repo, "init", "-q")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-qm", "a")
    return repo


def test_one_process_keeps_the_commit_it_started_with(tmp_path):
    repo = _repo(tmp_path)
    head = _git(repo, "rev-parse", "HEAD").strip()
    first, second = _python(repo, ASK_TWICE).split()
    assert first == second == head
    assert _git(repo, "rev-parse", "HEAD").strip() != head  # a commit did land meanwhile


def test_dirty_means_the_package_changed_not_the_results_or_readme(tmp_path):
    repo = _repo(tmp_path)
    head = _git(repo, "rev-parse", "HEAD").strip()
    (repo / "README.md").write_text("edited\n")
    assert _python(repo, ASK) == head
    with (repo / "hebbx" / "runner" / "versions.py").open("a") as fh:
        fh.write("# edited\n")
    assert _python(repo, ASK) == head + "+dirty"
