"""The CPU kernel pin (hebbx.core.kernels): a hebbx process runs OpenBLAS's Haswell kernels,
numpy's loops up to X86_V3 and torch's AVX2 kernels whatever its environment asked for, and
leaves numba's target alone; every job records what it ran on; a process off the pin, or a resume
on other kernels than the checkpoint's, refuses; a published store takes no job made from
uncommitted code unless asked."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hebbx.cli import app
from hebbx.core import kernels
from hebbx.runner import JobPayload, execute_job
from hebbx.store import Store

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not kernels.can_pin(), reason="the pin needs an x86-64 AVX2 CPU")

# What a child reports: OpenBLAS's core types, numpy's enabled X86_V3 / AVX-512 loops, torch's
# capability and numba's target, read from the libraries themselves (threadpoolctl, numpy's
# feature table, torch.backends, numba.config after a compile), not from hebbx.
REPORT = """
import json, sys
first = sys.argv[1]
if first == "numpy":
    import numpy
import hebbx, numpy, torch, numba, threadpoolctl
from numpy._core._multiarray_umath import __cpu_features__ as f
numba.njit(lambda x: x + 1)(1)
print(json.dumps({
    "blas": sorted({i["architecture"] for i in threadpoolctl.threadpool_info()
                    if i["user_api"] == "blas"}),
    "v3": f["X86_V3"], "v4": f.get("X86_V4", False),
    "torch": torch.backends.cpu.get_cpu_capability(),
    "numba": numba.config.CPU_NAME,
}))
"""
# Variables asking for other kernels than the pin's, each valid on any AVX2 CPU.
OTHER_KERNELS = {
    "OPENBLAS_CORETYPE": "Sandybridge",
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 " + kernels.NUMPY_AVX512,  # up to X86_V2 only
    "ATEN_CPU_CAPABILITY": "default",
    "NUMBA_CPU_NAME": "generic",
}


def _child(code: str, *args: str, **env: str) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k not in kernels.KERNEL_VARS}
    base.pop(kernels.MODE_VAR, None)
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        env={**base, "PYTHONPATH": str(REPO), **env},
        capture_output=True,
        text=True,
        cwd=REPO,
    )


def _report(*args: str, **env: str) -> dict:
    done = _child(REPORT, *(args or ("hebbx",)), **env)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_a_hebbx_process_runs_the_pinned_kernels_whatever_its_environment_asks():
    pinned = _report(**OTHER_KERNELS)
    assert pinned == {
        "blas": ["Haswell"],
        "v3": True,
        "v4": False,
        "torch": "AVX2",
        "numba": "generic",  # recorded, not pinned: its numbers do not depend on it
    }


def test_native_leaves_the_kernels_to_the_environment():
    native = _report(**OTHER_KERNELS, HEBBX_KERNELS="native")
    assert native["blas"] == ["Sandybridge"]
    assert native["v3"] is False and native["torch"] == "DEFAULT"
    assert native["numba"] == "generic"


ONE_JOB = """
import json, sys, tempfile
if sys.argv[1] == "numpy":
    import numpy
import hebbx
import tests.fake_tasks
from hebbx.runner import JobPayload, execute_job
with tempfile.TemporaryDirectory() as ckpt:
    out = execute_job(JobPayload("j", "fake", {"steps": 1}, 1, (), ckpt, (), 0))
print(json.dumps({"status": out.status, "error": out.error, "kernels": out.kernels}))
"""


def test_a_job_in_a_process_that_loaded_other_kernels_first_refuses_to_run():
    # numpy (and OpenBLAS with it) loaded before hebbx could pin them: Sandybridge kernels
    done = _child(ONE_JOB, "numpy", OPENBLAS_CORETYPE="Sandybridge")
    out = json.loads(done.stdout)
    assert out["status"] == "failed" and out["kernels"] is None
    assert "KernelMismatch" in out["error"] and "OpenBLAS" in out["error"]
    assert "Sandybridge" in out["error"]
    fine = json.loads(_child(ONE_JOB, "hebbx", OPENBLAS_CORETYPE="Sandybridge").stdout)
    assert fine["status"] == "ok", fine["error"]
    assert {b["coretype"] for b in json.loads(fine["kernels"])["blas"]} == {"Haswell"}


def _fake(ckpt: Path) -> JobPayload:
    import tests.fake_tasks  # noqa: F401  (registers "fake")

    return JobPayload("j", "fake", {"steps": 2}, 1, (), str(ckpt), (), 0)


def test_a_resume_on_other_kernels_than_its_checkpoints_refuses(tmp_path):
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    made = kernels.record()
    made["env"] = {**made["env"], "OPENBLAS_CORETYPE": "SkylakeX"}
    made["blas"] = [{**b, "coretype": "SkylakeX"} for b in made["blas"]]
    (ckpt / "kernels.json").write_text(json.dumps(made))
    out = execute_job(_fake(ckpt))
    assert out.status == "failed"
    last = out.error.strip().splitlines()[-1]
    assert "checkpoint was made on other CPU kernels" in last
    assert "OPENBLAS_CORETYPE 'SkylakeX' -> 'Haswell'" in last
    assert "OPENBLAS_CORETYPE='SkylakeX'" in last  # how to resume it where it can


def test_a_resume_on_the_same_kernels_runs_and_a_new_job_records_them(tmp_path):
    ckpt = tmp_path / "ckpt"
    out = execute_job(_fake(ckpt))
    assert out.status == "ok", out.error
    written = json.loads((ckpt / "kernels.json").read_text())
    assert written["env"]["OPENBLAS_CORETYPE"] == "Haswell" and written["mode"] == "x86-64-v3"
    again = execute_job(_fake(ckpt))  # its checkpoint files are still there: a resume
    assert again.status == "ok", again.error


SPEC = """
[experiment]
name = "pinexp"
kind = "fake"
seed = 3
plugins = ["tests.fake_tasks"]
[settings]
steps = 1
[matrix]
run = 2
"""


def _spec(tmp_path: Path) -> Path:
    spec = tmp_path / "pinexp.toml"
    spec.write_text(SPEC)
    return spec


def test_every_stored_job_records_its_kernels_and_the_store_reads_them(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(REPO))
    results = tmp_path / "results"
    res = CliRunner().invoke(app, ["run", str(_spec(tmp_path)), "--results", str(results)])
    assert res.exit_code == 0, res.output
    rows = Store(results).metadata("pinexp", "default").to_pylist()
    assert len(rows) == 2
    for row in rows:
        ran = json.loads(row["kernels"])
        assert ran["mode"] == "x86-64-v3" and ran["numpy"] == "X86_V3"
        assert {b["coretype"] for b in ran["blas"]} == {"Haswell"}
        assert ran["env"]["MKL_CBWR"] == "AVX2"
        assert not row["allow_dirty"]


def _dirty(monkeypatch) -> None:
    import hebbx.runner.run as run_module

    real = run_module.provenance
    monkeypatch.setattr(run_module, "provenance", lambda: {**real(), "git_commit": "0123abc+dirty"})


def test_a_published_store_refuses_jobs_from_uncommitted_code(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(REPO))
    _dirty(monkeypatch)
    results = tmp_path / "results"
    results.mkdir()
    (results / "PUBLISHED").write_text("published\n")
    runner = CliRunner()
    res = runner.invoke(app, ["run", str(_spec(tmp_path)), "--results", str(results)])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert any("uncommitted changes" in ln and "--allow-dirty" in ln for ln in lines)
    assert sorted(p.name for p in results.iterdir()) == ["PUBLISHED"]  # nothing written
    res = runner.invoke(
        app, ["run", str(_spec(tmp_path)), "--results", str(results), "--allow-dirty"]
    )
    assert res.exit_code == 0, res.output
    rows = Store(results).metadata("pinexp", "default").to_pylist()
    assert [r["allow_dirty"] for r in rows] == [True, True]
    assert {r["git_commit"] for r in rows} == {"0123abc+dirty"}


def test_an_unpublished_store_takes_jobs_from_uncommitted_code(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(REPO))
    _dirty(monkeypatch)
    results = tmp_path / "results"
    res = CliRunner().invoke(app, ["run", str(_spec(tmp_path)), "--results", str(results)])
    assert res.exit_code == 0, res.output
    rows = Store(results).metadata("pinexp", "default").to_pylist()
    assert [r["allow_dirty"] for r in rows] == [False, False]


def test_a_recorded_kernel_set_is_recreated_from_its_variables():
    made = kernels.record()
    made["env"] = {"OPENBLAS_CORETYPE": "Sandybridge"}
    env = kernels.env_for(made)
    assert env["OPENBLAS_CORETYPE"] == "Sandybridge" and env["HEBBX_KERNELS"] == "native"
    assert all(env[v] is None for v in kernels.KERNEL_VARS if v != "OPENBLAS_CORETYPE")
    back = _report(**{k: v for k, v in env.items() if v is not None})
    assert back["blas"] == ["Sandybridge"]
