"""The README's Python API example, taken from README.md itself and run as a newcomer runs it:
saved as a script in a fresh folder. Without its `if __name__ == "__main__":` guard, or fed
on standard input, `hebbx.run` stops with one line saying why, and no job is recorded."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hebbx.runner import MAIN_REIMPORT_HINT
from tests.conftest import REPO

GUARD = 'if __name__ == "__main__":\n    main()\n'


@pytest.fixture(scope="module")
def example() -> str:
    text = (REPO / "README.md").read_text()
    section = text[text.index("## Python API") :]
    block = re.search(r"```python\n(.*?)```", section, re.S)
    assert block is not None, "README.md: no ```python block under ## Python API"
    assert block.group(1).endswith(GUARD)
    return block.group(1)


def python(cwd: Path, *args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.run(
        [sys.executable, *args],
        cwd=cwd,
        input=stdin,
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )


def test_the_readme_example_runs_as_a_script_in_a_fresh_folder(tmp_path, example):
    (tmp_path / "example.py").write_text(example)
    done = python(tmp_path, "example.py")
    assert done.returncode == 0, done.stderr
    out = done.stdout.splitlines()
    assert out[0] == "tiny {'stored': 4, 'failed': 0, 'pending': 0, 'waiting': 0} 0"
    assert "| tiny\\_best | all |" in out and any(ln.startswith("| Hebbian |") for ln in out)
    assert out[-1].endswith(
        " results/adhoc/evolve/hebbian-circular-s0-g2-p4-n5-t10/generations.parquet"
    )
    assert (tmp_path / out[-1].split()[-1]).is_file()


def test_without_its_guard_the_example_stops_in_one_line_and_records_no_job(tmp_path, example):
    (tmp_path / "example.py").write_text(example.replace(GUARD, "main()\n"))
    done = python(tmp_path, "example.py")
    assert done.returncode == 1
    assert (
        done.stderr.splitlines()[-1] == f"hebbx.runner.errors.PoolUnavailable: {MAIN_REIMPORT_HINT}"
    )
    assert done.stderr.count("Traceback") == 1  # the script's own, not one per worker
    assert "bootstrapping phase" not in done.stderr
    assert not list((tmp_path / "results").rglob("metadata/*.parquet"))  # no failed job


def test_fed_on_standard_input_it_stops_before_writing_anything(tmp_path, example):
    done = python(tmp_path, "-", stdin=example)
    assert done.returncode == 1
    last = done.stderr.splitlines()[-1]
    assert (
        last.startswith("hebbx.runner.errors.PoolUnavailable: worker processes: ")
        and ("<stdin> is not a file (a program read from standard input?): save it as a script")
        in last
    ), last
    assert done.stderr.count("Traceback") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]  # the example's own
