"""Compaction: stored jobs' per-job files moved into parts (metadata/part-N.parquet commits
<table>/part-N.parquet), with every job readable exactly once whatever state a crash leaves,
per-job stores (layout 1, as main wrote them) and mixtures read alike, damaged parts
reported, moved aside and rerun."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

import pyarrow as pa
import pyarrow.dataset as ds
import pytest
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.runner import RunOptions, run_plan
from hebbx.spec import build_plan, load_spec
from hebbx.store import LAYOUT_FILE, LAYOUT_VERSION, Store, StoreError, part_name
from hebbx.store.damage import DamagedData

NORMALS = """
[experiment]
name = "normals"
kind = "normal"
seed = 9
plugins = ["tests.fake_tasks"]

[settings]
n = 5
means = {A = 0.0, B = 0.6, C = 0.1}
shift = {c1 = 0.0, c2 = 1.0}

[matrix]
method = ["A", "B", "C"]
condition = ["c1", "c2"]
run = 2

[[analysis]]
name = "normal_table"
table = "trials"
value = "fitness"
method = "method"
condition = "condition"
reference = "B"
"""
REPO = Path(__file__).resolve().parents[1]  # on PYTHONPATH: tests.fake_tasks importable


def stored(tmp_path: Path, compact_every: int = 0):
    tmp_path.mkdir(parents=True, exist_ok=True)
    spec = tmp_path / "normals.toml"
    spec.write_text(NORMALS)
    plan = build_plan(load_spec(spec))
    store = Store(tmp_path / "results")
    assert run_plan(plan, store, RunOptions(workers=0, compact_every=compact_every)).ok
    return spec, plan, Store(store.root)


def snapshot(store: Store) -> dict:
    """What every reader sees: metadata rows, completed ids, each job's trial rows."""
    trials = store.read_table("normals", "default", "trials")
    rows: dict[str, list] = {}
    for row in trials.to_pylist():
        rows.setdefault(row["job_id"], []).append(row)
    meta = store.metadata("normals", "default")
    return {
        "meta": sorted(json.dumps(r, default=str) for r in meta.to_pylist()),
        "done": sorted(store.completed("normals", "default")),
        "trials": rows,
    }


def files(base: Path, folder: str) -> list[str]:
    return sorted(p.name for p in (base / folder).glob("*.parquet"))


def test_compaction_moves_jobs_into_parts_and_every_reader_sees_the_same(tmp_path):
    _spec, plan, store = stored(tmp_path)
    before = snapshot(store)
    base = store.exp_dir("normals", "default")
    result = store.compact("normals", "default", part_jobs=5, batch_jobs=2)
    assert result.jobs == 12 and result.parts == [part_name(1), part_name(2), part_name(3)]
    assert files(base, "metadata") == result.parts
    assert files(base, "trials") == result.parts
    assert json.loads((base / LAYOUT_FILE).read_text())["layout"] == LAYOUT_VERSION
    assert not list(base.rglob(".*.tmp"))
    assert not list((base / "locks").glob("*.lock"))  # stored jobs' lock files go too
    assert snapshot(Store(store.root)) == before
    # a glob over the folders (pyarrow, DuckDB, polars) sees each job once
    glob = ds.dataset(str(base / "trials"), format="parquet").to_table()
    assert glob.num_rows == sum(len(v) for v in before["trials"].values())
    assert sorted(set(glob["job_id"].to_pylist())) == sorted(j.id for j in plan.jobs)
    assert ds.dataset(str(base / "metadata"), format="parquet").count_rows() == 12
    # nothing left to compact; a no-op run runs nothing
    assert store.compact("normals", "default").jobs == 0
    summary = run_plan(plan, Store(store.root), RunOptions(workers=0))
    assert summary.already == 12 and summary.completed == 0


def test_a_per_job_store_and_a_mixture_read_alike_and_a_per_job_file_wins(tmp_path):
    spec, plan, store = stored(tmp_path)  # per-job files only, no layout file: layout 1
    base = store.exp_dir("normals", "default")
    assert not (base / LAYOUT_FILE).exists()
    before = snapshot(store)
    runner = CliRunner()
    out = runner.invoke(app, ["plan", str(spec), "--results", str(store.root)])
    assert out.exit_code == 0 and "12 jobs: 12 stored" in out.output
    store.compact("normals", "default")
    # rerun two jobs (as a stopped runner taken over would): their per-job files are newer
    job = plan.jobs[3]
    meta = dict(store.records("normals", "default")[job.id])
    meta["start"] = meta["end"] = datetime.now(UTC)  # a rerun: its own times
    store.commit(
        "normals",
        "default",
        job.id,
        {"trials": pa.table({"rep": [0], "fitness": [42.0]})},
        meta,
        job.labels,
    )
    mixed = snapshot(Store(store.root))
    assert mixed["done"] == before["done"]
    assert [r["fitness"] for r in mixed["trials"][job.id]] == [42.0]  # once, the new rows
    for other in plan.jobs:
        if other.id != job.id:
            assert mixed["trials"][other.id] == before["trials"][other.id]
    out = runner.invoke(app, ["plan", str(spec), "--results", str(store.root)])
    assert "12 jobs: 12 stored" in out.output
    # compacting again: the per-job file goes into a new part that wins over the old one
    assert store.compact("normals", "default").jobs == 1
    assert snapshot(Store(store.root)) == mixed


def test_a_layout_from_a_newer_hebbx_is_refused(tmp_path):
    _spec, _plan, store = stored(tmp_path)
    (store.exp_dir("normals", "default") / LAYOUT_FILE).write_text('{"layout": 99}')
    with pytest.raises(StoreError, match="newer hebbx"):
        Store(store.root).completed("normals", "default")


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ('{"layout": 99}', "newer hebbx"),
        ('{"layout": "2"}', "must be a whole number >= 1, not '2'"),
        ('{"layout": [2]}', "must be a whole number >= 1, not [2]"),
        ('{"layout": true}', "must be a whole number >= 1, not True"),
        ('{"about": "no version"}', "must be a whole number >= 1, not None"),
        ("[2]", "must be a whole number >= 1, not None"),
        ("{not json", "unreadable"),
    ],
)
def test_check_and_the_store_refuse_the_same_layout_files(tmp_path, text, problem):
    from hebbx.store.check import check_store

    _spec, _plan, store = stored(tmp_path)
    path = store.exp_dir("normals", "default") / LAYOUT_FILE
    path.write_text(text)
    with pytest.raises(StoreError, match=re.escape(problem)):
        Store(store.root).completed("normals", "default")
    (checked,) = check_store(store.root).folders
    assert [(d.path, problem in d.problem) for d in checked.damaged] == [(path, True)]


def test_check_and_the_store_accept_the_layouts_this_hebbx_reads(tmp_path):
    from hebbx.store.check import check_store

    _spec, _plan, store = stored(tmp_path)
    for text in ('{"layout": 1}', '{"layout": 2, "about": "parts"}'):
        (store.exp_dir("normals", "default") / LAYOUT_FILE).write_text(text)
        assert len(Store(store.root).completed("normals", "default")) == 12
        (checked,) = check_store(store.root).folders
        assert checked.damaged == []


STEPS = ["batch", "tables", "committed", "metadata removed", "table removed"]
KILL = """
import os, signal, sys
from hebbx.store import Store
seen = {{}}
def step(what):
    seen[what] = seen.get(what, 0) + 1
    if what == {what!r} and seen[what] == {nth}:
        os.kill(os.getpid(), signal.SIGKILL)
Store(sys.argv[1]).compact("normals", "default", part_jobs=5, batch_jobs=2, step=step)
"""


@pytest.mark.parametrize(
    "what,nth",
    [
        ("batch", 1),
        ("tables", 2),
        ("committed", 1),
        ("metadata removed", 3),
        ("table removed", 2),
        ("table removed", 12),
    ],
)
def test_a_compaction_killed_at_any_step_leaves_every_job_readable_exactly_once(
    tmp_path, what, nth
):
    _spec, plan, store = stored(tmp_path)
    before = snapshot(store)
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run(
        [sys.executable, "-c", KILL.format(what=what, nth=nth), str(store.root)],
        env=env,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert snapshot(Store(store.root)) == before  # hebbx readers: each job once, same rows
    assert run_plan(plan, Store(store.root), RunOptions(workers=0)).completed == 0
    # the next compaction finishes the work and tidies what the killed one left
    Store(store.root).compact("normals", "default")
    base = store.exp_dir("normals", "default")
    assert all(n.startswith("part-") for n in files(base, "metadata") + files(base, "trials"))
    assert snapshot(Store(store.root)) == before
    glob = ds.dataset(str(base / "trials"), format="parquet").to_table()
    assert glob.num_rows == sum(len(v) for v in before["trials"].values())
    assert not list(base.rglob(".*.tmp"))


def test_a_damaged_part_is_reported_moved_aside_whole_and_its_jobs_rerun(tmp_path):
    _spec, plan, store = stored(tmp_path)
    before = snapshot(store)
    store.compact("normals", "default", part_jobs=6)
    base = store.exp_dir("normals", "default")
    bad = base / "trials" / part_name(2)
    data = bytearray(bad.read_bytes())
    bad.write_bytes(bytes(data[: len(data) // 2]))  # truncated
    with pytest.raises(DamagedData) as refused:
        Store(store.root).completed("normals", "default")
    (damage,) = refused.value.damage
    assert damage.path == bad and len(damage.jobs) == 6  # the part's jobs
    reader = Store(store.root, skip_damaged=True)
    assert len(reader.completed("normals", "default")) == 6
    assert any(str(bad) in p and "unreadable" in p for p in reader.problems)
    summary = run_plan(plan, Store(store.root), RunOptions(workers=0, compact_every=0))
    assert summary.completed == 6 and summary.already == 6
    assert (base / "corrupt" / "trials" / part_name(2)).is_file()
    assert (base / "corrupt" / "metadata" / part_name(2)).is_file()
    assert snapshot(Store(store.root))["trials"] == before["trials"]
    # the next part number skips the one moved aside
    assert Store(store.root).compact("normals", "default").parts == [part_name(3)]


def test_bit_flips_inside_a_part_are_found_by_run_verify(tmp_path):
    _spec, plan, store = stored(tmp_path)
    before = snapshot(store)
    store.compact("normals", "default")
    part = store.exp_dir("normals", "default") / "trials" / part_name(1)
    data = bytearray(part.read_bytes())
    for i in range(8, 72):  # inside the first data page; the footer is intact
        data[i] ^= 0xFF
    part.write_bytes(bytes(data))
    with pytest.raises(DamagedData, match="part-000001.parquet: unreadable"):
        Store(store.root).read_table("normals", "default", "trials")
    reader = Store(store.root, skip_damaged=True)
    assert reader.read_table("normals", "default", "trials") is None
    assert any("unreadable" in p for p in reader.problems)
    summary = run_plan(plan, Store(store.root), RunOptions(workers=0, verify=True))
    assert summary.completed == 12
    assert snapshot(Store(store.root))["trials"] == before["trials"]


def test_the_runner_compacts_as_it_goes_and_the_cli_reads_it(tmp_path):
    spec, plan, store = stored(tmp_path, compact_every=4)
    base = store.exp_dir("normals", "default")
    assert files(base, "metadata") == [part_name(1), part_name(2), part_name(3)]
    runner = CliRunner()
    out = runner.invoke(app, ["ls", "--results", str(store.root)])
    assert out.exit_code == 0 and "12" in out.output
    out = runner.invoke(app, ["ls", "normals", "--results", str(store.root)])
    assert out.output.count("stored") == 12
    out = runner.invoke(app, ["stats", "normals", "--results", str(store.root)])
    assert out.exit_code == 0, out.output
    reference = stored(tmp_path / "per-job")[2]
    ref = runner.invoke(app, ["stats", "normals", "--results", str(reference.root)])
    assert out.output == ref.output
    out = runner.invoke(app, ["compact", "--results", str(store.root)])
    assert out.exit_code == 0 and "nothing to compact" in out.output
    out = runner.invoke(app, ["run", str(spec), "--results", str(store.root), "-q"])
    assert out.exit_code == 0


def test_a_read_whose_files_keep_moving_fails_instead_of_returning_part(tmp_path, monkeypatch):
    """Files that vanish on every attempt (a compaction that never lets go): the read raises
    StoreBusy; it does not return the rows it happened to find."""
    from hebbx.store import StoreBusy

    _spec, _plan, store = stored(tmp_path)
    assert store.read_table("normals", "default", "trials").num_rows > 0
    # every per-job trials file "moved meanwhile": the reader looks again, each time
    monkeypatch.setattr(Store, "_lost_files", lambda self, *args: False)
    with pytest.raises(StoreBusy, match="normals/default/trials: its files moved"):
        Store(store.root).read_table("normals", "default", "trials")
    monkeypatch.undo()
    # every per-job metadata file vanished while it was read
    loose_rows = Store._loose_rows
    monkeypatch.setattr(
        Store, "_loose_rows", lambda self, *args: (loose_rows(self, *args)[0], True)
    )
    with pytest.raises(StoreBusy, match="normals/default/metadata: its files moved"):
        Store(store.root).completed("normals", "default")
