"""Provenance of a run: package versions, platform and git revision (R11, STYLE habit 14)."""

from __future__ import annotations

import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path


def _version(*distributions: str) -> str | None:
    for dist in distributions:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return None


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def provenance(cwd: Path | str | None = None) -> dict:
    """Versions and revision to store in a run's manifest.

    Args:
        cwd: directory whose git revision is recorded; default the current working directory.

    Returns:
        ``{"python", "numpy", "pinocchio", "pyarrow", "breve": version strings (None if not
        installed), "platform": platform string, "git_revision": HEAD sha or None outside a git
        checkout (or without git), "git_dirty": True/False, None outside git}``.
    """
    import numpy
    import pyarrow

    import breve

    cwd = Path.cwd() if cwd is None else Path(cwd)
    revision = _git(["rev-parse", "HEAD"], cwd)
    status = _git(["status", "--porcelain", "--untracked-files=no"], cwd) if revision else None
    return {
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        # Read from the distribution metadata: importing pinocchio costs ~0.5 s.
        "pinocchio": _version("pin", "pinocchio"),
        "pyarrow": pyarrow.__version__,
        "breve": breve.__version__,
        "platform": f"{platform.platform()} ({sys.implementation.name})",
        "git_revision": revision,
        "git_dirty": None if status is None else bool(status),
    }
