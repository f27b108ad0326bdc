"""`hebbx export` streams: each table is written batch by batch, and the files hold exactly
the rows a plain reading of the store gives (committed jobs of the plan, in job id order,
each job's rows in order), from per-job files and compacted parts mixed."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import hebbx.store.export
from hebbx.cli import app
from hebbx.store import Store, part_name
from hebbx.store.damage import DamagedData
from tests.test_compaction import stored


def mixed_store(tmp_path: Path) -> tuple[Store, list[str]]:
    """12 jobs in parts of 5, two of them stored again since as per-job files (newer, so
    they win over their part's rows), one of those with a different number of rows."""
    _spec, plan, store = stored(tmp_path)
    assert store.compact("normals", "default", part_jobs=5).jobs == 12
    records = store.records("normals", "default")
    for k, job in enumerate([plan.jobs[3], plan.jobs[8]]):
        meta = dict(records[job.id])
        meta["start"] = meta["end"] = datetime.now(UTC)
        rows = {"rep": list(range(k + 1)), "fitness": [42.0 + i for i in range(k + 1)]}
        store.commit("normals", "default", job.id, {"trials": pa.table(rows)}, meta, job.labels)
    store.flush_index("normals", "default")
    base = store.exp_dir("normals", "default")
    assert len(list((base / "trials").glob("part-*.parquet"))) == 3
    assert len(list((base / "trials").glob("[!p]*.parquet"))) == 2
    return Store(store.root), [j.id for j in plan.jobs]


def reference(store: Store, table: str, jobs: list[str]) -> pa.Table:
    """Job by job in job id order, read with pyarrow: a job's per-job file when its
    metadata file says ok, else the latest part whose metadata lists it."""
    base = store.exp_dir("normals", "default")
    parts = sorted((base / "metadata").glob("part-*.parquet"), reverse=True)
    pieces = []
    for job in sorted(jobs):
        loose = base / "metadata" / f"{job}.parquet"
        if loose.is_file():
            meta = pq.read_table(loose)
            source = base / table / f"{job}.parquet"
        else:
            for part in parts:
                meta = pq.read_table(part)
                meta = meta.filter(pa.compute.equal(meta["job_id"], job))
                if meta.num_rows:
                    source = base / table / part.name
                    break
        assert meta["status"].to_pylist() == ["ok"]
        if table == "metadata":
            pieces.append(meta)
            continue
        rows = pq.read_table(source)
        pieces.append(rows.filter(pa.compute.equal(rows["job_id"], job)))
    return pa.concat_tables(pieces)


def as_csv(table: pa.Table) -> bytes:
    for i, f in enumerate(table.schema):
        if pa.types.is_list(f.type):
            text = [None if v is None else json.dumps(v) for v in table.column(i).to_pylist()]
            table = table.set_column(i, f.name, pa.array(text, pa.string()))
    sink = pa.BufferOutputStream()
    pacsv.write_csv(table, sink)
    return sink.getvalue().to_pybytes()


@pytest.mark.parametrize("batch_jobs", [1, 2, 5, 1000])
def test_export_writes_the_rows_of_a_job_by_job_reading_in_batches(tmp_path, batch_jobs):
    store, jobs = mixed_store(tmp_path)
    for table in ("trials", "metadata"):
        want = reference(store, table, jobs)
        for fmt in ("parquet", "csv"):
            path = tmp_path / "out" / f"{table}.{fmt}"
            rows = store.export_table("normals", "default", table, path, fmt, batch_jobs)
            assert rows == want.num_rows
            if fmt == "parquet":
                got = pq.read_table(path)
                assert got.schema == want.schema
                assert got.equals(want)
                assert got.equals(store.read_table("normals", "default", table))
            else:
                assert path.read_bytes() == as_csv(want)
        assert not list((tmp_path / "out").glob(".*"))


def test_the_cli_exports_every_format_and_table(tmp_path):
    store, jobs = mixed_store(tmp_path)
    for fmt in ("parquet", "csv"):
        out = CliRunner().invoke(
            app,
            ["export", "normals", "--results", str(store.root), "-f", fmt, "--out", str(tmp_path)],
        )
        assert out.exit_code == 0, out.output
        for table in ("trials", "metadata"):
            want = reference(store, table, jobs)
            assert f"{table}.{fmt}: {want.num_rows} rows" in out.output
            path = tmp_path / f"{table}.{fmt}"
            if fmt == "csv":
                assert path.read_bytes() == as_csv(want)
            else:
                assert pq.read_table(path).equals(want)


def test_an_export_stopped_midway_leaves_no_file_and_keeps_the_old_one(tmp_path, monkeypatch):
    store, _jobs = mixed_store(tmp_path)
    path = tmp_path / "trials.parquet"
    path.write_bytes(b"the previous export")
    calls = []
    real = hebbx.store.export._conform

    def crash(table, schema):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(table, schema)

    monkeypatch.setattr(hebbx.store.export, "_conform", crash)
    with pytest.raises(KeyboardInterrupt):
        store.export_table("normals", "default", "trials", path, "parquet", batch_jobs=2)
    assert path.read_bytes() == b"the previous export"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_a_damaged_part_is_reported_and_left_out_as_read_table_does(tmp_path):
    store, jobs = mixed_store(tmp_path)
    base = store.exp_dir("normals", "default")
    damaged = base / "trials" / part_name(2)
    data = bytearray(damaged.read_bytes())
    data[len(data) // 3 : len(data) // 3 + 64] = bytes(64)  # inside the pages, footer intact
    damaged.write_bytes(bytes(data))
    before = sorted(p.name for p in tmp_path.iterdir())
    plain = Store(store.root, skip_damaged=True).read_table("normals", "default", "trials")
    path = tmp_path / "trials.parquet"
    with pytest.raises(DamagedData) as refused:
        Store(store.root).export_table("normals", "default", "trials", path, batch_jobs=2)
    assert [d.path for d in refused.value.damage] == [damaged]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    streamed = Store(store.root, skip_damaged=True)
    assert streamed.export_table("normals", "default", "trials", path, batch_jobs=2)
    assert pq.read_table(path).equals(plain)
    assert any(part_name(2) in p for p in streamed.problems)


def test_a_part_not_in_job_id_order_is_read_whole_to_the_same_rows(tmp_path):
    store, jobs = mixed_store(tmp_path)
    part = store.exp_dir("normals", "default") / "trials" / part_name(1)
    rows = pq.read_table(part)
    order = sorted(range(rows.num_rows), key=lambda i: rows["job_id"][i].as_py(), reverse=True)
    pq.write_table(rows.take(pa.array(order)), part)  # as a hand-made part might be
    with pytest.raises(hebbx.store.UnsortedExport):
        store._table_stream("normals", "default", "trials", 2, ())
    path = tmp_path / "trials.parquet"
    assert store.export_table("normals", "default", "trials", path, batch_jobs=2)
    assert pq.read_table(path).equals(store.read_table("normals", "default", "trials"))
