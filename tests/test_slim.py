"""`hebbx compact --slim`: each evolution's genome is kept only in its best generation, and
everything a reader takes from the store is what it was."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.pipeline.genomes import stored_genome
from hebbx.pipeline.slim import SLIM_KEY, best_rows
from hebbx.store import Store

REFERENCES = ["best:evolution/hebbian", "run:evolution/hebbian/1", "best:evolution/baseline"]


def _rows(store: Store) -> list[dict]:
    table = store.read_table("evolution", "default", "generations")
    return table.to_pylist()


def test_slim_keeps_each_jobs_best_genome_only_and_readers_see_the_same(
    tmp_path: Path, tiny_evolution_spec
):
    runner = CliRunner()
    spec = tmp_path / "evolution.toml"
    spec.write_text(tiny_evolution_spec.replace("generations = 2", "generations = 5"))
    results = tmp_path / "results"
    res = runner.invoke(app, ["run", str(spec), "--results", str(results), "-j", "1"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["compact", "--results", str(results)])
    assert res.exit_code == 0, res.output
    store = Store(results)
    before = _rows(store)
    refs = {r: stored_genome(results, r) for r in REFERENCES}

    res = runner.invoke(app, ["compact", "--slim", "--results", str(results)])
    assert res.exit_code == 0, res.output
    assert "genomes kept only in each job's best row" in res.output
    after = _rows(Store(results))

    # the rule, written out: per job, the first row of its highest best
    best_index: dict[str, int] = {}
    for i, row in enumerate(before):
        j = row["job_id"]
        if j not in best_index or row["best"] > before[best_index[j]]["best"]:
            best_index[j] = i
    assert len(after) == len(before) == 4 * 5
    for i, (old, new) in enumerate(zip(before, after, strict=True)):
        assert {k: v for k, v in old.items() if k != "best_genome"} == {
            k: v for k, v in new.items() if k != "best_genome"
        }
        if best_index[old["job_id"]] == i:
            assert new["best_genome"] == old["best_genome"] and old["best_genome"]
        else:
            assert new["best_genome"] is None
    for ref, (genome, controller) in refs.items():
        genome_after, controller_after = stored_genome(results, ref)
        assert controller_after == controller
        assert np.array_equal(genome_after, genome), ref

    part = next((results / "evolution" / "default" / "generations").glob("part-*.parquet"))
    assert SLIM_KEY in pq.read_schema(part).metadata
    data = part.read_bytes()
    res = runner.invoke(app, ["compact", "--slim", "--results", str(results)])
    assert res.exit_code == 0 and "best row" not in res.output, res.output
    assert part.read_bytes() == data  # a second pass leaves it alone

    # every job is still complete: a rerun has nothing to do
    res = runner.invoke(app, ["run", str(spec), "--results", str(results), "-j", "1"])
    assert res.exit_code == 0, res.output
    assert len(Store(results).completed("evolution", "default")) == 4


def test_best_rows_takes_the_first_of_the_highest_and_skips_nan():
    jobs = ["b", "a", "b", "a", "b", "c", "a"]
    fitness = np.array([0.2, 0.5, 0.9, 0.5, 0.9, math.nan, 0.1])
    keep = best_rows(pa.array(jobs), fitness)
    expected = []
    for i, j in enumerate(jobs):
        mine = [k for k, jj in enumerate(jobs) if jj == j and not math.isnan(fitness[k])]
        top = max((fitness[k] for k in mine), default=None)
        expected.append(bool(mine) and i == next(k for k in mine if fitness[k] == top))
    assert keep.tolist() == expected
