"""Provenance of a run: package versions, platform, the machine's floating-point fingerprint and
git revision (R11 of docs/reliability.md; docs/style.md habit 14).

Bit-identity of a run is a promise about one machine: NumPy, OpenBLAS and Numba pick their SIMD
kernels from the CPU at run time, and a different kernel may round differently in the last bit
(which an unstable run then amplifies). :func:`machine_fingerprint` names what picks them, so a
baseline pinned on one machine can say why it differs on another.
"""

from __future__ import annotations

import contextlib
import contextvars
import copy
import functools
import os
import platform
import subprocess
import sys
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path


def _version(*distributions: str) -> str | None:
    for dist in distributions:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return None


#: The distributions whose versions every run records (``provenance()["packages"]``): breve's
#: run-time requirements plus the libraries under them that compute (llvmlite under Numba) and the
#: optional ones that change results (MuJoCo's plant, example-robot-data's robot descriptions).
RECORDED_PACKAGES = ("pin", "coal", "numpy", "scipy", "numba", "llvmlite", "pyarrow", "trimesh", "embreex",
                     "pydantic", "pyyaml", "typer", "rich", "matplotlib", "dask", "distributed", "viser",
                     "threadpoolctl", "mujoco", "example-robot-data")

#: Environment variables that change which SIMD kernels NumPy, OpenBLAS and Numba run. Thread
#: counts are left out: Dask's nanny sets OMP_NUM_THREADS=1 in the process that starts a cluster,
#: and OpenBLAS splits no product of the sizes a mission computes (9 x 9 to 12 x 12).
FINGERPRINT_ENVIRONMENT = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "NPY_DISABLE_CPU_FEATURES",
                           "NPY_ENABLE_CPU_FEATURES", "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES")


def package_versions() -> dict[str, str | None]:
    """``{distribution: version or None if not installed}`` for :data:`RECORDED_PACKAGES`.

    Read once per process (a copy each call): the versions of the packages this process imported,
    which a later install does not change in it (reading the 20 distributions' metadata costs
    ~30 ms, paid once per campaign worker, not per case)."""
    return dict(_package_versions())


@functools.cache
def _pinocchio_version() -> str | None:
    """Once per process, as :func:`package_versions` (~0.8 ms a read)."""
    return _version("pin", "pinocchio")


@functools.cache
def _package_versions() -> dict[str, str | None]:
    return {dist: _version(dist) for dist in RECORDED_PACKAGES}


def machine_fingerprint() -> dict:
    """What decides this machine's floating-point results, beyond the package versions.

    Read once per process (a copy each call): NumPy, OpenBLAS and Numba pick their kernels when
    they load, so the environment variables read later would not change them in this process
    either (threadpoolctl's scan of the loaded libraries costs a few ms, paid once per worker).

    Returns:
        ``{"machine": "x86_64", "numpy_simd": NumPy's dispatch targets this process runs (its
        baseline plus the ones found, e.g. ``["X86_V2", "X86_V3"]``), "cpu_features": the CPU
        features NumPy sees, sorted, "blas": [``"openblas 0.3.30 Haswell"`` per loaded BLAS, from
        threadpoolctl], "numba_cpu": the CPU name Numba compiles for, "environment": the
        :data:`FINGERPRINT_ENVIRONMENT` variables that are set}``. Two machines with the same
        fingerprint and the same :func:`package_versions` run the same kernels.
    """
    return copy.deepcopy(_machine_fingerprint())


@functools.cache
def _machine_fingerprint() -> dict:
    import scipy.linalg  # noqa: F401  (loads SciPy's BLAS, so threadpoolctl lists it)
    from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__

    blas = []
    try:
        import threadpoolctl

        for lib in threadpoolctl.threadpool_info():
            if lib.get("user_api") == "blas":
                blas.append(f"{lib.get('internal_api')} {lib.get('version')} {lib.get('architecture')}")
    except ImportError:  # an environment without it: say so rather than guess
        blas.append("unknown (threadpoolctl not installed)")
    numba_cpu = os.environ.get("NUMBA_CPU_NAME")
    if not numba_cpu:
        try:
            import llvmlite.binding as llvm

            numba_cpu = llvm.get_host_cpu_name()
        except ImportError:
            numba_cpu = None
    return {
        "machine": platform.machine(),
        "numpy_simd": [*__cpu_baseline__, *(t for t in __cpu_dispatch__ if __cpu_features__.get(t))],
        "cpu_features": sorted(k for k, on in __cpu_features__.items() if on),
        "blas": sorted(blas),
        "numba_cpu": numba_cpu,
        "environment": {k: os.environ[k] for k in FINGERPRINT_ENVIRONMENT if k in os.environ},
    }


def fingerprint_differences(pinned: dict, here: dict) -> list[str]:
    """One line per fingerprint field that differs, e.g. ``"numpy_simd: pinned only ['X86_V4']"``
    or ``"numba_cpu: 'skylake-avx512' pinned, 'znver3' here"``; empty when they agree. A field
    missing on one side counts as different."""
    out = []
    for key in sorted(set(pinned) | set(here)):
        a, b = pinned.get(key), here.get(key)
        if a == b:
            continue
        if isinstance(a, list) and isinstance(b, list):
            only = [f"pinned only {[x for x in a if x not in b]}" if any(x not in b for x in a) else "",
                    f"here only {[x for x in b if x not in a]}" if any(x not in a for x in b) else ""]
            out.append(f"{key}: " + ", ".join(o for o in only if o))
        else:
            out.append(f"{key}: {a!r} pinned, {b!r} here")
    return out


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


#: The git state read once per (campaign session, directory) in this process, while a
#: :func:`session_git` block is open (a campaign worker runs every case of its session in it).
_SESSION: contextvars.ContextVar[str | None] = contextvars.ContextVar("breve_git_session", default=None)
_SESSION_GIT: dict[tuple[str, str], tuple[str | None, str | None]] = {}


@contextlib.contextmanager
def session_git(session: str) -> Iterator[None]:
    """Within the block, :func:`provenance` asks git once per directory for ``session`` (a campaign
    session's id) in this process, and reuses the answer: a campaign's cases record the revision
    and dirty flag their worker found at its first case, without two git calls (~7 ms) per case.
    The code a worker runs is what it imported, so an edit after its first case would not change
    what it runs either; outside a block every call asks git."""
    token = _SESSION.set(session)
    try:
        yield
    finally:
        _SESSION.reset(token)


def _git_state(cwd: Path) -> tuple[str | None, str | None]:
    """``(HEAD sha or None, porcelain status or None)`` of the checkout at ``cwd``."""
    session = _SESSION.get()
    key = None if session is None else (session, str(cwd.resolve()))
    if key is not None and key in _SESSION_GIT:
        return _SESSION_GIT[key]
    revision = _git(["rev-parse", "HEAD"], cwd)
    status = _git(["status", "--porcelain", "--untracked-files=no"], cwd) if revision else None
    if key is not None:
        _SESSION_GIT[key] = (revision, status)
    return revision, status


def provenance(cwd: Path | str | None = None) -> dict:
    """Versions and revision to store in a run's manifest.

    Args:
        cwd: directory whose git revision is recorded; default the current working directory.

    Returns:
        ``{"python", "numpy", "pinocchio", "pyarrow", "breve": version strings (None if not
        installed), "packages": :func:`package_versions`, "machine": :func:`machine_fingerprint`,
        "platform": platform string, "git_revision": HEAD sha or None outside a git checkout (or
        without git), "git_dirty": True/False, None outside git}``.
    """
    import numpy
    import pyarrow

    import breve

    cwd = Path.cwd() if cwd is None else Path(cwd)
    revision, status = _git_state(cwd)
    return {
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        # Read from the distribution metadata: importing pinocchio costs ~0.5 s.
        "pinocchio": _pinocchio_version(),
        "pyarrow": pyarrow.__version__,
        "breve": breve.__version__,
        "packages": package_versions(),
        "machine": machine_fingerprint(),
        "platform": f"{platform.platform()} ({sys.implementation.name})",
        "git_revision": revision,
        "git_dirty": None if status is None else bool(status),
    }
