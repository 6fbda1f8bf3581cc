"""Reader of run directories written by :class:`breve.runlog.RunWriter`.

Only segments listed in the manifest are read: a segment renamed into place just before a crash,
but not yet listed, is ignored, and so are temp files. Each listed segment is checked against its
sha256 and its step column against the manifest before any of its values are returned.

Corrupt segments: a listed segment that is missing, does not match its sha256, or does not decode
to the manifest's schema and steps is *corrupt*; its values are never returned. By default
(``open_run(run_dir)``) the reader returns the contiguous intact prefix: every signal holds the
steps ``0 .. n_steps - 1`` of the segments before the first corrupt one, :attr:`RunReader.n_steps`
says how many, :attr:`RunReader.corrupt_segments` names every corrupt segment (segments after
the first corrupt one are checked too, but not returned: signals have no gaps), and
:attr:`RunReader.coverage_note` says it in one line, e.g. ``"steps 0-2399 of 3000 read; segment
seg_000004.parquet corrupt (sha256 mismatch)"``, also emitted once as a
:class:`~breve.runlog.errors.CorruptSegmentWarning`. With ``open_run(run_dir, strict=True)``
every data access raises :class:`RunLogError` instead; :meth:`RunReader.verify` and
:meth:`RunReader.array_hashes` (bit-identity checks must cover the whole run) are always strict.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from breve.runlog.errors import CorruptSegmentWarning, RunLogError
from breve.runlog.schema import SignalSpec, from_arrow
from breve.runlog.writer import FORMAT, FORMAT_VERSION, SEGMENT_DIR

# Manifest status -> reader status. A manifest still saying "running" means the writer died
# without a word (SIGKILL, power loss) or is still writing; "interrupted" means a signal (SIGINT,
# SIGTERM) stopped the run on purpose and the writer closed it (see the manifest's "interrupt").
_STATUS = {"running": "incomplete", "complete": "complete", "diverged": "diverged", "failed": "failed",
           "interrupted": "interrupted"}


def open_run(run_dir: Path | str, *, strict: bool = False) -> RunReader:
    """Open a run directory for reading. Raises :class:`RunLogError` naming the path if it is
    missing, has no readable manifest, or the manifest's segment list is inconsistent.

    Args:
        run_dir: the run directory.
        strict: refuse the data of a run with any corrupt segment (every data access raises
            :class:`RunLogError` naming them) instead of returning its intact prefix; see the
            module docstring.
    """
    return RunReader(run_dir, strict=strict)


@dataclass(frozen=True)
class CorruptSegment:
    """A segment listed in ``manifest.json`` whose values the reader does not return.

    Attributes:
        name: file name inside ``segments/`` (e.g. ``"seg_000004.parquet"``).
        first_step: first step it should hold.
        n_steps: steps it should hold.
        reason: short cause: ``"missing"``, ``"unreadable"``, ``"sha256 mismatch"``, ``"schema
            mismatch"`` or ``"step column mismatch"``.
        detail: the full message, naming the file.
    """

    name: str
    first_step: int
    n_steps: int
    reason: str
    detail: str

    @property
    def steps(self) -> str:
        """The steps it should hold, ``"a-b"``."""
        return f"{self.first_step}-{self.first_step + self.n_steps - 1}"


class _Corrupt(Exception):
    def __init__(self, reason: str, detail: str):
        super().__init__(detail)
        self.reason, self.detail = reason, detail


def _read_json(path: Path, what: str) -> dict:
    try:
        obj = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunLogError(f"{what} is missing; this is not a complete run directory", path) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunLogError(f"{what} is unreadable or corrupt ({exc})", path) from None
    if not isinstance(obj, dict):
        raise RunLogError(f"{what} must hold a JSON object, got {type(obj).__name__}", path)
    return obj


class RunReader:
    """Read access to one run directory.

    Args:
        run_dir: the run directory.
        strict: raise on any data access when a segment is corrupt (see :func:`open_run`).

    Attributes:
        path: the run directory.
        manifest: the parsed ``manifest.json``.
        spec: the parsed ``spec.json``.
        summary: the parsed ``summary.json``, or None if the run wrote none.
        segments: the manifest's segment records (name, first_step, n_steps, sha256, bytes).
        strict: as given.

    Segments are read, checked and decoded together on the first data access (a signal,
    :attr:`n_steps`, :attr:`corrupt_segments`, ...); the manifest-level attributes need no segment.
    """

    def __init__(self, run_dir: Path | str, *, strict: bool = False):
        self.path = Path(run_dir)
        self.strict = bool(strict)
        if not self.path.is_dir():
            raise RunLogError("run directory does not exist (or is not a directory)", self.path)
        self.manifest = _read_json(self.path / "manifest.json", "manifest.json")
        if self.manifest.get("format") != FORMAT:
            raise RunLogError(f"manifest.json is not a {FORMAT} manifest", self.path)
        version = self.manifest.get("format_version")
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise RunLogError(f"manifest.json has no valid format_version (got {version!r})", self.path)
        if version > FORMAT_VERSION:
            raise RunLogError(f"manifest.json is format_version {version}, newer than this breve reads "
                              f"(up to {FORMAT_VERSION}): upgrade breve to read it", self.path)
        if self.manifest.get("status") not in _STATUS:
            raise RunLogError(f"manifest.json has unknown status {self.manifest.get('status')!r}", self.path)
        self.spec = _read_json(self.path / "spec.json", "spec.json")
        summary_path = self.path / "summary.json"
        self.summary = _read_json(summary_path, "summary.json") if summary_path.exists() else None
        schema = self.manifest.get("schema") or {}
        self._schema = {name: SignalSpec.from_json(name, obj) for name, obj in schema.items()}
        self.segments: list[dict] = list(self.manifest.get("segments", []))
        expected = 0
        for seg in self.segments:
            if seg.get("first_step") != expected or not isinstance(seg.get("n_steps"), int) or seg["n_steps"] < 1:
                raise RunLogError(
                    f"manifest.json lists segment {seg.get('name')!r} at step {seg.get('first_step')} with "
                    f"{seg.get('n_steps')} steps; expected contiguous segments from step {expected}",
                    self.path,
                )
            expected += seg["n_steps"]
        self._n_listed = expected
        if self.manifest.get("status") != "running" and self.manifest.get("n_steps") != expected:
            raise RunLogError(
                f"manifest.json says n_steps={self.manifest.get('n_steps')} but its segments hold {expected}",
                self.path,
            )
        self._arrays: dict[str, np.ndarray] | None = None
        self._corrupt: tuple[CorruptSegment, ...] = ()

    @property
    def status(self) -> str:
        """``"complete"``, ``"diverged"``, ``"failed"``, ``"interrupted"`` (a signal stopped the run
        and its writer closed it; see :attr:`interrupt`) or ``"incomplete"`` (the writer died
        without closing it, or is still running)."""
        return _STATUS[self.manifest["status"]]

    @property
    def interrupt(self) -> dict | None:
        """For an ``interrupted`` run, the manifest's record of it: ``signal`` (``"SIGINT"``,
        ``"SIGTERM"``), ``step`` (steps run when the loop stopped) and, when :func:`breve.run`
        wrote it, ``t`` [s] (simulated time reached) and ``received`` (UTC time of the signal)."""
        return self.manifest.get("interrupt")

    @property
    def error(self) -> dict | None:
        """The error record given to ``close()``, if any: ``field``, ``index``, ``step``,
        ``message`` for a divergence; ``type``, ``message``, ``step`` for a failure (a write that
        failed mid-run: ``type`` ``"RunLogError"``, ``message`` naming the file and the OS error)."""
        return self.manifest.get("error")

    @property
    def n_steps_listed(self) -> int:
        """Steps in the segments listed in the manifest (published), corrupt or not; read from the
        manifest alone."""
        return self._n_listed

    @property
    def n_steps(self) -> int:
        """Steps every signal holds: all listed steps, or the contiguous intact prefix when a
        segment is corrupt (see :attr:`corrupt_segments`)."""
        return len(self._load()["step"])

    @property
    def corrupt_segments(self) -> tuple[CorruptSegment, ...]:
        """Every listed segment found corrupt, in step order (empty for an intact run). Never
        raises for corruption, also with ``strict``."""
        self._load(check=False)
        return self._corrupt

    @property
    def intact(self) -> bool:
        """True when every listed segment is intact (``n_steps == n_steps_listed``)."""
        return not self.corrupt_segments

    @property
    def coverage_note(self) -> str | None:
        """None for an intact run, else one line saying which steps were read and which segments
        are corrupt, e.g. ``"steps 0-2399 of 3000 read; segment seg_000004.parquet corrupt
        (sha256 mismatch)"``."""
        corrupt = self.corrupt_segments
        if not corrupt:
            return None
        n, total = len(self._arrays["step"]), self._n_listed
        head = f"steps 0-{n - 1} of {total} read" if n else f"no step of {total} read"
        note = "; ".join([head, *(f"segment {c.name} corrupt ({c.reason}, steps {c.steps})" for c in corrupt)])
        unread = total - n - sum(c.n_steps for c in corrupt)
        if unread:
            note += (f"; {unread} steps of intact segments after the first corrupt one are not read "
                     "(signals have no gaps)")
        return note

    @property
    def schema(self) -> dict[str, SignalSpec]:
        return dict(self._schema)

    def signals(self) -> list[str]:
        """Signal names, in column order (the ``step`` column is not a signal)."""
        return list(self._schema)

    def signal(self, name: str) -> np.ndarray:
        """``(n_steps, *shape)`` read-only array of one signal: the listed segments concatenated,
        up to the first corrupt one (:attr:`corrupt_segments`; with ``strict``, RunLogError)."""
        if name not in self._schema:
            raise RunLogError(f"no signal '{name}' in this run; it has {self.signals()}", self.path)
        return self._load()[name]

    def steps(self) -> np.ndarray:
        """``(n_steps,)`` int64 step indices (0, 1, ... by construction, checked on load)."""
        return self._load()["step"]

    def array_hashes(self) -> dict[str, str]:
        """sha256 hex of each signal's bytes (C order, native byte order) for bit-identity checks.

        Always strict: raises :class:`RunLogError` when a segment is corrupt, since the hashes of
        a prefix would pass for those of a shorter run."""
        self.verify()
        return {name: hashlib.sha256(np.ascontiguousarray(self.signal(name)).tobytes()).hexdigest()
                for name in self._schema}

    def verify(self) -> None:
        """Load and check every listed segment now (sha256, step column, dtypes); raise
        RunLogError naming every corrupt one (also without ``strict``)."""
        self._load(check=False)
        if self._corrupt:
            raise self._corrupt_error()

    # ---- loading -------------------------------------------------------------------------------

    def _corrupt_error(self) -> RunLogError:
        details = "; ".join(c.detail for c in self._corrupt)
        return RunLogError(f"{self.coverage_note}. {details}. Rerun the mission to get the whole run back "
                           "(open_run(..., strict=False) reads the intact prefix)", self.path)

    def _load(self, check: bool = True) -> dict[str, np.ndarray]:
        """Every signal's arrays (and ``"step"``), read once. Every listed segment is read and
        hashed, so that all corrupt ones are named; only the intact prefix is decoded and kept.
        ``check``: raise when strict and a segment is corrupt."""
        if self._arrays is None:
            parts: dict[str, list[np.ndarray]] = {name: [] for name in ("step", *self._schema)}
            corrupt = []
            for seg in self.segments:
                try:
                    data = self._segment_bytes(seg)
                    decoded = None if corrupt else self._decode_segment(seg, data)
                except _Corrupt as exc:
                    corrupt.append(CorruptSegment(str(seg["name"]), seg["first_step"], seg["n_steps"],
                                                  exc.reason, exc.detail))
                    continue
                if decoded is not None:
                    for name, arr in decoded.items():
                        parts[name].append(arr)
            arrays = {"step": np.concatenate(parts["step"]) if parts["step"] else np.zeros(0, np.int64)}
            for name, spec in self._schema.items():
                arrays[name] = (np.concatenate(parts[name]) if parts[name]
                                else np.zeros((0, *spec.shape), dtype=spec.dtype))
            for arr in arrays.values():
                arr.flags.writeable = False
            self._arrays, self._corrupt = arrays, tuple(corrupt)
            if corrupt and not self.strict:   # returning a prefix: say so once, never silently
                warnings.warn(CorruptSegmentWarning(f"{self.path}: {self.coverage_note}"), stacklevel=3)
        if check and self.strict and self._corrupt:
            raise self._corrupt_error()
        return self._arrays

    def _segment_bytes(self, seg: dict) -> bytes:
        path = self.path / SEGMENT_DIR / str(seg["name"])
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise _Corrupt("missing", f"{path}: segment listed in manifest.json is missing") from None
        except OSError as exc:
            raise _Corrupt("unreadable", f"{path}: segment listed in manifest.json cannot be read ({exc})") from None
        digest = hashlib.sha256(data).hexdigest()
        if digest != seg.get("sha256"):
            raise _Corrupt("sha256 mismatch", f"{path}: segment is corrupt: sha256 {digest} does not match "
                                              f"{seg.get('sha256')} in manifest.json")
        return data

    def _decode_segment(self, seg: dict, data: bytes) -> dict[str, np.ndarray]:
        path = self.path / SEGMENT_DIR / str(seg["name"])
        try:
            table = pq.read_table(pa.BufferReader(data))
            out = {"step": table.column("step").to_numpy().astype(np.int64, copy=False)}
            for name, spec in self._schema.items():
                out[name] = from_arrow(spec, table.column(name))
        except (pa.ArrowException, KeyError, ValueError) as exc:
            raise _Corrupt("schema mismatch", f"{path}: segment does not match the manifest schema ({exc})") from None
        first, n = seg["first_step"], seg["n_steps"]
        if not np.array_equal(out["step"], np.arange(first, first + n)):
            raise _Corrupt("step column mismatch", f"{path}: segment step column is not {first}..{first + n - 1} "
                                                   "as listed")
        return out
