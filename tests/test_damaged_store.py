"""Damaged stored files, made real (a flipped byte inside a data page, a truncated file, a
zero-byte file, a deleted file, a file with a row too few) under a small store made by the
real CLI: every command that reads the store refuses with one line per damaged file naming
it and its repair, exit code 1 and nothing written; --skip-damaged goes on and says what it
left out; `hebbx check` lists the damage and changes nothing; `hebbx run --verify` repairs
it to the same tables."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

import hebbx
from hebbx.store.damage import DamagedData
from tests.conftest import hebbx_cli

REPAIR = "repair: hebbx run evolution.toml --profile default --verify"


@pytest.fixture
def place(small_store) -> Path:
    return small_store


def tree(root: Path) -> dict[str, str]:
    """Every file (its sha256) and folder under root: what "nothing changed" compares."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "/"
        for p in sorted(root.rglob("*"))
    }


def job_of(place: Path, experiment: str, **point: str) -> str:
    plan = json.loads((place / "results" / experiment / "default" / "plan.json").read_text())
    return next(j["id"] for j in plan["jobs"] if all(j["point"][k] == v for k, v in point.items()))


def table_file(place: Path, experiment: str, table: str, job: str) -> Path:
    return Path("results") / experiment / "default" / table / f"{job}.parquet"


def flip(path: Path) -> None:
    """Flip the last bytes of the biggest column chunk, the body of its last page: the page
    headers, the footer and the magic bytes stay intact, so only the page checksums can
    tell. (The chunk's middle may be a page header where a chunk has several pages.)"""
    meta = pq.ParquetFile(path).metadata
    chunk = max(
        (meta.row_group(0).column(i) for i in range(meta.num_columns)),
        key=lambda c: c.total_compressed_size,
    )
    assert chunk.total_compressed_size > 64  # a page body longer than the flip
    start = chunk.dictionary_page_offset if chunk.has_dictionary_page else chunk.data_page_offset
    at = start + chunk.total_compressed_size - 8
    data = bytearray(path.read_bytes())
    for i in range(at, at + 8):
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))
    assert pq.ParquetFile(path).metadata.num_rows == meta.num_rows  # still looks whole


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def zero(path: Path) -> None:
    path.write_bytes(b"")


def drop_a_row(path: Path) -> None:
    """A whole, checksummed file with one row fewer than its metadata row says."""
    table = pq.read_table(path)
    pq.write_table(table.slice(1), path, write_page_checksum=True)


def refused(place: Path, args: list[str], *damaged: tuple[Path, str]) -> None:
    """The command exits 1 with exactly one line per damaged file and writes nothing."""
    before = tree(place)
    done = hebbx_cli(place, *args)
    assert done.returncode == 1, (done.stdout, done.stderr)
    lines = done.stderr.splitlines()
    assert len(lines) == len(damaged), done.stderr
    for line, (path, problem) in zip(lines, damaged, strict=True):
        assert line.startswith(f"{path}: {problem}"), line
        assert line.endswith(f"; {REPAIR}"), line
    assert tree(place) == before


READERS = {
    "stats NAME": ["stats", "evolution"],
    "stats SPEC": ["stats", "evolution.toml"],
    "tables": ["tables"],
    "export": ["export", "evolution"],
    "simulate": ["simulate", "best:evolution/baseline", "--reps", "1", "--trial-s", "1"],
    "replay": ["replay", "best:evolution/baseline", "--trial-s", "1", "--out", "t.gif"],
    "figures paper": ["figures", "paper", "--trial-s", "1", "--out", "figs"],
    "run a spec referencing it": ["run", "scalability.toml", "--no-follow", "-q"],
}


@pytest.mark.parametrize("command", list(READERS))
def test_every_reader_refuses_a_flipped_byte_in_one_line_and_writes_nothing(place, command):
    job = job_of(place, "evolution", controller="baseline", run="0")
    bad = table_file(place, "evolution", "generations", job)
    flip(place / bad)
    refused(place, READERS[command], (bad, "unreadable (could not verify page integrity, CRC"))


def test_report_refuses_a_damaged_retest(place):
    job = job_of(place, "scalability", controller="hebbian", swarm_size="2")
    bad = table_file(place, "scalability", "trials", job)
    truncate(place / bad)
    before = tree(place)
    done = hebbx_cli(place, "report", "-p", "default")
    assert done.returncode == 1 and not done.stdout, done.stdout
    (line,) = done.stderr.splitlines()
    assert line.startswith(f"{bad}: unreadable (") and line.endswith(
        "repair: hebbx run scalability.toml --profile default --verify"
    )
    assert tree(place) == before


@pytest.mark.parametrize(
    "damage, problem",
    [(truncate, "unreadable ("), (zero, "unreadable ("), (Path.unlink, "missing")],
    ids=["truncated", "zero-byte", "deleted"],
)
@pytest.mark.parametrize("command", ["stats NAME", "export"])
def test_a_truncated_zero_byte_or_deleted_table_file_is_refused(place, damage, problem, command):
    job = job_of(place, "evolution", controller="hebbian", run="1")
    bad = table_file(place, "evolution", "generations", job)
    damage(place / bad)
    refused(place, READERS[command], (bad, problem))


def test_a_zero_byte_metadata_file_is_refused(place):
    job = job_of(place, "evolution", controller="hebbian", run="0")
    bad = Path("results/evolution/default/metadata") / f"{job}.parquet"
    zero(place / bad)
    refused(place, READERS["stats NAME"], (bad, "unreadable ("))


def test_every_damaged_file_gets_its_line(place):
    jobs = [job_of(place, "evolution", controller=c, run="0") for c in ("baseline", "hebbian")]
    bad = [table_file(place, "evolution", "generations", j) for j in jobs]
    flip(place / bad[0])
    zero(place / bad[1])
    refused(place, READERS["export"], *sorted((b, "unreadable (") for b in bad))


def test_a_damaged_part_is_refused(place):
    assert hebbx_cli(place, "compact", "evolution").returncode == 0
    bad = Path("results/evolution/default/generations/part-000001.parquet")
    flip(place / bad)
    refused(place, READERS["stats NAME"], (bad, "unreadable (could not verify page integrity"))


def test_skip_damaged_goes_on_and_says_in_the_table_what_it_left_out(place):
    job = job_of(place, "evolution", controller="baseline", run="0")
    bad = table_file(place, "evolution", "generations", job)
    truncate(place / bad)
    done = hebbx_cli(place, "tables", "--skip-damaged", "--out", "t")
    assert done.returncode == 0, done.stderr
    written = (place / "t" / "evolution_best.md").read_text()
    assert "N=1-2 jobs" in written  # the baseline cell has one job left
    assert f"1 job left out (--skip-damaged): {bad}: unreadable (" in written
    assert REPAIR in written
    notes = [ln for ln in done.stderr.splitlines() if "left out" in ln]
    assert len(notes) == 1 and notes[0].startswith("note: N counts only the jobs read: 1 job")
    # the scalability table read nothing damaged: it says nothing of it
    assert "left out" not in (place / "t" / "scalability.md").read_text()
    exported = hebbx_cli(place, "export", "evolution", "--skip-damaged", "--out", "x")
    assert exported.returncode == 0, exported.stderr
    assert f"note: generations.csv: 1 job left out (--skip-damaged): {bad}" in exported.stderr
    rows = (place / "x" / "generations.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * 2  # three jobs of two generations each


def test_the_python_api_refuses_too_unless_the_store_skips_damage(place):
    job = job_of(place, "evolution", controller="baseline", run="1")
    bad = place / table_file(place, "evolution", "generations", job)
    zero(bad)
    results = place / "results"
    with pytest.raises(DamagedData) as caught:
        hebbx.analyse(results, "evolution", profile="default")
    assert [d.path for d in caught.value.damage] == [bad]
    with pytest.raises(DamagedData):
        hebbx.best(results, "best:evolution/baseline", profile="default")
    with pytest.raises(DamagedData):
        hebbx.Store(results).read_table("evolution", "default", "generations")
    (table,) = hebbx.analyse(hebbx.Store(results, skip_damaged=True), "evolution", "default")
    assert any(
        note.startswith("N counts only the jobs read: 1 job left out") for note in table.notes
    )


def test_check_lists_every_damaged_file_with_its_jobs_and_changes_nothing(place):
    clean = hebbx_cli(place, "check")
    assert clean.returncode == 0, clean.stdout
    assert clean.stdout.splitlines()[-1].endswith(": no damage")
    expected_stats = hebbx_cli(place, "stats", "evolution").stdout
    jobs = {c: job_of(place, "evolution", controller=c, run="1") for c in ("hebbian", "baseline")}
    flipped = table_file(place, "evolution", "generations", jobs["hebbian"])
    short = table_file(place, "evolution", "generations", jobs["baseline"])
    meta = (
        Path("results/evolution/default/metadata")
        / f"{job_of(place, 'evolution', controller='hebbian', run='0')}.parquet"
    )
    retest = job_of(place, "scalability", controller="baseline", swarm_size="3")
    lost = table_file(place, "scalability", "trials", retest)
    flip(place / flipped)
    drop_a_row(place / short)
    zero(place / meta)
    (place / lost).unlink()
    before = tree(place)
    done = hebbx_cli(place, "check")
    assert done.returncode == 1, done.stdout
    assert tree(place) == before
    damage = [ln.strip() for ln in done.stdout.splitlines() if "; repair: " in ln]
    assert len(damage) == 4, done.stdout
    expect = {
        flipped: (jobs["hebbian"], "unreadable (could not verify page integrity"),
        short: (jobs["baseline"], f"row counts differ (job {jobs['baseline']} has 1 rows"),
        meta: (meta.stem, "unreadable ("),
        lost: (retest, "missing"),
    }
    for path, (job, problem) in expect.items():
        (line,) = [ln for ln in damage if ln.startswith(f"{path}: ")]
        assert line.startswith(f"{path}: jobs {job} (1): {problem}"), line
        spec = "scalability.toml" if "scalability" in str(path) else "evolution.toml"
        assert line.endswith(f"repair: hebbx run {spec} --profile default --verify"), line
    assert done.stdout.splitlines()[-1].endswith(": 4 damaged files (4 jobs)")
    # the repair: every damaged job moved aside and rerun, to the same numbers
    repaired = hebbx_cli(place, "run", "scalability.toml", "--verify", "-j", "1", "-q")
    assert repaired.returncode == 0, repaired.stderr
    again = hebbx_cli(place, "check")
    assert again.returncode == 0, again.stdout
    assert "3 damaged files set aside" in again.stdout  # the deleted one is just gone
    assert hebbx_cli(place, "stats", "evolution").stdout == expected_stats


def test_check_of_a_compacted_store_names_a_damaged_part_s_jobs(place):
    assert hebbx_cli(place, "compact").returncode == 0
    bad = Path("results/scalability/default/trials/part-000001.parquet")
    truncate(place / bad)
    before = tree(place)
    done = hebbx_cli(place, "check", "scalability")
    assert done.returncode == 1 and tree(place) == before
    (line,) = [ln.strip() for ln in done.stdout.splitlines() if "; repair: " in ln]
    assert line.startswith(f"{bad}: jobs ") and " (4): unreadable (" in line
    assert done.stdout.splitlines()[0].startswith("scalability[default]: 4 jobs")


def test_check_of_an_unknown_experiment_is_bad_input(place):
    done = hebbx_cli(place, "check", "nosuch")
    assert done.returncode == 2
    assert done.stderr.splitlines() == ["results: nosuch: no such experiment"]
