"""The last bad inputs a new user's campaign found, each run as that user runs it (the real
`hebbx` in a subprocess): one line, exit code 2, nothing written; and output that is piped
or partial says everything it has."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.cli.test_bad_input import snapshot
from tests.conftest import REPO, hebbx_cli

SIM = ["--reps", "1", "--trial-s", "1", "--swarm-size", "2"]


def variant(place: Path, spec: str, name: str, *changes: tuple[str, str]) -> str:
    """A copy of one of the small store's specs, named ``name``, with text replaced."""
    text = (place / spec).read_text()
    for old, new in changes:
        assert old in text
        text = text.replace(old, new)
    (place / name).write_text(text)
    return name


def test_the_dask_backend_without_its_extra_is_one_line_naming_the_extra(small_store):
    before = snapshot(small_store)
    # the install a user has without the `dist` extra: `import distributed` fails
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; sys.modules['distributed'] = None; from hebbx.cli import app; app()",
            "run",
            "evolution.toml",
            "--backend",
            "dask",
            "--results",
            "fresh",
        ],
        cwd=small_store,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [
        "--backend dask: dask.distributed is not installed (pip install 'hebbx[dist]')"
    ]
    assert snapshot(small_store) == before


@pytest.mark.parametrize(
    "name, content, problem",
    [
        ("EMPTY.npy", b"", "EMPTY.npy: not a .npy genome file (No data left in file)"),
        ("EMPTY.json", b"", "EMPTY.json: Expecting value"),
        ("EMPTY.parquet", b"", "EMPTY.parquet: "),
    ],
)
def test_a_zero_byte_genome_file_is_one_line(tmp_path, name, content, problem):
    (tmp_path / name).write_bytes(content)
    before = snapshot(tmp_path)
    done = hebbx_cli(tmp_path, "simulate", name, "--controller", "hebbian", *SIM)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.splitlines()
    assert line.startswith(problem) and "Aborted" not in done.stderr + done.stdout
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("source", ["best:evolution", "run:evolution/1"])
def test_a_reference_without_its_method_label_is_refused_with_the_labels_it_could_mean(
    small_store, source
):
    before = snapshot(small_store)
    done = hebbx_cli(small_store, "simulate", source, *SIM)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.splitlines()
    mode = source.partition(":")[0]
    run = "/1" if mode == "run" else ""
    assert line.endswith(
        "names no label, and the experiment's jobs differ in controller: name the one meant "
        f"({mode}:evolution/hebbian{run}, {mode}:evolution/baseline{run})"
    ), line
    assert snapshot(small_store) == before


def test_a_reference_without_a_label_to_an_experiment_of_one_method_is_its_best(small_store):
    """One method: nothing to choose between, so the label may be left out."""
    one = variant(
        small_store,
        "evolution.toml",
        "one.toml",
        ('name = "evolution"', 'name = "one"'),
        ('controller = ["hebbian", "baseline"]', 'controller = ["hebbian"]'),
    )
    assert hebbx_cli(small_store, "run", one, "-j", "0", "-q").returncode == 0
    done = hebbx_cli(small_store, "simulate", "best:one", *SIM)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("hebbian in circular")


LONG_EXPERIMENT = "an_experiment_whose_name_is_long_enough_to_be_cut"
LONG_PROFILE = "a-profile-as-long"


def test_ls_and_plan_print_whole_names_when_piped(small_store):
    results = small_store / "results"
    shutil.copytree(results / "evolution" / "default", results / LONG_EXPERIMENT / LONG_PROFILE)
    listed = hebbx_cli(small_store, "ls")
    assert listed.returncode == 0, listed.stderr
    row = next(ln for ln in listed.stdout.splitlines() if LONG_EXPERIMENT in ln)
    assert LONG_PROFILE in row and "…" not in listed.stdout  # what `hebbx ls | grep` finds
    label = "a_controller_label_long_enough_that_eighty_columns_cut_it"
    spec = variant(
        small_store,
        "evolution.toml",
        "long.toml",
        ('name = "evolution"', 'name = "long"'),
        ('"baseline"]', f'{{kind = "baseline", label = "{label}"}}]'),
    )
    planned = hebbx_cli(small_store, "plan", spec)
    assert planned.returncode == 0, planned.stderr
    assert sum(label in ln for ln in planned.stdout.splitlines()) == 2  # its two runs
    assert "…" not in planned.stdout


def test_stats_of_a_partly_run_study_prints_its_tables_and_names_what_is_missing(small_store):
    spec = variant(
        small_store,
        "scalability.toml",
        "study.toml",
        (
            '"best:evolution/baseline"]',
            '"best:evolution/baseline", {ref = "best:evolution_single/hebbian", '
            'label = "hebbian_1"}]',
        ),
    )
    before = snapshot(small_store)
    done = hebbx_cli(small_store, "stats", spec)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert any(ln.startswith("│ Hebbian ") for ln in lines)
    assert any(ln.startswith("│ Baseline ") for ln in lines)
    assert not any("Hebbian-1" in ln or "hebbian_1" in ln for ln in lines if ln.startswith("│"))
    (note,) = [ln for ln in lines if "unresolved" in ln]
    assert note.startswith(
        "note: scalability[default]: 2 jobs left out, their reference unresolved: "
        "reference 'best:evolution_single/hebbian' (profile 'default', store results): "
        "experiment 'evolution_single' has no results"
    ), note
    assert snapshot(small_store) == before


def test_stats_of_a_study_none_of_whose_references_resolve_says_which(small_store):
    spec = variant(
        small_store, "scalability.toml", "none.toml", ("best:evolution/", "best:evolution_single/")
    )
    done = hebbx_cli(small_store, "stats", spec)
    assert done.returncode == 2
    (line,) = done.stderr.splitlines()
    assert line.startswith("none.toml: matrix.controller[0]: reference 'best:evolution_single/")
