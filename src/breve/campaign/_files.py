"""Small file helpers of the campaign package: atomic JSON, a lock on the campaign folder."""

from __future__ import annotations

import fcntl
import json
import math
import os
from pathlib import Path
from typing import Any

from breve.errors import BreveError
from breve.runlog._atomic import fsync_dir, publish_bytes

__all__ = ["CampaignError", "jsonable", "write_json", "read_json", "DirLock", "fsync_dir"]


class CampaignError(BreveError):
    """A campaign cannot run as asked (its folder holds another campaign, is locked, ...)."""


def jsonable(obj: Any) -> Any:
    """Plain strict-JSON data: NaN/inf become None, tuples lists, numpy scalars Python numbers."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item) and getattr(obj, "shape", None) == ():
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: Path, obj: Any) -> None:
    """Publish ``obj`` as indented strict JSON at ``path`` atomically (temp, fsync, replace)."""
    publish_bytes(Path(path), (json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n").encode())


def read_json(path: Path) -> Any:
    return json.loads(Path(path).read_text(encoding="utf-8"))


class DirLock:
    """Exclusive ``flock`` on ``<folder>/.campaign.lock``: one driver per campaign folder.

    The file exists only while a driver holds it: it is removed (while still locked) when the
    driver leaves, whether the campaign succeeded or raised. A file left by a driver that was
    killed holds no lock and is taken over. Since a driver may remove the file between another's
    ``open`` and ``flock``, a lock is held only if the path still names the locked file (else the
    open is retried). Advisory and per host (an NFS mount may not honour it); it keeps two
    drivers on one machine from running the same cases into the same folder.
    """

    def __init__(self, folder: Path):
        self.path = Path(folder) / ".campaign.lock"
        self._fd: int | None = None

    def __enter__(self) -> DirLock:
        for _ in range(100):   # each retry means another driver released the lock meanwhile
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise CampaignError(f"{self.path.parent}: another campaign driver is running into this folder; "
                                    "wait for it or choose another out_dir (a script that calls run_campaign at its top level starts "
                                    "one in each Dask worker: put the call under `if __name__ == \"__main__\":`)") from None
            if self._names(fd):
                break
            os.close(fd)   # locked a file its holder had already removed: open the new one
        else:
            raise CampaignError(f"{self.path}: could not lock it (it keeps being removed and recreated)")
        self._fd = fd
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        return self

    def _names(self, fd: int) -> bool:
        """The lock path still refers to the file open as ``fd``."""
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            return False
        mine = os.fstat(fd)
        return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            try:
                self.path.unlink(missing_ok=True)   # before unlocking: no one can hold a removed file
            finally:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
                os.close(self._fd)
                self._fd = None
