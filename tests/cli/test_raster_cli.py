"""Raster worlds through the real command line: a bad light-map file is one line naming
it, exit code 2, nothing written; the example arena of docs/ runs through `run`, `stats`,
`figures maps` and re-runs bit for bit (benchmarks/verify_store.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from PIL import Image

from tests.tasks.test_raster_jobs import SPEC

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "docs" / "examples" / "two_lights.toml"
HEBBX = [sys.executable, "-c", "from hebbx.cli import app; app()"]


def hebbx(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*HEBBX, *args], cwd=cwd, capture_output=True, text=True)


def _write_bad(folder: Path) -> None:
    np.save(folder / "cube.npy", np.zeros((4, 4, 2)))
    np.save(folder / "wide.npy", np.zeros((4, 5)))
    nan = np.full((4, 4), 9.0)
    nan[1, 2] = np.nan
    np.save(folder / "nan.npy", nan)
    np.save(folder / "bright.npy", np.full((4, 4), 256.0))
    np.save(folder / "dark.npy", np.full((4, 4), -0.5))
    np.save(folder / "objects.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    (folder / "text.png").write_text("not an image\n")
    Image.fromarray(np.zeros((4, 4, 3), dtype=np.uint8)).save(folder / "colour.png")
    scipy.io.savemat(folder / "other.mat", {"J": np.zeros((4, 4))})
    (folder / "junk.mat").write_bytes(b"\x00" * 200)
    np.savetxt(folder / "map.txt", np.zeros((4, 4)))
    np.save(folder / "good.npy", np.zeros((4, 4)))


BAD = {
    "a 3-D array": ("cube.npy", "", "a 3-D array (4 x 4 x 2); a light map is 2-D"),
    "not square": ("wide.npy", "", "is 4 x 5 (rows x columns): a map that is not square needs"),
    "a NaN": ("nan.npy", "", "1 values are NaN or infinite"),
    "above 255": ("bright.npy", "", "values outside 0..255 (from 256 to 256)"),
    "below 0": ("dark.npy", "", "values outside 0..255 (from -0.5 to -0.5)"),
    "pickled objects": ("objects.npy", "", "holds Python objects, not numbers"),
    "not an image": ("text.png", "", "not a PNG image"),
    "a colour image": ("colour.png", "", "not a grayscale image (mode RGB)"),
    "no variable I": ("other.mat", "", "no variable 'I' (has: J)"),
    "not a .mat file": ("junk.mat", "", "not a MATLAB .mat file"),
    "an unknown format": ("map.txt", "", "not a light map file (known: .mat, .npy, .png)"),
    "missing": ("gone.npy", "", "no such file"),
    "changed since pinned": (
        "good.npy",
        f', light_sha256 = "{"0" * 64}"',
        "the file changed since it was pinned",
    ),
}


@pytest.fixture(scope="module")
def bad_place(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("bad")
    _write_bad(folder)
    return folder


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_light_map_file_is_one_line_and_exit_2(bad_place, case):
    name, extra, message = BAD[case]
    spec = bad_place / f"{case.replace(' ', '_')}.toml"
    spec.write_text(SPEC.format(path=name, extra=extra))
    for command in ("plan", "run"):
        results = bad_place / f"results-{spec.stem}"
        done = hebbx(command, str(spec), "--results", str(results), cwd=bad_place)
        assert done.returncode == 2, done.stdout + done.stderr
        assert done.stdout == ""
        lines = done.stderr.splitlines()
        assert len(lines) == 1, done.stderr
        assert str(bad_place / name) in lines[0] and message in lines[0]
        assert not results.exists()  # nothing written


def test_the_example_arena_runs_through_run_stats_and_figures_maps(tmp_path):
    results, figures = tmp_path / "results", tmp_path / "figures"
    run = hebbx("run", str(EXAMPLE), "--profile", "ci", "--results", str(results), cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "2 ok, 0 failed" in run.stdout + run.stderr
    stats = hebbx("stats", str(EXAMPLE), "--profile", "ci", "--results", str(results), cwd=tmp_path)
    assert stats.returncode == 0, stats.stderr
    assert "Two lights: best fitness per run" in stats.stdout
    drawn = hebbx("figures", "maps", str(EXAMPLE), "--out", str(figures), cwd=tmp_path)
    assert drawn.returncode == 0, drawn.stderr
    assert (figures / "light_maps_two_lights.png").stat().st_size > 0
    verify = subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "verify_store.py"),
            str(results),
            "two_lights",
            "ci",
            "--sample",
            "1",
        ],
        capture_output=True,
        text=True,
    )
    assert verify.returncode == 0 and "1 of 1 identical" in verify.stdout, verify.stdout


def test_the_example_array_is_what_its_script_makes():
    sys.path.insert(0, str(EXAMPLE.parent))
    try:
        from make_two_lights import two_lights
    finally:
        sys.path.pop(0)
    np.testing.assert_array_equal(np.load(EXAMPLE.with_name("two_lights.npy")), two_lights())
