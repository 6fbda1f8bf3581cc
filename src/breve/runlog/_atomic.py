"""Atomic publication of files: temp name in the same folder, fsync, ``os.replace``, folder fsync.

After :func:`publish_bytes` returns, a reader sees either no file or the complete file, also after a
SIGKILL or a power cut (provided the file system honours fsync). Temp names start with ``.`` and end
with ``.tmp``; readers ignore them.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import wait
from pathlib import Path

from breve._kept import Kept


def _open_dir(path: Path) -> int:
    return os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))


def _written(path: Path, data: bytes) -> int:
    """A descriptor of ``path`` (created or truncated) with ``data`` written, not yet fsynced."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
    except BaseException:
        os.close(fd)
        raise
    return fd


def _synced(fd: int) -> None:
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    """fsync a directory so that renames and creations inside it are durable."""
    _synced(_open_dir(path))


def write_synced(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` (created or truncated) and fsync it; not atomic on its own."""
    _synced(_written(path, data))


def write_all_synced(files: list[tuple[Path, bytes]], folders: list[Path]) -> None:
    """Write each ``(path, data)`` (created or truncated), then fsync the files and ``folders``
    together, from a thread each: the flushes overlap on the disk (three small files and two
    folders in ~2 flushes' time instead of 5). Returns once every one is durable; the first error
    is raised after all have finished. Not atomic on its own."""
    fds = []
    try:
        for path, data in files:
            fds.append(_written(path, data))
        for folder in folders:
            fds.append(_open_dir(folder))
        futures = [_syncing().submit(os.fsync, fd) for fd in fds]
        wait(futures)   # every fsync done before any descriptor is closed, whichever failed
        for future in futures:
            future.result()
    finally:
        for fd in fds:
            os.close(fd)


_POOL = None
_POOL_PID = None


def _syncing():
    """The threads :func:`write_all_synced` fsyncs from (made on first use; fsync releases the
    GIL), made again in a forked child, which inherits the pool but not its threads."""
    global _POOL, _POOL_PID
    if _POOL is None or _POOL_PID != os.getpid():
        from concurrent.futures import ThreadPoolExecutor

        _POOL, _POOL_PID = ThreadPoolExecutor(max_workers=6, thread_name_prefix="breve-fsync"), os.getpid()
    return _POOL


def publish_bytes(path: Path, data: bytes) -> None:
    """Publish ``data`` at ``path`` atomically and durably (temp -> fsync -> replace -> dir fsync)."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        write_synced(tmp, data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def json_bytes(obj) -> bytes:
    """Strict JSON (NaN and infinities are refused: R8 of docs/reliability.md), indented, UTF-8,
    trailing newline: ``json.dumps(obj, indent=2)``'s text, to the byte.

    The standard library indents in pure Python (~0.5 ms a manifest); its C encoder does not
    indent but is 4x faster. A mapping's indented text is its entries' texts joined, and an
    entry's is fixed by its compact text, so each entry's indented text is kept per process by
    its compact one: what a run's manifests and a campaign's cases repeat (the schema, the
    controller's record, the provenance) is indented once (0.56 -> 0.25 ms a reference manifest)."""
    if not isinstance(obj, dict) or not obj:
        return (json.dumps(obj, indent=2, allow_nan=False) + "\n").encode()
    parts = [_ENTRIES.get(json.dumps({key: value}, separators=(",", ":"), allow_nan=False),
                          lambda: json.dumps({key: value}, indent=2)[2:-2])
             for key, value in obj.items()]
    return ("{\n" + ",\n".join(parts) + "\n}\n").encode()


#: :func:`json_bytes`'s indented text of an entry (``"  \"key\": ..."``) by its compact text (a
#: case adds ~20: its times, seed, counts and scores).
_ENTRIES: Kept[str] = Kept(256)
