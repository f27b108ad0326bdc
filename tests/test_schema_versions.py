"""A store written under an earlier job-id schema still plans: its files stay, its jobs are
counted as unplanned, the current plan's jobs run beside them and never mix in."""

from pathlib import Path

import pytest
from typer.testing import CliRunner

import hebbx.runner.versions
import hebbx.spec
import hebbx.spec.identity
import hebbx.spec.plan
import hebbx.store
from hebbx.cli import app
from hebbx.spec import build_plan, load_spec
from hebbx.store import Store

SPEC = """
[experiment]
name = "tiny"
kind = "retest"
seed = 4
[settings]
repetitions = 2
swarm_size = 3
world = {arena = "bimodal", trial_s = 2.0}
genome = %s
controller = "baseline"
[matrix]
swarm_size = [3, 4]
"""


def test_a_version_1_store_plans_and_keeps_its_files(tmp_path: Path, monkeypatch):
    spec_path = tmp_path / "tiny.toml"
    spec_path.write_text(SPEC % ([0.1] * 180))
    results = tmp_path / "results"
    runner = CliRunner()
    current = hebbx.store.SCHEMA_VERSION
    assert current >= 2
    with monkeypatch.context() as m:  # what hebbx 0.1 (schema 1) wrote
        # every module that stamps the schema version (job ids, plan.json, metadata rows)
        for module in (hebbx.store, hebbx.spec.identity, hebbx.spec.plan, hebbx.runner.versions):
            m.setattr(module, "SCHEMA_VERSION", 1)
        res = runner.invoke(app, ["run", str(spec_path), "--results", str(results), "-j", "0"])
        assert res.exit_code == 0, res.output
        old_ids = {j.id for j in build_plan(load_spec(spec_path), "default", Store(results)).jobs}
    old_files = sorted(p.name for p in (results / "tiny" / "default" / "trials").iterdir())
    assert len(old_files) == 2

    store = Store(results)
    plan = build_plan(load_spec(spec_path), "default", store)
    new_ids = {j.id for j in plan.jobs}
    assert not new_ids & old_ids  # every id moved with the schema
    assert not new_ids & set(store.completed("tiny", "default"))  # nothing counts as done
    res = runner.invoke(app, ["ls", "--results", str(results)])
    assert res.exit_code == 0
    res = runner.invoke(app, ["run", str(spec_path), "--results", str(results), "-j", "0"])
    assert res.exit_code == 0, res.output
    files = sorted(p.name for p in (results / "tiny" / "default" / "trials").iterdir())
    assert set(old_files) <= set(files) and len(files) == 4  # old kept, new added, no dupes
    table = Store(results).read_table("tiny", "default", "trials")
    assert set(table.column("job_id").to_pylist()) == new_ids  # old never mix in
    rows = Store(results).read_table("tiny", "default", "metadata", all_jobs=True)
    versions = sorted(set(rows.column("schema_version").to_pylist()))
    assert versions == [1, current]


def test_the_schema_version_is_part_of_every_job_id():
    a = hebbx.spec.job_id("retest", {"x": 1}, 1, [0])
    with pytest.MonkeyPatch.context() as m:
        m.setattr(hebbx.spec.identity, "SCHEMA_VERSION", 1)
        b = hebbx.spec.job_id("retest", {"x": 1}, 1, [0])
    assert a != b
