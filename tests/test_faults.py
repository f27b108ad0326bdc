"""Faults a cluster-sized sweep meets, each made real: worker processes killed by a signal,
os._exit or a segfault, SIGTERM to the whole process group, hanging jobs, a stopped runner
holding locks, bit flips inside parquet files and checkpoints, a full disk, a read-only
store, an unreachable dask scheduler, and the umask.

Full-disk and read-only cases use a private mount namespace (``unshare -m``: a small tmpfs,
a read-only bind mount) so that they are real ENOSPC / EROFS errors even for root, for whom
chmod does not stop writes; they are skipped where ``unshare`` is not allowed."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import stat
import subprocess
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from hebbx.core.cmaes import CHECKPOINT_NAME, CMAConfig, run_cmaes
from hebbx.runner import RunOptions, run_plan
from hebbx.spec import build_plan, load_spec
from hebbx.store import Store
from tests.test_damaged_store import flip as flip_table
from tests.test_runner import (
    HEBBX,
    assert_stored_exactly_once,
    env_for,
    expected_values,
    fake_spec,
    group_gone,
    log_lines,
    mid_job_checkpoints,
    start_run,
    stored_values,
    wait_for,
)


def with_experiment_keys(spec: Path, text: str) -> Path:
    """Add keys to the spec's [experiment] table (they are not job settings)."""
    spec.write_text(spec.read_text().replace("[settings]", f"{text}\n\n[settings]", 1))
    return spec


def finish(proc: subprocess.Popen, timeout: float = 90) -> tuple[int, str, str]:
    """Wait for a runner; a runner that hangs fails the test instead of hanging it."""
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise AssertionError(f"the runner hung for {timeout} s") from None
    return proc.returncode, out, err


def status_by_tag(store: Store, plan) -> dict[str, str]:
    records = store.records(plan.spec.name, plan.profile)
    return {
        j.config["tag"]: records[j.id]["status"] if j.id in records else "missing"
        for j in plan.jobs
    }


def error_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.strip()]


# ----------------------------------------------------------------------------- dead workers


@pytest.mark.parametrize(
    ("how", "cause"),
    [
        ("sigkill", "worker killed by SIGKILL (out of memory?)"),
        ("exit", "worker exited with code 3"),
        ("segv", "worker killed by SIGSEGV (segmentation fault)"),
    ],
)
def test_a_worker_that_dies_fails_its_job_with_the_cause_and_the_rest_finish(tmp_path, how, cause):
    marker = tmp_path / "die-{tag}"
    Path(str(marker).format(tag="b")).touch()
    spec = fake_spec(
        tmp_path,
        tags=["a", "b", "c", "d", "e"],
        runs=None,
        steps=4,
        sleep=0.1,
        extra=f'die_if_exists = "{marker}"\ndie = "{how}"',
    )
    plan = build_plan(load_spec(spec))
    results, log = tmp_path / "results", tmp_path / "log"
    code, out, err = finish(start_run(spec, results, log, "-j", "2"))
    assert code == 1, out + err
    assert f"failed: fakeexp[default] tag=b: {cause}" in err, err
    assert "Traceback" not in out + err
    store = Store(results)
    # the innocent jobs, including the one sharing the pool when it broke, are stored
    assert status_by_tag(store, plan) == {"a": "ok", "b": "failed", "c": "ok", "d": "ok", "e": "ok"}
    records = store.records("fakeexp", "default")
    assert cause in records[next(j.id for j in plan.jobs if j.config["tag"] == "b")]["error"]
    assert {r["attempt"] for r in records.values()} == {1}
    want = expected_values(plan)
    got = stored_values(store, plan)
    assert got == {k: v for k, v in want.items() if k in got} and len(got) == 4

    Path(str(marker).format(tag="b")).unlink()
    code, out, err = finish(start_run(spec, results, log, "-j", "2"))
    assert code == 0, err
    assert_stored_exactly_once(store, plan)
    assert stored_values(store, plan) == want


def test_sigterm_to_the_whole_process_group_stops_at_once_and_a_rerun_resumes(tmp_path):
    # What `timeout`, systemd and batch schedulers do: every process of the group gets it.
    spec = fake_spec(tmp_path, steps=20, sleep=0.1, tags=["a", "b", "c"], runs=None)
    plan = build_plan(load_spec(spec))
    results, log = tmp_path / "results", tmp_path / "log"
    base = results / "fakeexp" / "default"
    proc = start_run(spec, results, log, "-j", "2")
    wait_for(lambda: mid_job_checkpoints(base, set()))
    os.killpg(proc.pid, signal.SIGTERM)
    code, out, err = finish(proc, timeout=30)
    assert code == 130, out + err
    assert "Traceback" not in out + err
    wait_for(lambda: group_gone(proc.pid), 10)
    assert not any(
        r["status"] == "failed" for r in Store(results).records("fakeexp", "default").values()
    )  # stopped jobs are pending, not failed
    code, out, err = finish(start_run(spec, results, log, "-j", "2"), timeout=120)
    assert code == 0, err
    assert_stored_exactly_once(Store(results), plan)
    assert stored_values(Store(results), plan) == expected_values(plan)


# ----------------------------------------------------------------------------- timeouts, locks


def hang_spec(tmp_path: Path) -> Path:
    """Jobs a, b, c; b's worker hangs (for ever) after its first step."""
    marker = tmp_path / "hang-{tag}"
    Path(str(marker).format(tag="b")).touch()
    return fake_spec(
        tmp_path,
        tags=["a", "b", "c"],
        runs=None,
        steps=2,
        sleep=0.05,
        extra=f'die_if_exists = "{marker}"\ndie = "hang"',
    )


def hung_pids(log: Path) -> list[int]:
    return [int(line.split()[2]) for line in log_lines(log) if line.startswith("die hang ")]


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("where", ["spec", "cli"])
def test_a_job_over_its_timeout_is_stopped_and_recorded_failed(tmp_path, where):
    spec = hang_spec(tmp_path)
    args = ["-j", "2"]
    if where == "spec":
        with_experiment_keys(spec, "timeout_s = 4")
    else:
        args += ["--timeout", "4"]
    plan = build_plan(load_spec(spec))
    code, out, err = finish(start_run(spec, tmp_path / "results", tmp_path / "log", *args))
    assert code == 1, out + err
    assert "failed: fakeexp[default] tag=b: timed out after 4 s" in err, err
    assert status_by_tag(Store(tmp_path / "results"), plan) == {"a": "ok", "b": "failed", "c": "ok"}


def test_a_job_over_its_timeout_in_the_runner_s_own_process_is_stopped(tmp_path):
    # -j 0 runs the jobs inline, in the runner's process: nothing to kill, so the job is
    # interrupted inside, and the runner goes on with the next job
    spec = hang_spec(tmp_path)
    plan = build_plan(load_spec(spec))
    results, log = tmp_path / "results", tmp_path / "log"
    code, out, err = finish(start_run(spec, results, log, "-j", "0", "--timeout", "3"))
    assert code == 1, out + err
    assert "failed: fakeexp[default] tag=b: timed out after 3 s" in err, err
    assert "Traceback" not in err
    assert status_by_tag(Store(results), plan) == {"a": "ok", "b": "failed", "c": "ok"}
    assert hung_pids(log) and not any(map(pid_alive, hung_pids(log)))  # the runner has ended


def test_a_timed_out_job_on_dask_does_not_keep_running_on_its_worker(tmp_path, monkeypatch):
    from distributed import Client, LocalCluster

    spec = hang_spec(tmp_path)
    plan = build_plan(load_spec(spec))
    results, log = tmp_path / "results", tmp_path / "log"
    # an external cluster that outlives the run: its hung worker must end during the run
    monkeypatch.setenv("PYTHONPATH", env_for(log)["PYTHONPATH"])
    monkeypatch.setenv("HEBBX_FAKE_LOG", str(log))
    with (
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        Client(cluster) as client,
    ):
        run = start_run(
            spec,
            results,
            log,
            "--backend",
            "dask",
            "--scheduler",
            cluster.scheduler_address,
            "--timeout",
            "4",
        )
        code, out, err = finish(run, timeout=120)
        assert code == 1, out + err
        assert "failed: fakeexp[default] tag=b: timed out after 4 s" in err, err
        assert status_by_tag(Store(results), plan) == {"a": "ok", "b": "failed", "c": "ok"}
        (pid,) = hung_pids(log)
        wait_for(lambda: not pid_alive(pid), 30)
        # the nanny started a fresh worker in its place
        wait_for(lambda: len(client.scheduler_info()["workers"]) == 2, 30)


def test_a_stopped_runner_s_locks_are_taken_over_by_another(tmp_path):
    spec = fake_spec(tmp_path, tags=["a", "b"], runs=None, steps=8, sleep=0.1)
    plan = build_plan(load_spec(spec))
    results, log = tmp_path / "results", tmp_path / "log"
    base = results / "fakeexp" / "default"
    frozen = start_run(spec, results, log, "-j", "1")
    try:
        wait_for(lambda: mid_job_checkpoints(base, set()))
        os.killpg(frozen.pid, signal.SIGSTOP)  # a frozen runner: alive, holding a lock
        code, out, err = finish(
            start_run(spec, results, log, "-j", "2", "--stale-lock-s", "3"), timeout=60
        )
    finally:
        os.killpg(frozen.pid, signal.SIGKILL)
        frozen.communicate()
    assert code == 0, out + err
    assert "taking it over" in out, out
    assert_stored_exactly_once(Store(results), plan)
    assert stored_values(Store(results), plan) == expected_values(plan)


def test_a_live_runner_s_locks_are_not_taken_over(tmp_path):
    # Its heartbeat keeps the lock fresh, however long the job runs.
    spec = fake_spec(tmp_path, tags=["a"], runs=None, steps=60, sleep=0.1)
    results, log = tmp_path / "results", tmp_path / "log"
    base = results / "fakeexp" / "default"
    first = start_run(spec, results, log, "-j", "1")
    try:
        wait_for(lambda: mid_job_checkpoints(base, set()))
        second = start_run(spec, results, log, "-j", "1", "--stale-lock-s", "3")
        time.sleep(5)  # beyond --stale-lock-s: a take-over would have happened by now
        os.killpg(second.pid, signal.SIGTERM)
        code, out, err = finish(second, timeout=30)
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.communicate()
    assert "taking it over" not in out
    assert "held by another runner" in out
    assert [ln for ln in log_lines(log) if ln.startswith("start")] == ["start a 0"]


# ----------------------------------------------------------------------------- damaged files


def flip(path: Path, start: int, n: int = 64) -> None:
    data = bytearray(path.read_bytes())
    for i in range(start, start + n):
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))


def pyarrow_reason(path: Path) -> str:
    """What pyarrow itself says reading ``path`` with page checksums verified."""
    try:
        pq.read_table(path, page_checksum_verification=True)
    except OSError as exc:
        return str(exc)
    raise AssertionError(f"{path} reads without error")


def test_bit_flips_inside_a_table_file_are_reported_and_run_verify_reruns_the_job(tmp_path):
    spec = fake_spec(tmp_path, tags=["a", "b"], runs=None, rows=200)
    plan = build_plan(load_spec(spec))
    store = Store(tmp_path / "results")
    assert run_plan(plan, store, RunOptions(workers=0)).ok
    job = plan.jobs[1]
    bad = store.table_path("fakeexp", "default", "samples", job.id)
    before = bad.stat().st_size
    flip_table(bad)  # inside a data page; header, footer and magic bytes intact
    assert bad.stat().st_size == before and bad.read_bytes()[-4:] == b"PAR1"
    fresh = Store(store.root, skip_damaged=True)
    table = fresh.read_table("fakeexp", "default", "samples")
    assert set(table["job_id"].to_pylist()) == {plan.jobs[0].id}  # the damaged job left out
    assert any(str(bad) in p and "unreadable" in p for p in fresh.problems), fresh.problems

    def export() -> tuple[int, str, str]:
        return finish(
            subprocess.Popen(
                [
                    str(HEBBX),
                    "export",
                    "fakeexp",
                    "--results",
                    str(store.root),
                    "--out",
                    str(tmp_path / "x"),
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                env=env_for(tmp_path / "log"),
            )
        )

    code, out, err = export()  # refused: one line naming the file and the repair
    reason = pyarrow_reason(bad)
    assert "CRC checksum verification failed" in reason, reason  # a page body, not a header
    assert code == 1 and err.splitlines() == [
        f"{bad}: unreadable ({reason}); repair: hebbx run {spec} --profile default "
        f"--results {store.root} --verify"
    ], err
    assert not (tmp_path / "x").exists()
    code, out, err = finish(start_run(spec, store.root, tmp_path / "log", "-j", "1", "--verify"))
    assert code == 0, err
    code, out, err = export()
    assert code == 0 and not err, err
    assert (
        store.exp_dir("fakeexp", "default") / "corrupt" / "samples" / f"{job.id}.parquet"
    ).is_file()
    assert stored_values(Store(store.root), plan) == expected_values(plan)


def sphere(genomes, _seed):
    return -np.sum((genomes - 0.5) ** 2, axis=1), len(genomes)


def test_a_damaged_evolution_checkpoint_is_set_aside_and_the_run_restarts(tmp_path):
    cfg = CMAConfig(population=6, generations=6, sigma0=0.3)
    seed = np.random.SeedSequence(5)
    reference = run_cmaes(sphere, 4, None, cfg, seed)
    notes: list[str] = []
    ckpt_dir = tmp_path / "ckpt"
    run_cmaes(sphere, 4, None, cfg, seed, ckpt_dir, stop_after=3)
    ckpt = ckpt_dir / CHECKPOINT_NAME
    flip(ckpt, ckpt.stat().st_size // 2, 16)
    resumed = run_cmaes(sphere, 4, None, cfg, seed, ckpt_dir, note=notes.append)
    assert len(notes) == 1 and "is corrupt" in notes[0] and "restarting" in notes[0]
    assert (ckpt_dir / f"{CHECKPOINT_NAME}.corrupt").is_file()
    assert [r.best for r in resumed] == [r.best for r in reference]
    # an intact checkpoint still resumes to the uninterrupted numbers
    other = tmp_path / "other"
    run_cmaes(sphere, 4, None, cfg, seed, other, stop_after=2)
    assert [r.best for r in run_cmaes(sphere, 4, None, cfg, seed, other)] == [
        r.best for r in reference
    ]


# ----------------------------------------------------------------------------- the filesystem


def private_mounts_available() -> bool:
    if shutil.which("unshare") is None or os.geteuid() != 0:
        return False
    return subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode == 0


needs_mounts = pytest.mark.skipif(
    not private_mounts_available(),
    reason="needs `unshare -m` (root) for a real full disk or read-only filesystem",
)


def in_private_mounts(script: str, log: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["unshare", "-m", "sh", "-c", script],
        capture_output=True,
        text=True,
        env=env_for(log),
        timeout=120,
    )


def tree(root: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_mtime_ns, p.stat().st_size) for p in root.rglob("*")
    }


@needs_mounts
def test_run_on_a_read_only_complete_store_succeeds_and_an_incomplete_one_fails_cleanly(tmp_path):
    spec = fake_spec(tmp_path, tags=["a", "b"], runs=None)
    plan = build_plan(load_spec(spec))
    results = tmp_path / "results"
    assert run_plan(plan, Store(results), RunOptions(workers=0)).ok
    ro = f"mount --bind {results} {results} && mount -o remount,ro,bind {results} && "
    done = in_private_mounts(ro + f"{HEBBX} run {spec} --results {results}", tmp_path / "l")
    assert done.returncode == 0, done.stderr
    assert "2 already stored, 0 to run" in done.stdout
    (results / "fakeexp" / "default" / "metadata" / f"{plan.jobs[0].id}.parquet").unlink()
    before = tree(results)
    todo = in_private_mounts(ro + f"{HEBBX} run {spec} --results {results}", tmp_path / "l")
    assert todo.returncode == 1, todo.stdout + todo.stderr
    assert error_lines(todo.stderr) == [
        f"{results / 'fakeexp' / 'default'}: cannot write (Read-only file system)"
    ], todo.stderr
    assert tree(results) == before


@needs_mounts
def test_a_full_disk_stops_the_run_in_one_line_and_leaves_the_store_consistent(tmp_path):
    spec = fake_spec(tmp_path, tags=[f"t{i}" for i in range(12)], runs=None, rows=3000, steps=1)
    plan = build_plan(load_spec(spec))
    results, copy = tmp_path / "results", tmp_path / "copy"
    results.mkdir()
    run = in_private_mounts(
        f"mount -t tmpfs -o size=600k tmpfs {results} && {HEBBX} run {spec} -j 1 "
        f"--results {results}; code=$?; cp -a {results} {copy}; exit $code",
        tmp_path / "l",
    )
    assert run.returncode == 1, run.stdout + run.stderr
    lines = error_lines(run.stderr)
    assert lines[-1].endswith("cannot write (No space left on device)"), run.stderr
    assert "Traceback" not in run.stderr
    store = Store(copy)
    done = store.completed("fakeexp", "default")
    assert 0 < len(done) < len(plan.jobs)
    assert not [p for p in copy.rglob(".*") if p.is_file() and p.name != ".takeover"]
    table = store.read_table("fakeexp", "default", "samples")
    assert set(table["job_id"].to_pylist()) == set(done) and not store.problems
    want = expected_values(plan)
    assert all(want[j] == v for j, v in stored_values(store, plan).items())


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_dask_scheduler_is_one_line_exit_1_and_nothing_written(tmp_path):
    spec = fake_spec(tmp_path, tags=["a"], runs=None)
    results = tmp_path / "results"
    env = {**env_for(tmp_path / "log"), "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"}
    proc = subprocess.run(
        [
            str(HEBBX),
            "run",
            str(spec),
            "--results",
            str(results),
            "--backend",
            "dask",
            "--scheduler",
            f"tcp://127.0.0.1:{free_port()}",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = error_lines(proc.stderr)
    assert len(lines) == 1 and lines[0].startswith("--scheduler: cannot reach tcp://"), lines
    assert not results.exists() or not any(p.is_file() for p in results.rglob("*"))


def test_store_files_respect_the_umask(tmp_path):
    spec = fake_spec(tmp_path, tags=["a"], runs=None)
    results = tmp_path / "results"
    proc = subprocess.run(
        ["sh", "-c", f"umask 002 && {HEBBX} run {spec} -j 1 --results {results}"],
        capture_output=True,
        text=True,
        env=env_for(tmp_path / "log"),
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    files = [p for p in results.rglob("*") if p.is_file()]
    assert {p.name for p in files} >= {"plan.json"}
    assert any(p.parent.name == ".metadata-index" for p in files)  # the appended index
    modes = {str(p.relative_to(results)): stat.S_IMODE(p.stat().st_mode) for p in files}
    assert set(modes.values()) == {0o664}, modes
    assert pq.read_table(next(p for p in files if p.parent.name == "samples")).num_rows
