"""Which CPU kernels a job's arithmetic runs on, pinned so that a job gives the same numbers
on any x86-64 machine with AVX2 (Intel or AMD, AVX2 or AVX-512), and recorded in every job.

Three libraries pick their kernels from the CPU when they load, and their choices change the
last bits of a result (measured; docs/store.md, "Across CPUs"):
- OpenBLAS (numpy's and scipy's; pycma's eigendecompositions): SkylakeX kernels on AVX-512
  parts, Haswell ones on AVX2 parts;
- numpy's own loops, dispatched up to X86_V4 (AVX-512) where the CPU has it;
- torch (MADDPG / MATD3): ATen's vectorised loops by CPU capability, MKL's GEMM by CPU
  vendor and level (MKL on an AMD part differs from MKL_CBWR=AVX2 on the same part).
numba (the simulator) compiles for the host CPU, and its numbers do not depend on which, as
long as the CPU has FMA (every AVX2 part does): hebbx's kernels are written so that LLVM
fuses the same products on every such target (hebbx.core._simd). Compiled for haswell
instead, large worlds ran 7-13% slower on an AMD EPYC (AVX2), for the same numbers; so numba
is recorded, not pinned (its variables are kept in the record when set).

The pin (``HEBBX_KERNELS`` unset or "x86-64-v3") sets each pinned library's own variable to
what every AVX2 CPU has, before the library loads: ``apply()`` runs when ``hebbx`` is first
imported, and spawned workers inherit the variables. A process that loaded numpy before
hebbx cannot be pinned any more; ``pin_problem()`` says so, and a job refuses to run there.
``HEBBX_KERNELS=native`` leaves every library to the CPU (faster on AVX-512; the record says
so). Where the CPU cannot provide the pin (no AVX2, or not x86-64) jobs run native.

This module imports nothing heavy: it runs before numpy loads.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from typing import Any

MODE_VAR = "HEBBX_KERNELS"
PINNED = "x86-64-v3"
NATIVE = "native"
MODES = (PINNED, NATIVE)

# numpy names its AVX-512 dispatch targets differently by version (2.4: X86_V4, AVX512_ICL,
# AVX512_SPR; 1.x-2.3: AVX512F ... AVX512_SPR); names a version does not know are ignored.
NUMPY_AVX512 = (
    "X86_V4 AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL "
    "AVX512_ICL AVX512_SPR AVX512_FP16"
)
PIN_ENV = {
    "OPENBLAS_CORETYPE": "Haswell",
    "NPY_DISABLE_CPU_FEATURES": NUMPY_AVX512,
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
# The variables a record keeps, and re-creates it with (verify_store.py).
KERNEL_VARS = (*PIN_ENV, "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES")
_PIN_FLAGS = ("avx", "avx2", "fma", "f16c", "bmi1", "bmi2", "movbe")
_AVX512_FLAGS = ("avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl")


def mode() -> str:
    """HEBBX_KERNELS as set (an unknown value pins nothing, and jobs refuse it)."""
    return os.environ.get(MODE_VAR, PINNED) or PINNED


def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags as Linux lists them (empty where /proc/cpuinfo is absent)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def cpu_level(flags: frozenset[str] | None = None) -> str:
    """The CPU's SIMD level: "AVX-512", "AVX2", or "other" (older, or not x86-64)."""
    flags = cpu_flags() if flags is None else flags
    if all(f in flags for f in _AVX512_FLAGS) and all(f in flags for f in _PIN_FLAGS):
        return "AVX-512"
    if all(f in flags for f in _PIN_FLAGS):
        return "AVX2"
    return "other"


def can_pin() -> bool:
    return platform.machine().lower() in ("x86_64", "amd64") and cpu_level() != "other"


def apply() -> None:
    """Set the pin's variables (HEBBX_KERNELS unset or x86-64-v3, on a CPU that has AVX2).
    Effective for libraries not loaded yet, in this process and every process it starts."""
    if mode() == PINNED and can_pin():
        os.environ.update(PIN_ENV)


def _blas() -> list[dict[str, Any]]:
    from threadpoolctl import threadpool_info

    return [
        {
            "library": info.get("internal_api"),
            "version": info.get("version"),
            "coretype": info.get("architecture"),
            "file": os.path.basename(info.get("filepath") or ""),
        }
        for info in threadpool_info()
        if info.get("user_api") == "blas"
    ]


def numpy_level() -> str | None:
    """The highest level numpy dispatches its loops to in this process (X86_V3: AVX2)."""
    if "numpy" not in sys.modules:
        return None
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy 1.x
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    on = [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]
    return on[-1] if on else "baseline"


def _torch_level() -> str | None:
    torch = sys.modules.get("torch")
    if torch is None:
        return None
    return str(torch.backends.cpu.get_cpu_capability())


def _numba_target() -> str | None:
    if "numba" not in sys.modules:
        return None
    import numba

    numba.config.reload_config()  # as numba's compiler does before each compile
    if numba.config.CPU_NAME:
        return str(numba.config.CPU_NAME)
    import llvmlite.binding as llvm

    return f"host ({llvm.get_host_cpu_name()})"


def record() -> dict[str, Any]:
    """What this process's arithmetic runs on: a job's metadata column ``kernels``. Libraries
    the process has not loaded are None (torch in a swarm job)."""
    return {
        "mode": mode() if can_pin() else NATIVE,
        "cpu": cpu_level(),
        "blas": _blas(),
        "numpy": numpy_level(),
        "torch": _torch_level(),
        "numba": _numba_target(),
        "env": {var: os.environ[var] for var in KERNEL_VARS if var in os.environ},
    }


def record_json() -> str:
    return json.dumps(record(), sort_keys=True)


def pin_problem() -> str | None:
    """Why this process is not under the pin although it should be, else None."""
    if mode() not in MODES:
        return f"{MODE_VAR}={mode()!r}: expected one of {', '.join(MODES)}"
    if mode() != PINNED or not can_pin():
        return None
    wrong = []
    for var, value in PIN_ENV.items():
        if os.environ.get(var) != value:
            wrong.append(f"{var} is {os.environ.get(var)!r}, not {value!r}")
    for lib in _blas():
        if lib["library"] == "openblas" and lib["coretype"] not in (None, "Haswell"):
            wrong.append(f"OpenBLAS ({lib['file']}) runs {lib['coretype']} kernels")
    level = numpy_level()
    if level is not None and (level == "X86_V4" or "512" in level):
        wrong.append(f"numpy dispatches to {level}")
    torch = _torch_level()
    if torch is not None and torch not in ("AVX2", "DEFAULT"):
        wrong.append(f"torch runs its {torch} kernels")
    if not wrong:
        return None
    return (
        "this process is not under hebbx's kernel pin (" + "; ".join(wrong) + "): numpy, "
        "torch or numba were loaded before hebbx could set their variables. Import hebbx "
        "first (a dask worker: start it with the variables docs/store.md lists), or set "
        f"{MODE_VAR}=native to run on the CPU's own kernels (recorded as such)"
    )


def same_kernels(made: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """How ``now`` differs from ``made`` in what decides a job's numbers (empty: the same):
    the kernel variables, the CPU level where the CPU chose them (native), and each pinned
    library's kernels where both sides had loaded it (numba's host target is not compared:
    see the module's docstring)."""
    out = []
    made_env, now_env = made.get("env") or {}, now.get("env") or {}
    for var in KERNEL_VARS:
        if made_env.get(var) != now_env.get(var):
            out.append(f"{var} {made_env.get(var)!r} -> {now_env.get(var)!r}")
    if made.get("mode") == NATIVE and made.get("cpu") != now.get("cpu"):
        out.append(f"CPU {made.get('cpu')} -> {now.get('cpu')}")
    made_blas = {b["coretype"] for b in made.get("blas") or [] if b.get("coretype")}
    now_blas = {b["coretype"] for b in now.get("blas") or [] if b.get("coretype")}
    if made_blas and now_blas and made_blas != now_blas:
        out.append(f"OpenBLAS {'/'.join(sorted(made_blas))} -> {'/'.join(sorted(now_blas))}")
    for key in ("numpy", "torch"):
        a, b = made.get(key), now.get(key)
        if a is not None and b is not None and a != b:
            out.append(f"{key} {a} -> {b}")
    return out


def env_for(made: dict[str, Any]) -> dict[str, str | None]:
    """The variables that re-create a record's kernels in a new process (None: unset it):
    its own ``env`` under HEBBX_KERNELS=native (the record holds every kernel variable it
    ran with), and the BLAS core type it ran."""
    env: dict[str, str | None] = dict.fromkeys(KERNEL_VARS)
    env.update(made.get("env") or {})
    coretypes = {b["coretype"] for b in made.get("blas") or [] if b.get("coretype")}
    if len(coretypes) == 1 and "OPENBLAS_CORETYPE" not in (made.get("env") or {}):
        env["OPENBLAS_CORETYPE"] = coretypes.pop()
    env[MODE_VAR] = NATIVE
    return env
