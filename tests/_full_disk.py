"""A real full disk for tests: a small tmpfs mounted in ``tmp_path``, and a filler file that takes
every byte left on it.

``mount -t tmpfs`` needs root (CI runs as root). Where mounting is not permitted the tests that use
:func:`small_tmpfs` are skipped, except under CI (the ``CI`` environment variable set), where they
fail: there a skip would hide that the full-disk paths went untested.
"""

from __future__ import annotations

import errno
import os
import subprocess
from pathlib import Path

import pytest

#: Filler chunks [bytes]: large first, then down to one byte, so that the disk ends full to the
#: last allocation unit (a 4 KiB page on tmpfs).
_CHUNKS = (1 << 20, 1 << 16, 1 << 12, 1 << 8, 1)


def _mount(mountpoint: Path, size: str) -> None:
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(mountpoint)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        why = f"cannot mount a tmpfs at {mountpoint} (needs root): {proc.stderr.strip() or proc.returncode}"
        if os.environ.get("CI"):
            pytest.fail(why)
        pytest.skip(why)


def _unmount(mountpoint: Path) -> None:
    if subprocess.run(["umount", str(mountpoint)], capture_output=True).returncode != 0:
        # Something still holds a file open on it (a failed test's writer): detach it lazily.
        subprocess.run(["umount", "-l", str(mountpoint)], check=True)


@pytest.fixture
def small_tmpfs(tmp_path):
    """Factory: ``small_tmpfs(size="4m", name="disk")`` mounts a tmpfs of that size (mount's
    syntax: ``4m``, ``512k``) at ``tmp_path / name`` and returns it; every mount is undone on
    teardown."""
    mounted: list[Path] = []

    def mount(size: str = "4m", name: str = "disk") -> Path:
        mountpoint = tmp_path / name
        mountpoint.mkdir()
        _mount(mountpoint, size)
        mounted.append(mountpoint)
        return mountpoint

    yield mount
    for mountpoint in reversed(mounted):
        _unmount(mountpoint)


def fill(disk: Path, name: str = "filler.bin", leave: int = 0) -> Path:
    """Write ``disk / name`` until the file system holding ``disk`` has no byte left (ENOSPC at
    one byte), then give back ``leave`` bytes (the filler truncated by that much); returns the
    filler's path (delete it to give all the space back)."""
    path = disk / name
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        for chunk in _CHUNKS:
            block = bytes(chunk)
            while True:
                try:
                    os.write(fd, block)
                except OSError as exc:
                    if exc.errno != errno.ENOSPC:
                        raise
                    break
    finally:
        os.close(fd)
    assert os.statvfs(disk).f_bavail == 0, f"{disk} is not full after filling"
    if leave:
        os.truncate(path, path.stat().st_size - leave)
    return path


def leftovers(root: Path) -> list[str]:
    """Temp files (``*.tmp``) and empty directories under ``root``, relative: what a failed write
    must not leave behind."""
    found = [str(p.relative_to(root)) for p in root.rglob("*.tmp")]
    found += [str(p.relative_to(root)) for p in root.rglob("*") if p.is_dir() and not any(p.iterdir())]
    return sorted(found)
