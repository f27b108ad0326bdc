"""The runner: determinism across backends, failures, resume after SIGKILL, concurrent runs,
Ctrl-C, progress, and the stats/tables commands on stored results."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import scipy.stats
from rich.console import Console
from typer.testing import CliRunner

from hebbx.analysis.experiment_tables import run_analysis
from hebbx.cli import app
from hebbx.pipeline.progress import LogProgress, RichProgress
from hebbx.runner import RunOptions, run_plan
from hebbx.spec import build_plan, load_spec
from hebbx.store import Store

REPO = Path(__file__).resolve().parents[1]  # on PYTHONPATH: tests.fake_tasks importable
HEBBX = Path(sys.executable).parent / "hebbx"


def fake_spec(
    tmp_path: Path,
    *,
    tags=("a", "b", "c"),
    runs: int | None = 2,
    steps: int = 3,
    sleep: float = 0.0,
    rows: int = 2,
    extra: str = "",
    name: str = "fakeexp",
) -> Path:
    matrix = f"tag = {json.dumps(list(tags))}\n" + (f"run = {runs}\n" if runs else "")
    text = f"""
[experiment]
name = "{name}"
kind = "fake"
seed = 2024
plugins = ["tests.fake_tasks"]

[settings]
steps = {steps}
sleep = {sleep}
rows = {rows}
{extra}

[matrix]
{matrix}
"""
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def expected_values(plan) -> dict[str, list[float]]:
    """What each fake job must return, from its seed alone (an explicit loop)."""
    out = {}
    for job in plan.jobs:
        rng = np.random.default_rng(np.random.SeedSequence(2024, spawn_key=job.position))
        values = []
        for _ in range(job.config["steps"]):
            values.extend(rng.random(job.config["rows"]).tolist())
        out[job.id] = values
    return out


def stored_values(store: Store, plan) -> dict[str, list[float]]:
    table = store.read_table(plan.spec.name, plan.profile, "samples")
    out: dict[str, list[float]] = {}
    for job_id, value in zip(table["job_id"].to_pylist(), table["value"].to_pylist(), strict=True):
        out.setdefault(job_id, []).append(value)
    return out


def assert_stored_exactly_once(store: Store, plan) -> None:
    base = store.exp_dir(plan.spec.name, plan.profile)
    ids = sorted(j.id for j in plan.jobs)
    assert sorted(p.stem for p in (base / "metadata").glob("*.parquet")) == ids
    assert sorted(p.stem for p in (base / "samples").glob("*.parquet")) == ids
    meta = store.metadata(plan.spec.name, plan.profile)
    assert sorted(meta["job_id"].to_pylist()) == ids
    assert set(meta["status"].to_pylist()) == {"ok"}
    samples = store.read_table(plan.spec.name, plan.profile, "samples")
    counts = {}
    for job_id in samples["job_id"].to_pylist():
        counts[job_id] = counts.get(job_id, 0) + 1
    rows = {j.id: j.config["steps"] * j.config["rows"] for j in plan.jobs}
    assert counts == rows


def env_for(log: Path) -> dict[str, str]:
    return {
        **os.environ,
        "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
        "HEBBX_FAKE_LOG": str(log),
    }


def log_lines(log: Path) -> list[str]:
    return log.read_text().splitlines() if log.exists() else []


# ----------------------------------------------------------------------------- determinism


def test_same_records_with_1_and_2_workers_inline_and_on_dask(tmp_path, monkeypatch):
    plan = build_plan(load_spec(fake_spec(tmp_path, rows=3)))
    expected = expected_values(plan)
    for label, options in [
        ("one", RunOptions(workers=1)),
        ("two", RunOptions(workers=2)),
        ("inline", RunOptions(workers=0)),
    ]:
        store = Store(tmp_path / label)
        summary = run_plan(plan, store, options)
        assert summary.ok and summary.completed == len(plan.jobs)
        assert stored_values(store, plan) == expected, label
        assert_stored_exactly_once(store, plan)

    from distributed import LocalCluster

    # dask workers import the test plugin from tests/ like any installed module
    monkeypatch.setenv("PYTHONPATH", f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        store = Store(tmp_path / "dask")
        summary = run_plan(
            plan, store, RunOptions(backend="dask", scheduler=cluster.scheduler_address)
        )
    assert summary.ok
    assert stored_values(store, plan) == expected
    meta = store.metadata(plan.spec.name, plan.profile).to_pylist()
    assert {m["backend"] for m in meta} == {"dask"}
    assert os.getpid() not in {m["worker_pid"] for m in meta}  # run by the workers


@pytest.mark.parametrize("backend", ["process", "dask"])
def test_two_workers_run_two_jobs_at_once_in_two_processes(tmp_path, monkeypatch, backend):
    """Asked for 2 workers, the runner runs 2 jobs at the same time in 2 worker processes:
    each job waits until the other has started (a rendezvous one worker alone never
    completes), and the two are recorded with two pids, neither the runner's."""
    meet = tmp_path / "meet"
    meet.mkdir()
    extra = f'rendezvous = "{meet}"\npeers = 2'
    plan = build_plan(load_spec(fake_spec(tmp_path, tags=("a", "b"), runs=None, extra=extra)))
    # dask workers import the test plugin from tests/ like any installed module
    monkeypatch.setenv("PYTHONPATH", f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    store = Store(tmp_path / "results")
    summary = run_plan(plan, store, RunOptions(workers=2, backend=backend))
    assert summary.ok and summary.completed == 2
    meta = store.metadata(plan.spec.name, plan.profile).to_pylist()
    assert {m["backend"] for m in meta} == {backend}
    pids = {m["worker_pid"] for m in meta}
    assert len(pids) == 2 and os.getpid() not in pids
    assert sorted(p.name for p in meet.iterdir()) == ["a", "b"]


def test_metadata_says_what_made_each_record(tmp_path):
    plan = build_plan(load_spec(fake_spec(tmp_path, runs=None, tags=["a"])))
    store = Store(tmp_path / "results")
    run_plan(plan, store, RunOptions(workers=0))
    (row,) = store.metadata("fakeexp", "default").to_pylist()
    job = plan.jobs[0]
    assert row["job_id"] == job.id and row["spec_name"] == "fakeexp.toml"
    assert row["spec_hash"] == plan.spec.spec_hash and len(row["spec_hash"]) == 64
    assert json.loads(row["config"]) == job.config
    assert row["seed_entropy"] == "2024" and row["spawn_key"] == list(job.position)
    assert row["numpy_version"] == np.__version__
    for key in ("hebbx_version", "python_version", "pyarrow_version", "host", "worker_host"):
        assert row[key]
    assert row["start"] <= row["end"] and row["wall_s"] >= 0
    assert row["status"] == "ok" and row["error"] is None and row["attempt"] == 1


# ----------------------------------------------------------------------------- failures


def test_a_failing_job_is_recorded_the_others_finish_and_a_rerun_retries_it(tmp_path, monkeypatch):
    marker = tmp_path / "fail-{tag}"
    spec = fake_spec(tmp_path, extra=f'fail_if_exists = "{marker}"')
    Path(str(marker).format(tag="b")).touch()
    log = tmp_path / "log"
    monkeypatch.setenv("HEBBX_FAKE_LOG", str(log))
    results = tmp_path / "results"
    runner = CliRunner()
    result = runner.invoke(app, ["run", str(spec), "-j", "2", "--results", str(results)])
    assert result.exit_code == 1, result.output
    assert "failed: fakeexp[default] tag=b run=0: RuntimeError: fake failure in b" in result.output
    store = Store(results)
    plan = build_plan(load_spec(spec))
    records = store.records("fakeexp", "default")
    status = {j.labels["tag"] + j.labels["run"]: records[j.id]["status"] for j in plan.jobs}
    assert status == {
        "a0": "ok",
        "a1": "ok",
        "b0": "failed",
        "b1": "failed",
        "c0": "ok",
        "c1": "ok",
    }
    failed = [records[j.id] for j in plan.jobs if j.labels["tag"] == "b"]
    assert all("RuntimeError: fake failure in b" in r["error"] for r in failed)
    assert all("Traceback" in r["error"] for r in failed)
    errors = runner.invoke(app, ["ls", "fakeexp", "--results", str(results), "--errors"])
    assert errors.exit_code == 0 and "fake failure in b" in errors.output

    Path(str(marker).format(tag="b")).unlink()
    log.unlink()
    result = runner.invoke(app, ["run", str(spec), "-j", "2", "--results", str(results)])
    assert result.exit_code == 0, result.output
    assert sorted(line.split()[1] for line in log_lines(log) if line.startswith("start")) == [
        "b",
        "b",
    ]
    records = store.records("fakeexp", "default")
    assert [records[j.id]["attempt"] for j in plan.jobs if j.labels["tag"] == "b"] == [2, 2]
    assert stored_values(store, plan) == expected_values(plan)


def test_fail_fast_stops_at_the_first_failure(tmp_path):
    marker = tmp_path / "fail-{tag}"
    Path(str(marker).format(tag="a")).touch()
    spec = fake_spec(tmp_path, extra=f'fail_if_exists = "{marker}"')
    plan = build_plan(load_spec(spec))
    store = Store(tmp_path / "results")
    summary = run_plan(plan, store, RunOptions(workers=1, fail_fast=True))
    assert (summary.failed, summary.completed, summary.left) == (1, 0, len(plan.jobs) - 1)
    result = CliRunner().invoke(
        app, ["run", str(spec), "-j", "1", "--fail-fast", "--results", str(tmp_path / "other")]
    )
    assert result.exit_code == 1
    assert len(Store(tmp_path / "other").records("fakeexp", "default")) == 1


# ----------------------------------------------------------------------------- kills


def wait_for(condition, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting")
        time.sleep(0.05)


def committed(base: Path) -> set[str]:
    return {p.stem for p in (base / "metadata").glob("*.parquet")} if base.exists() else set()


def mid_job_checkpoints(base: Path, done: set[str]) -> set[str]:
    """Jobs not committed whose checkpoint holds at least one finished step."""
    out = set()
    for state in base.glob("checkpoints/*/state.json"):
        try:
            if json.loads(state.read_text())["step"] >= 1 and state.parent.name not in done:
                out.add(state.parent.name)
        except (OSError, ValueError):
            continue
    return out


def group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


def _as_from_a_terminal() -> None:
    # A child inherits an ignored or blocked SIGINT from its parent, and something earlier in
    # a full pytest session can leave the test process so; a runner started from a shell
    # has the default disposition, which is what these tests are about.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def start_run(spec: Path, results: Path, log: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [str(HEBBX), "run", str(spec), "--results", str(results), *args],
        env=env_for(log),
        start_new_session=True,
        preexec_fn=_as_from_a_terminal,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_sigkill_part_way_then_rerun_stores_each_job_once_with_the_same_records(tmp_path):
    spec = fake_spec(tmp_path, steps=6, sleep=0.12)
    plan = build_plan(load_spec(spec))
    reference = Store(tmp_path / "reference")
    assert run_plan(plan, reference, RunOptions(workers=2)).ok

    results, log = tmp_path / "results", tmp_path / "log"
    base = results / "fakeexp" / "default"
    proc = start_run(spec, results, log, "-j", "2")
    wait_for(lambda: committed(base) and mid_job_checkpoints(base, committed(base)))
    interrupted = mid_job_checkpoints(base, committed(base))
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    wait_for(lambda: group_gone(proc.pid), 10)
    assert 0 < len(committed(base)) < len(plan.jobs)

    rerun = start_run(spec, results, log, "-j", "2")
    out, err = rerun.communicate(timeout=120)
    assert rerun.returncode == 0, err
    store = Store(results)
    assert_stored_exactly_once(store, plan)
    assert stored_values(store, plan) == stored_values(reference, plan)
    # the jobs caught mid-way resumed from their checkpoints instead of starting over
    tags = {j.id: j.config["tag"] for j in plan.jobs}
    resumed = [
        line for line in log_lines(log) if line.startswith("start") and int(line.split()[2]) > 0
    ]
    assert {tags[j] for j in interrupted} & {line.split()[1] for line in resumed}


def test_a_killed_runner_leaves_no_orphan_workers(tmp_path):
    spec = fake_spec(tmp_path, steps=20, sleep=0.1, runs=None, tags=["a", "b"])
    results, log = tmp_path / "results", tmp_path / "log"
    base = results / "fakeexp" / "default"
    proc = start_run(spec, results, log, "-j", "2")
    wait_for(lambda: mid_job_checkpoints(base, set()))
    os.kill(proc.pid, signal.SIGKILL)  # the runner only, not its group
    proc.wait()
    wait_for(lambda: group_gone(proc.pid), 10)  # its workers notice and exit
    assert not committed(base)


def test_ctrl_c_stops_cleanly_and_a_rerun_finishes(tmp_path):
    # 6 jobs of 6 s: on a loaded machine the run must not end before the signal is sent
    spec = fake_spec(tmp_path, steps=60, sleep=0.1, tags=["a", "b", "c"])
    plan = build_plan(load_spec(spec))
    results, log = tmp_path / "results", tmp_path / "log"
    base = results / "fakeexp" / "default"
    proc = start_run(spec, results, log, "-j", "2")
    wait_for(lambda: mid_job_checkpoints(base, set()))
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal sends to the foreground group
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, out + err
    assert "Traceback" not in out + err, out + err
    assert "interrupted" in out, out + err
    wait_for(lambda: group_gone(proc.pid), 10)
    rerun = start_run(spec, results, log, "-j", "2")
    _, err = rerun.communicate(timeout=120)
    assert rerun.returncode == 0, err
    assert_stored_exactly_once(Store(results), plan)
    assert stored_values(Store(results), plan) == expected_values(plan)


def test_two_runners_on_one_store_never_run_a_job_twice(tmp_path):
    tags = [f"t{i}" for i in range(8)]
    spec = fake_spec(tmp_path, tags=tags, runs=None, steps=3, sleep=0.1)
    plan = build_plan(load_spec(spec))
    results, log = tmp_path / "results", tmp_path / "log"
    first = start_run(spec, results, log, "-j", "2")
    second = start_run(spec, results, log, "-j", "2")
    for proc in (first, second):
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    assert_stored_exactly_once(Store(results), plan)
    starts = [line.split()[1] for line in log_lines(log) if line.startswith("start")]
    dones = [line.split()[1] for line in log_lines(log) if line.startswith("done")]
    assert sorted(starts) == sorted(tags) and sorted(dones) == sorted(tags)


EVOLVE_SMALL = """
[experiment]
name = "tiny_evolution"
kind = "evolve"
seed = 3

[settings]
controller = "hebbian"
swarm_size = 5
repeats = 1
population = 6
generations = 25
world = {arena = "circular", trial_s = 20.0}

[matrix]
run = 2
"""


def test_sigkill_of_a_real_evolution_resumes_to_the_uninterrupted_numbers(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(EVOLVE_SMALL)
    plan = build_plan(load_spec(spec))
    reference = Store(tmp_path / "reference")
    assert run_plan(plan, reference, RunOptions(workers=0)).ok

    results, log = tmp_path / "results", tmp_path / "log"
    base = results / "tiny_evolution" / "default"
    proc = start_run(spec, results, log, "-j", "1")
    wait_for(
        lambda: (
            any(p.is_file() for p in base.glob("checkpoints/*/*"))
            or len(committed(base)) == len(plan.jobs)
        ),
        120,
    )
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    rerun = start_run(spec, results, log, "-j", "1")
    _, err = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, err
    store = Store(results)
    for job in plan.jobs:
        got = (
            pq.read_table(store.table_path("tiny_evolution", "default", "generations", job.id))
            .drop_columns(["wall_s"])
            .to_pylist()
        )
        want = (
            pq.read_table(reference.table_path("tiny_evolution", "default", "generations", job.id))
            .drop_columns(["wall_s"])
            .to_pylist()
        )
        assert got == want
    assert sorted(committed(base)) == sorted(j.id for j in plan.jobs)


# ----------------------------------------------------------------------------- progress


def test_plain_log_lines_when_not_a_terminal_with_worker_reports(tmp_path):
    spec = fake_spec(tmp_path, runs=None, tags=["a", "b"])
    result = CliRunner().invoke(
        app, ["run", str(spec), "-j", "2", "--results", str(tmp_path / "results")]
    )
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert any("fakeexp[default] 2 jobs: 0 already stored, 2 to run" in ln for ln in lines)
    assert sum(" ok tag=" in ln for ln in lines) == 2
    assert any("tag=a: step=1 steps=3" in ln for ln in lines)  # sent from a worker
    assert not any("\x1b[" in ln for ln in lines)  # no terminal control codes
    again = CliRunner().invoke(app, ["run", str(spec), "--results", str(tmp_path / "results")])
    assert again.exit_code == 0 and "2 already stored, 0 to run" in again.output


def test_rich_display_shows_counts_and_running_jobs():
    buf = io.StringIO()
    progress = RichProgress(
        Console(file=buf, force_terminal=True, width=100, no_color=True, highlight=False)
    )
    progress.begin("exp[ci]", total=3, already=1, to_run=2)
    progress.submitted("j1", "controller=hebbian run=0")
    progress.started("j1")
    progress.reported("j1", {"generation": 4, "generations": 10, "best": 0.5})
    assert "gen 4/10 best 0.5" in progress._render().renderables[1].columns[2]._cells[0]
    progress.finished("j1", "controller=hebbian run=0", "ok", 1.0)
    progress.finished("j2", "controller=hebbian run=1", "failed", 1.0, "boom")
    progress.end()
    text = buf.getvalue()
    assert "3 jobs, 1 already stored, 2 to run" in text
    assert "boom" in text and "1 ok, 1 failed" in text


def test_log_progress_throttles_reports():
    buf = io.StringIO()
    progress = LogProgress(buf, every_s=3600)
    progress.begin("e[p]", 1, 0, 1)
    progress.submitted("j", "x=1")
    for step in range(5):
        progress.reported("j", {"step": step})
    assert buf.getvalue().count("x=1: step=") == 1


# ----------------------------------------------------------------------------- plan / ls


def test_plan_and_ls_count_stored_and_pending_jobs(tmp_path):
    spec = fake_spec(tmp_path, tags=["a", "b"], runs=2)
    plan = build_plan(load_spec(spec))
    store = Store(tmp_path / "results")
    partial = build_plan(load_spec(fake_spec(tmp_path, tags=["a"], runs=2, name="fakeexp")))
    run_plan(partial, store, RunOptions(workers=0))
    spec = fake_spec(tmp_path, tags=["a", "b"], runs=2)  # rewrite the full spec
    runner = CliRunner()
    result = runner.invoke(app, ["plan", str(spec), "--results", str(store.root)])
    assert result.exit_code == 0, result.output
    assert "4 jobs: 2 stored, 2 pending" in result.output
    assert len(list(store.root.glob("fakeexp/default/metadata/*"))) == 2  # plan wrote nothing
    run_plan(plan, store, RunOptions(workers=0))
    listing = runner.invoke(app, ["ls", "--results", str(store.root)], env={"COLUMNS": "200"})
    assert listing.exit_code == 0
    row = next(ln for ln in listing.output.splitlines() if ln.startswith("│ fakeexp "))
    assert [c.strip() for c in row.split("│")[1:-1]] == [
        "fakeexp",
        "default",
        "fake",
        "4",
        "4",
        "0",
        "0",
        "0",
        "0",
    ]


# ----------------------------------------------------------------------------- stats


NORMAL = """
[experiment]
name = "normals"
kind = "normal"
seed = 9
plugins = ["tests.fake_tasks"]

[settings]
n = 25
means = {A = 0.0, B = 0.6, C = 0.1}
shift = {c1 = 0.0, c2 = 1.0}

[matrix]
method = ["A", "B", "C"]
condition = ["c1", "c2"]

[[analysis]]
name = "normal_table"
table = "trials"
value = "fitness"
method = "method"
condition = "condition"
reference = "B"
aggregate = "all"
method_labels = {B = "Bee"}
"""


def test_stats_use_the_stored_samples_and_match_scipy(tmp_path):
    spec = tmp_path / "normals.toml"
    spec.write_text(NORMAL)
    plan = build_plan(load_spec(spec))
    store = Store(tmp_path / "results")
    assert run_plan(plan, store, RunOptions(workers=0)).ok
    # the samples, read straight from the parquet files
    samples: dict[tuple[str, str], np.ndarray] = {}
    for job in plan.jobs:
        table = pq.read_table(store.table_path("normals", "default", "trials", job.id))
        samples[(job.labels["method"], job.labels["condition"])] = np.asarray(
            table["fitness"].to_pylist()
        )
    manifest = store.read_plan("normals", "default")
    result, fmt, notes = run_analysis(store, manifest, manifest["analysis"][0])
    assert notes == []
    assert result.methods == ("A", "B", "C") and result.conditions == ("c1", "c2")
    for (m, c), x in samples.items():
        s = result.summaries[c][m]
        assert s.n == 25
        assert s.mean == pytest.approx(np.mean(x))
        assert s.std == pytest.approx(np.std(x, ddof=1))
    raw = {
        (t.condition, t.b): scipy.stats.ttest_ind(
            samples[("B", t.condition)], samples[(t.b, t.condition)]
        ).pvalue
        for t in result.reference_tests
    }
    assert len(raw) == 4
    for t in result.reference_tests:
        assert t.comparison.student.pvalue == pytest.approx(raw[(t.condition, t.b)])
        assert t.p_bonferroni == pytest.approx(min(1.0, 4 * raw[(t.condition, t.b)]))
    # Holm by its definition: the k-th smallest p times (m - k + 1), made monotone
    ordered = sorted(raw.items(), key=lambda kv: kv[1])
    holm, running = {}, 0.0
    for k, (key, p) in enumerate(ordered):
        running = max(running, min(1.0, (4 - k) * p))
        holm[key] = running
    for t in result.reference_tests:
        assert t.p_holm == pytest.approx(holm[(t.condition, t.b)])
    # the aggregate pools both conditions per method: Student df = 2 * 50 - 2
    pooled = {m: np.concatenate([samples[(m, "c1")], samples[(m, "c2")]]) for m in "ABC"}
    for t in result.aggregate.reference_tests:
        ref = scipy.stats.ttest_ind(pooled["B"], pooled[t.b])
        assert t.comparison.student.df == 98
        assert t.comparison.student.pvalue == pytest.approx(ref.pvalue)

    runner = CliRunner()
    shown = runner.invoke(app, ["stats", "normals", "--results", str(store.root)])
    assert shown.exit_code == 0, shown.output
    assert "Bee" in shown.output and "c2" in shown.output
    written = runner.invoke(
        app, ["tables", "--results", str(store.root), "--out", str(tmp_path / "tables")]
    )
    assert written.exit_code == 0, written.output
    md = (tmp_path / "tables" / "normal_table.md").read_text()
    tex = (tmp_path / "tables" / "normal_table.tex").read_text()
    b_c2 = samples[("B", "c2")]
    assert f"{np.mean(b_c2):.3f} ± {np.std(b_c2, ddof=1):.3f}" in md
    assert "Bee" in md and "\\begin{tabular}" in tex
    by_spec = runner.invoke(app, ["stats", str(spec), "--results", str(store.root)])
    assert by_spec.exit_code == 0 and by_spec.output == shown.output
    details = runner.invoke(
        app, ["stats", "normals", "--details", "--results", str(store.root)], env={"COLUMNS": "160"}
    )
    assert details.exit_code == 0, details.output
    assert "Welch p" in details.output and " 98 " in details.output  # the pooled df


# ----------------------------------------------------------------------------- references

TINY_EVOLUTION = """
[experiment]
name = "evolution"
kind = "evolve"
seed = 1

[settings]
swarm_size = 2
repeats = 1
population = 3
generations = 2
world = {trial_s = 1.0}

[matrix]
controller = ["hebbian", "baseline"]
run = 2

[profiles.ci]
generations = 1
"""

TINY_RETEST = """
[experiment]
name = "retest_small"
kind = "retest"
seed = 2

[settings]
repetitions = 4
world = {trial_s = 1.0}

[matrix]
controller = ["best:evolution/hebbian", "best:evolution/baseline"]
swarm_size = [2, 3]

[profiles.ci]
repetitions = 3

[[analysis]]
name = "retest_small"
table = "trials"
value = "fitness"
method = "controller"
condition = "swarm_size"
reference = "hebbian"
"""


def test_run_follows_references_to_specs_beside_it_within_one_profile(tmp_path):
    (tmp_path / "evolution.toml").write_text(TINY_EVOLUTION)
    retest = tmp_path / "retest.toml"
    retest.write_text(TINY_RETEST)
    results = tmp_path / "results"
    runner = CliRunner()
    result = runner.invoke(
        app, ["run", str(retest), "-p", "ci", "-j", "0", "--results", str(results)]
    )
    assert result.exit_code == 0, result.output
    out = result.output
    assert out.index("evolution[ci]") < out.index("retest_small[ci]")
    store = Store(results)
    gens = store.read_table("evolution", "ci", "generations").to_pylist()
    assert len(gens) == 4  # 2 controllers x 2 runs x 1 generation (the ci profile)
    evo_plan = {j["id"]: j for j in store.read_plan("evolution", "ci")["jobs"]}
    best_hebbian = max(
        (g for g in gens if evo_plan[g["job_id"]]["point"]["controller"] == "hebbian"),
        key=lambda g: g["best"],
    )
    for job in store.read_plan("retest_small", "ci")["jobs"]:
        if job["point"]["controller"] == "hebbian":
            assert job["config"]["genome"] == best_hebbian["best_genome"]
            assert job["config"]["repetitions"] == 3
    assert store.read_table("retest_small", "ci", "trials").num_rows == 4 * 3
    # profiles never mix: the default profile has no evolution to deploy yet
    result = runner.invoke(app, ["plan", str(retest), "--results", str(results)])
    assert result.exit_code == 0 and "waiting" in result.output
    assert store.read_plan("evolution", "default") is None
    shown = runner.invoke(app, ["stats", "retest_small", "-p", "ci", "--results", str(results)])
    assert shown.exit_code == 0, shown.output


def test_run_where_runs_only_the_chosen_labels_and_keeps_the_whole_plan(tmp_path):
    spec = fake_spec(tmp_path, tags=("a", "b", "c"), runs=3)
    results = tmp_path / "results"
    runner = CliRunner()
    res = runner.invoke(
        app,
        ["run", str(spec), "--results", str(results), "-j", "0"]
        + ["--where", "tag=a,c", "--where", "run=1"],
    )
    assert res.exit_code == 0, res.output
    plan = build_plan(load_spec(spec), "default", Store(results))
    meta = Store(results).metadata("fakeexp", "default").to_pylist()
    stored = sorted((json.loads(r["point"])["tag"], json.loads(r["point"])["run"]) for r in meta)
    assert stored == [("a", "1"), ("c", "1")]
    expected = expected_values(plan)
    got = stored_values(Store(results), plan)
    assert got == {j: expected[j] for j in got}  # the jobs' own numbers
    manifest = json.loads((results / "fakeexp" / "default" / "plan.json").read_text())
    assert len(manifest["jobs"]) == 9  # every job stays planned
    res = runner.invoke(app, ["run", str(spec), "--results", str(results), "-j", "0"])
    assert res.exit_code == 0 and len(Store(results).metadata("fakeexp", "default")) == 9


def test_plan_where_counts_the_chosen_jobs_and_writes_nothing(tmp_path):
    spec = fake_spec(tmp_path, tags=("a", "b", "c"), runs=2)
    results = tmp_path / "results"
    runner = CliRunner()
    ran = runner.invoke(
        app, ["run", str(spec), "--results", str(results), "-j", "0", "--where", "tag=a"]
    )
    assert ran.exit_code == 0, ran.output
    before = sorted(p.name for p in results.rglob("*"))
    res = runner.invoke(
        app, ["plan", str(spec), "--results", str(results), "--where", "tag=a,b", "--all"]
    )
    assert res.exit_code == 0, res.output
    assert "4 jobs (--where) of 6: 2 stored, 2 pending" in res.output
    rows = [ln for ln in res.output.splitlines() if ln.startswith("│ ")]
    tags = [ln.split("│")[3].strip() for ln in rows]
    assert sorted(tags) == ["a", "a", "b", "b"]  # the table lists the chosen jobs alone
    assert sorted(p.name for p in results.rglob("*")) == before


@pytest.mark.parametrize(
    ("where", "message"),
    [
        ("colour=a", "--where: no axis 'colour' (axes: tag, run"),
        ("tag=z", "tag: no label 'z'"),
        ("tag", "must be AXIS=LABEL"),
    ],
)
def test_run_where_with_a_bad_axis_or_label_is_one_line_and_writes_nothing(
    tmp_path, where, message
):
    spec = fake_spec(tmp_path)
    results = tmp_path / "results"
    res = CliRunner().invoke(
        app, ["run", str(spec), "--results", str(results), "-j", "0", "--where", where]
    )
    assert res.exit_code == 2
    assert message in res.output and len(res.output.strip().splitlines()) == 1
    assert not (results / "fakeexp").exists()
