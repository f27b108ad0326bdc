"""benchmarks/verify_store.py re-runs stored jobs from their metadata rows: a faithful store
(slimmed too) verifies, a stored number changed by one bit does not."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.store import Store

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "verify_store.py"


def _verify(results: Path, *which: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            str(SCRIPT),
            str(results),
            "evolution",
            "default",
            *(which or ("--sample", "4")),
        ],
        capture_output=True,
        text=True,
    )


def _run(tmp_path: Path, spec_text: str, *extra: str) -> Path:
    spec = tmp_path / "evolution.toml"
    spec.write_text(spec_text)
    results = tmp_path / "results"
    runner = CliRunner()
    res = runner.invoke(app, ["run", str(spec), "--results", str(results), "-j", "1"])
    assert res.exit_code == 0, res.output
    if extra:
        res = runner.invoke(app, ["compact", *extra, "--results", str(results)])
        assert res.exit_code == 0, res.output
    return results


def test_a_slimmed_store_verifies(tmp_path, tiny_evolution_spec):
    results = _run(tmp_path, tiny_evolution_spec, "--slim")
    done = _verify(results)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "4 of 4 identical" in done.stdout


def test_one_changed_bit_is_found(tmp_path, tiny_evolution_spec):
    results = _run(tmp_path, tiny_evolution_spec)
    store = Store(results)
    job = sorted(store.metadata("evolution", "default").column("job_id").to_pylist())[0]
    path = store.table_path("evolution", "default", "generations", job)
    table = pq.read_table(path)
    best = table.column("best").to_numpy().copy()
    best[-1] = np.nextafter(best[-1], np.inf)
    index = table.column_names.index("best")
    pq.write_table(table.set_column(index, "best", pa.array(best)), path)
    done = _verify(results)
    assert done.returncode == 1
    assert "3 of 4 identical" in done.stdout
    line = next(x for x in done.stdout.splitlines() if x.startswith(job))
    assert line.endswith("DIFFERS: generations.best")


def test_chosen_jobs_are_the_ones_verified(tmp_path, tiny_evolution_spec):
    results = _run(tmp_path, tiny_evolution_spec)
    store = Store(results)
    jobs = sorted(store.metadata("evolution", "default").column("job_id").to_pylist())
    chosen = _verify(results, "--job", jobs[1], "--job", jobs[3])
    assert chosen.returncode == 0, chosen.stdout + chosen.stderr
    verified = [x.split()[0] for x in chosen.stdout.splitlines() if x.split()[0] in jobs]
    assert verified == [jobs[1], jobs[3]] and "2 of 2 identical" in chosen.stdout
    unknown = _verify(results, "--job", "0" * 20)
    assert unknown.returncode == 2 and "no stored ok job" in unknown.stderr
