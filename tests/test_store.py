"""The parquet store: atomic commits, readers, corrupt files, locks."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.store import METADATA_SCHEMA, Store
from hebbx.store.damage import DamagedData


def _manifest(ids: list[str]) -> dict:
    return {
        "experiment": "exp",
        "profile": "ci",
        "kind": "fake",
        "axes": [{"name": "run", "labels": [str(i) for i in range(len(ids))], "replicate": True}],
        "analysis": [],
        "jobs": [
            {"id": j, "index": i, "position": [i], "point": {"run": str(i)}, "config": {}}
            for i, j in enumerate(ids)
        ],
    }


def _filled(tmp_path: Path, n: int = 3) -> tuple[Store, list[str]]:
    store = Store(tmp_path / "results")
    ids = [f"job{i:02d}" for i in range(n)]
    store.write_plan("exp", "ci", _manifest(ids))
    for i, job in enumerate(ids):
        table = pa.table(
            {
                "x": pa.array([i, i + 10], pa.int64()),
                "genome": pa.array([[float(i), 0.5], [1.0, 2.0]], pa.list_(pa.float64())),
            }
        )
        store.commit(
            "exp", "ci", job, {"samples": table}, {"kind": "fake", "wall_s": 0.1}, {"run": str(i)}
        )
    return store, ids


def test_commit_writes_one_file_per_job_per_table_and_a_metadata_row(tmp_path):
    store, ids = _filled(tmp_path)
    base = tmp_path / "results" / "exp" / "ci"
    assert sorted(p.name for p in (base / "samples").iterdir()) == [f"{j}.parquet" for j in ids]
    assert sorted(p.name for p in (base / "metadata").iterdir()) == [f"{j}.parquet" for j in ids]
    assert not list(base.rglob(".*"))  # no temporary files left behind
    meta = pq.read_table(base / "metadata" / "job01.parquet")
    assert meta.schema.equals(METADATA_SCHEMA)
    row = meta.to_pylist()[0]
    assert row["status"] == "ok" and row["tables"] == ["samples"]
    assert json.loads(row["rows"]) == {"samples": 2}


def test_plain_pyarrow_reads_the_store_without_hebbx(tmp_path):
    _filled(tmp_path)
    table = ds.dataset(tmp_path / "results" / "exp" / "ci" / "samples", format="parquet").to_table()
    assert table.num_rows == 6
    assert table.schema.field("genome").type == pa.list_(pa.float64())
    rows = sorted(
        zip(
            table["job_id"].to_pylist(),
            table["run"].to_pylist(),
            table["x"].to_pylist(),
            strict=True,
        )
    )
    assert rows == sorted((f"job{i:02d}", str(i), x) for i in range(3) for x in (i, i + 10))


def test_read_table_returns_committed_jobs_only(tmp_path):
    store, ids = _filled(tmp_path)
    # a table file whose metadata never got written (a crash between the two writes)
    orphan = pa.table(
        {"x": pa.array([99], pa.int64()), "genome": pa.array([[9.0]], pa.list_(pa.float64()))}
    )
    path = store.table_path("exp", "ci", "samples", "orphan")
    pq.write_table(orphan.add_column(0, "job_id", pa.array(["orphan"])), path)
    table = store.read_table("exp", "ci", "samples")
    assert sorted(set(table["job_id"].to_pylist())) == ids
    assert 99 not in table["x"].to_pylist()
    assert store.read_table("exp", "ci", "samples", job_ids=["job01"])["x"].to_pylist() == [1, 11]


def test_read_table_of_some_columns_in_per_job_files_and_parts(tmp_path):
    store, ids = _filled(tmp_path, n=6)
    store.compact("exp", "ci", part_jobs=2, min_jobs=4)
    assert len(list((tmp_path / "results" / "exp" / "ci" / "metadata").glob("part-*"))) == 3
    store.commit("exp", "ci", ids[0], {"samples": pa.table({"x": [5]})}, {"kind": "k"}, {})
    full = store.read_table("exp", "ci", "samples")
    some = store.read_table("exp", "ci", "samples", columns=["x", "nosuch"])
    assert some.column_names == ["job_id", "x"]
    assert some.to_pylist() == full.select(["job_id", "x"]).to_pylist()
    loose = store.read_table("exp", "ci", "samples", columns=["x"], ordered=False)
    assert sorted(map(tuple, map(dict.values, loose.to_pylist()))) == sorted(
        map(tuple, map(dict.values, some.to_pylist()))
    )


def test_failed_job_is_recorded_but_not_completed(tmp_path):
    store, ids = _filled(tmp_path)
    store.record_failure("exp", "ci", "job99", {"kind": "fake", "error": "Traceback ...boom"})
    records = store.records("exp", "ci")
    assert records["job99"]["status"] == "failed"
    assert records["job99"]["error"].endswith("boom")
    assert set(store.completed("exp", "ci")) == set(ids)


def test_a_truncated_table_file_is_refused_unless_damage_is_skipped(tmp_path):
    store, ids = _filled(tmp_path)
    bad = store.table_path("exp", "ci", "samples", "job01")
    bad.write_bytes(bad.read_bytes()[:40])
    with pytest.raises(DamagedData) as refused:
        store.read_table("exp", "ci", "samples")
    assert [d.path for d in refused.value.damage] == [bad]
    assert refused.value.damage[0].jobs == ("job01",)
    (line,) = refused.value.lines
    assert line.startswith(f"{bad}: unreadable (") and line.endswith("--verify")
    lenient = Store(store.root, skip_damaged=True)
    table = lenient.read_table("exp", "ci", "samples")
    assert sorted(set(table["job_id"].to_pylist())) == ["job00", "job02"]
    assert any(str(bad) in p and "unreadable" in p for p in lenient.problems)
    assert [d.jobs for d in lenient.damaged] == [("job01",)]
    # the export command says so on stderr and, with --skip-damaged, writes the good rows
    result = CliRunner().invoke(
        app,
        [
            "export",
            "exp",
            "-p",
            "ci",
            "--results",
            str(tmp_path / "results"),
            "--out",
            str(tmp_path / "x"),
            "--skip-damaged",
        ],
    )
    assert result.exit_code == 0, result.output
    assert f"warning: {bad}: unreadable" in result.output
    csv_lines = (tmp_path / "x" / "samples.csv").read_text().strip().splitlines()
    assert len(csv_lines) == 1 + 4


def test_a_table_file_deleted_under_its_metadata_row_is_missing_not_passed_over(tmp_path):
    store, ids = _filled(tmp_path)
    store.table_path("exp", "ci", "samples", "job02").unlink()
    with pytest.raises(DamagedData) as refused:
        Store(store.root).read_table("exp", "ci", "samples")
    (damage,) = refused.value.damage
    assert damage.problem == "missing" and damage.jobs == ("job02",)
    lenient = Store(store.root, skip_damaged=True)
    assert set(lenient.read_table("exp", "ci", "samples")["job_id"].to_pylist()) == {
        "job00",
        "job01",
    }


def test_run_time_check_moves_a_corrupt_file_aside_so_the_job_reruns(tmp_path):
    store, ids = _filled(tmp_path)
    bad = store.table_path("exp", "ci", "samples", "job02")
    bad.write_bytes(b"not parquet at all")
    assert set(store.completed("exp", "ci", quarantine=True)) == {"job00", "job01"}
    assert not bad.exists()
    moved = tmp_path / "results" / "exp" / "ci" / "corrupt" / "samples" / "job02.parquet"
    assert moved.read_bytes() == b"not parquet at all"


def test_truncated_metadata_file_is_refused_or_with_skip_damaged_its_job_counts_as_missing(
    tmp_path,
):
    store, ids = _filled(tmp_path)
    meta = tmp_path / "results" / "exp" / "ci" / "metadata" / "job00.parquet"
    meta.write_bytes(meta.read_bytes()[:-30])
    for read in (
        lambda s: s.completed("exp", "ci"),
        lambda s: s.metadata("exp", "ci"),
        lambda s: s.records("exp", "ci"),
        lambda s: s.read_table("exp", "ci", "samples"),
    ):
        with pytest.raises(DamagedData) as refused:
            read(Store(store.root))
        assert [(d.path, d.jobs) for d in refused.value.damage] == [(meta, ("job00",))]
    lenient = Store(store.root, skip_damaged=True)
    assert set(lenient.completed("exp", "ci")) == {"job01", "job02"}
    assert any(str(meta) in p for p in lenient.problems)
    assert lenient.read_table("exp", "ci", "samples").num_rows == 4
    # the runner's own reads never refuse: they are how the job gets rerun
    assert set(Store(store.root).completed("exp", "ci", quarantine=True)) == {"job01", "job02"}


LOCK_HOLDER = """
import sys, time
from hebbx.store import Store
lock = Store(sys.argv[1]).try_lock("exp", "ci", "job00")
print("held" if lock else "busy", flush=True)
time.sleep(60)
"""


def test_a_job_lock_excludes_other_processes_until_the_holder_dies(tmp_path):
    store = Store(tmp_path / "results")
    holder = subprocess.Popen(
        [sys.executable, "-c", LOCK_HOLDER, str(store.root)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        assert store.try_lock("exp", "ci", "job00") is None
        assert store.running("exp", "ci") == {"job00"}
        other = store.try_lock("exp", "ci", "job01")
        assert other is not None
        other.release()
    finally:
        holder.kill()
        holder.wait()
    for _ in range(50):  # the kernel drops a dead process's flock
        lock = store.try_lock("exp", "ci", "job00")
        if lock is not None:
            break
        time.sleep(0.05)
    assert lock is not None
    assert store.running("exp", "ci") == {"job00"}  # we hold it now
    lock.release()
    assert store.running("exp", "ci") == set()


def test_experiments_lists_only_planned_folders(tmp_path):
    store, _ = _filled(tmp_path)
    (tmp_path / "results" / "tables" / "ci").mkdir(parents=True)
    (tmp_path / "results" / "stray" / "ci").mkdir(parents=True)
    assert store.experiments() == [("exp", "ci")]


def test_the_metadata_index_is_only_a_cache(tmp_path):
    store, ids = _filled(tmp_path)
    store.record_failure("exp", "ci", "job03", {"kind": "fake", "error": "boom"})
    store.refresh_index("exp", "ci")
    base = tmp_path / "results" / "exp" / "ci"
    index = [*base.glob("metadata-index.parquet"), *base.glob(".metadata-index/seg-*.parquet")]
    assert sum(pq.read_table(p).num_rows for p in index) == 4
    # a job rewritten after the index was made: its file wins
    store.commit(
        "exp",
        "ci",
        "job03",
        {"samples": pa.table({"x": pa.array([7])})},
        {"kind": "fake"},
        {"run": "3"},
    )
    assert store.records("exp", "ci")["job03"]["status"] == "ok"
    # a job gone from metadata/ is gone, whatever the index says
    (tmp_path / "results" / "exp" / "ci" / "metadata" / "job00.parquet").unlink()
    assert sorted(store.records("exp", "ci")) == ["job01", "job02", "job03"]
    # a damaged index is ignored
    for path in index:
        path.write_bytes(b"garbage")
    assert sorted(store.completed("exp", "ci")) == ["job01", "job02", "job03"]
    # no reader of the metadata folder sees the index
    assert ds.dataset(tmp_path / "results" / "exp" / "ci" / "metadata").count_rows() == 3


def test_jobs_of_an_earlier_spec_version_stay_out_unless_asked_for(tmp_path):
    store, ids = _filled(tmp_path)
    old = pa.table(
        {"x": pa.array([-1], pa.int64()), "genome": pa.array([[0.0]], pa.list_(pa.float64()))}
    )
    store.commit("exp", "ci", "oldjob", {"samples": old}, {"kind": "fake"}, {"run": "0"})
    current = store.read_table("exp", "ci", "samples")
    assert sorted(set(current["job_id"].to_pylist())) == ids
    everything = store.read_table("exp", "ci", "samples", all_jobs=True)
    assert sorted(set(everything["job_id"].to_pylist())) == sorted([*ids, "oldjob"])
    assert store.read_table("exp", "ci", "metadata").num_rows == 3
    listing = CliRunner().invoke(
        app, ["ls", "--results", str(tmp_path / "results")], env={"COLUMNS": "200"}
    )
    row = next(ln for ln in listing.output.splitlines() if ln.startswith("│ exp "))
    assert [c.strip() for c in row.split("│")[1:-1]][-1] == "1"  # stored, not planned


def _metadata_files_read(monkeypatch) -> list[str]:
    """The per-job metadata files a Store opens from now on (the index spares the rest)."""
    opened: list[str] = []
    real = Store._read_files

    def counting(self, files, *args, **kwargs):
        opened.extend(f.name for f in files if f.parent.name == "metadata")
        return real(self, files, *args, **kwargs)

    monkeypatch.setattr(Store, "_read_files", counting)
    return opened


def test_commits_are_appended_to_the_index_and_nothing_is_rewritten(tmp_path, monkeypatch):
    import hebbx.store.index

    monkeypatch.setattr(hebbx.store.index, "INDEX_FLUSH", 4)
    store, ids = _filled(tmp_path, n=10)  # 10 commits: two segments of 4, 2 rows pending
    base = tmp_path / "results" / "exp" / "ci"
    segments = sorted((base / ".metadata-index").glob("seg-*.parquet"))
    assert [pq.read_table(p).num_rows for p in segments] == [4, 4]
    assert not (base / "metadata-index.parquet").exists()
    opened = _metadata_files_read(monkeypatch)
    assert sorted(Store(store.root).records("exp", "ci")) == ids
    assert sorted(opened) == ["job08.parquet", "job09.parquet"]  # not in a segment yet
    store.refresh_index("exp", "ci")  # the pending rows go out as a third segment
    before = {p.name: p.stat().st_ino for p in (base / ".metadata-index").iterdir()}
    assert len(before) == 3 and not (base / "metadata-index.parquet").exists()
    opened.clear()
    assert sorted(Store(store.root).records("exp", "ci")) == ids
    assert opened == []
    # a file written by another writer is appended as one more segment, the rest untouched
    other = Store(store.root)
    other.record_failure("exp", "ci", "job10", {"kind": "fake", "error": "boom"})
    other._appended.clear()  # as if that writer was killed before writing its segment
    store.refresh_index("exp", "ci")
    after = {p.name: p.stat().st_ino for p in (base / ".metadata-index").iterdir()}
    assert after.items() >= before.items() and len(after) == 4
    opened.clear()
    assert Store(store.root).records("exp", "ci")["job10"]["status"] == "failed"
    assert opened == []


def test_a_compacted_store_folds_its_index_into_the_current_files(tmp_path, monkeypatch):
    import hebbx.store.index

    monkeypatch.setattr(hebbx.store.index, "INDEX_FLUSH", 4)
    store, ids = _filled(tmp_path, n=10)
    store.refresh_index("exp", "ci")
    store.compact("exp", "ci")
    store.record_failure("exp", "ci", "job10", {"kind": "fake", "error": "boom"})
    store.refresh_index("exp", "ci")  # 10 rows stale (compacted), 1 current: folded
    base = tmp_path / "results" / "exp" / "ci"
    assert not list((base / ".metadata-index").glob("seg-*"))
    assert pq.read_table(base / "metadata-index.parquet")["job_id"].to_pylist() == ["job10"]
    # a crash while folding left a segment beside the folded file: each job read once
    dup = base / ".metadata-index" / "seg-0.parquet"
    dup.write_bytes((base / "metadata-index.parquet").read_bytes())
    opened = _metadata_files_read(monkeypatch)
    records = Store(store.root).records("exp", "ci")
    assert sorted(records) == [*ids, "job10"] and opened == []
    assert Store(store.root).metadata("exp", "ci").num_rows == 11


def test_plan_unchanged_by_digest_and_by_content(tmp_path):
    """plan_unchanged trusts plan-digest.json only while it describes plan.json; a
    plan.json written by anything else is compared in full (and the digest then noted)."""
    store = Store(tmp_path / "results")
    job = {"id": "a", "index": 0, "position": [0], "point": {"run": "0"}, "config": {"x": 1.5}}
    manifest = {"experiment": "e", "jobs": [job]}
    assert not store.plan_unchanged("e", "default", manifest)  # no plan yet
    store.write_plan("e", "default", manifest)
    digest = store.exp_dir("e", "default") / "plan-digest.json"
    assert digest.is_file()
    assert store.plan_unchanged("e", "default", manifest)
    assert store.plan_unchanged("e", "default", json.loads(json.dumps(manifest)))
    changed = {"experiment": "e", "jobs": [dict(job, id="b", config={"x": 2.5})]}
    assert not store.plan_unchanged("e", "default", changed)
    # another writer (an older hebbx) rewrites plan.json: the digest no longer applies
    plan = store.exp_dir("e", "default") / "plan.json"
    plan.write_text(json.dumps(changed))
    assert not store.plan_unchanged("e", "default", manifest)
    assert store.plan_unchanged("e", "default", changed)  # by content, then remembered
    assert json.loads(digest.read_text())["plan"][1] == plan.stat().st_size
    assert Store(tmp_path / "results").plan_unchanged("e", "default", changed)
    digest.write_text("garbage")
    assert store.plan_unchanged("e", "default", changed)
    assert not store.plan_unchanged("e", "default", manifest)


def test_plan_digest_changes_with_anything_in_a_job(tmp_path):
    from hebbx.store import manifest_digest

    axes = [{"name": "m", "labels": ["A", "B"], "replicate": False}]
    jobs = [
        {"id": "a", "index": 0, "position": [0], "point": {"m": "A"}, "config": {"x": 1}},
        {"id": "b", "index": 1, "position": [1], "point": {"m": "B"}, "config": {"x": 2}},
    ]
    manifest = {"experiment": "e", "axes": axes, "jobs": jobs}
    base = manifest_digest(manifest)

    def changed(i, **kw):
        return manifest_digest(
            dict(manifest, jobs=[dict(j, **kw) if k == i else j for k, j in enumerate(jobs)])
        )

    assert base is not None
    assert changed(1, id="c") != base
    assert changed(1, index=2) != base
    assert changed(1, position=[0]) != base
    assert changed(1, point={"m": "A"}) != base  # a point the axes do not give
    assert changed(1, config={"x": 3}) == base  # the id stands for the config
    assert changed(1, id="", config={"x": 3}) != changed(1, id="")  # without one it counts
    assert manifest_digest(dict(manifest, experiment="f")) != base
    assert manifest_digest(dict(manifest, jobs=jobs[::-1])) != base
    assert manifest_digest({"jobs": [dict(jobs[0], extra=1)]}) is None


def test_a_digest_from_an_older_hebbx_is_compared_in_full_once(tmp_path):
    store = Store(tmp_path / "results")
    job = {"id": "a", "index": 0, "position": [0], "point": {"run": "0"}, "config": {"x": 1.5}}
    manifest = {"experiment": "e", "jobs": [job]}
    store.write_plan("e", "default", manifest)
    digest = store.exp_dir("e", "default") / "plan-digest.json"
    saved = json.loads(digest.read_text())
    del saved["version"]
    saved["sha256"] = "0" * 64  # what another digest function made of the same plan
    digest.write_text(json.dumps(saved))
    os.utime(digest)
    assert Store(tmp_path / "results").plan_ids("e", "default") == (None, ["a"])
    assert Store(tmp_path / "results").plan_unchanged("e", "default", manifest)
    assert json.loads(digest.read_text())["version"] == 2  # noted again, this version's


def test_a_plan_read_without_configs_is_plan_json_less_the_configs(tmp_path):
    axes = [
        {"name": "m", "labels": ["A", "B"], "replicate": False},
        {"name": "run", "labels": ["0", "1"], "replicate": True},
    ]
    jobs = [
        {"id": f"j{a}{r}", "index": 2 * a + r, "position": [a, r], "config": {"x": a}}
        for a in range(2)
        for r in range(2)
    ]
    for j in jobs:
        j["point"] = {"m": "AB"[j["position"][0]], "run": str(j["position"][1])}
    manifest = {"experiment": "e", "profile": "default", "axes": axes, "jobs": jobs[::-1]}
    store = Store(tmp_path / "results")
    store.write_plan("e", "default", manifest)
    light = Store(tmp_path / "results").read_plan("e", "default", configs=False)
    full = json.loads(json.dumps(manifest))
    for j in full["jobs"]:
        del j["config"]
    assert light == full
    # another writer: plan.json is read, configs and all
    plan = store.exp_dir("e", "default") / "plan.json"
    plan.write_text(json.dumps(dict(manifest, jobs=jobs[:1])))
    assert Store(tmp_path / "results").read_plan("e", "default", configs=False) == json.loads(
        json.dumps(dict(manifest, jobs=jobs[:1]))
    )


def test_read_plan_is_parsed_again_when_plan_json_changes(tmp_path):
    store = Store(tmp_path / "results")
    store.write_plan("e", "default", {"jobs": [{"id": "a"}]})
    assert store.read_plan("e", "default") == {"jobs": [{"id": "a"}]}
    Store(tmp_path / "results").write_plan("e", "default", {"jobs": [{"id": "b"}]})
    assert store.read_plan("e", "default") == {"jobs": [{"id": "b"}]}


def test_plan_ids_come_from_the_digest_only_while_it_matches(tmp_path):
    store = Store(tmp_path / "results")
    assert store.plan_ids("e", "default") is None
    manifest = {
        "kind": "k",
        "jobs": [
            {"id": i, "index": 0, "position": [0], "point": {}, "config": {}} for i in ("b", "a")
        ],
    }
    store.write_plan("e", "default", manifest)
    digest = store.exp_dir("e", "default") / "plan-digest.json"
    assert json.loads(digest.read_text())["ids"] == ["b", "a"]
    assert store.plan_ids("e", "default") == ("k", ["b", "a"])
    assert store.planned_ids("e", "default") == {"a", "b"}
    plan = store.exp_dir("e", "default") / "plan.json"
    plan.write_text(json.dumps({"kind": "k2", "jobs": [{"id": "c"}]}))  # another writer
    assert store.plan_ids("e", "default") == ("k2", ["c"])


def test_plan_digest_of_a_job_without_id_covers_its_config(tmp_path):
    store = Store(tmp_path / "results")
    job = {"id": "", "index": 0, "position": [0], "point": {"run": "0"}, "config": {"x": 1}}
    store.write_plan("e", "default", {"jobs": [job]})
    assert store.plan_unchanged("e", "default", {"jobs": [job]})
    assert not store.plan_unchanged("e", "default", {"jobs": [dict(job, config={"x": 2})]})
