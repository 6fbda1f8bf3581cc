"""Reader of run directories written by :class:`breve.runlog.RunWriter`.

Only segments listed in the manifest are read: a segment renamed into place just before a crash,
but not yet listed, is ignored, and so are temp files. Each listed segment is checked against its
sha256 and its step column against the manifest before any of its values are returned.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from breve.runlog.errors import RunLogError
from breve.runlog.schema import SignalSpec, from_arrow
from breve.runlog.writer import FORMAT, FORMAT_VERSION, SEGMENT_DIR

# Manifest status -> reader status. A manifest still saying "running" means the writer died
# without a word (SIGKILL, power loss) or is still writing; "interrupted" means a signal (SIGINT,
# SIGTERM) stopped the run on purpose and the writer closed it (see the manifest's "interrupt").
_STATUS = {"running": "incomplete", "complete": "complete", "diverged": "diverged", "failed": "failed",
           "interrupted": "interrupted"}


def open_run(run_dir: Path | str) -> RunReader:
    """Open a run directory for reading. Raises :class:`RunLogError` naming the path if it is
    missing, has no readable manifest, or the manifest's segment list is inconsistent."""
    return RunReader(run_dir)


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

    Attributes:
        path: the run directory.
        manifest: the parsed ``manifest.json``.
        spec: the parsed ``spec.json``.
        summary: the parsed ``summary.json``, or None if the run wrote none.
    """

    def __init__(self, run_dir: Path | str):
        self.path = Path(run_dir)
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
        self._n_steps = expected
        if self.manifest.get("status") != "running" and self.manifest.get("n_steps") != expected:
            raise RunLogError(
                f"manifest.json says n_steps={self.manifest.get('n_steps')} but its segments hold {expected}",
                self.path,
            )
        self._arrays: dict[str, np.ndarray] | None = None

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
        """The error record given to ``close()`` (field, index, step, message), if any."""
        return self.manifest.get("error")

    @property
    def n_steps(self) -> int:
        """Steps in the published segments."""
        return self._n_steps

    @property
    def schema(self) -> dict[str, SignalSpec]:
        return dict(self._schema)

    def signals(self) -> list[str]:
        """Signal names, in column order (the ``step`` column is not a signal)."""
        return list(self._schema)

    def signal(self, name: str) -> np.ndarray:
        """``(n_steps, *shape)`` read-only array of one signal, all listed segments concatenated."""
        if name not in self._schema:
            raise RunLogError(f"no signal '{name}' in this run; it has {self.signals()}", self.path)
        return self._load()[name]

    def steps(self) -> np.ndarray:
        """``(n_steps,)`` int64 step indices (0, 1, ... by construction, checked on load)."""
        return self._load()["step"]

    def array_hashes(self) -> dict[str, str]:
        """sha256 hex of each signal's bytes (C order, native byte order) for bit-identity checks."""
        return {name: hashlib.sha256(np.ascontiguousarray(self.signal(name)).tobytes()).hexdigest()
                for name in self._schema}

    def verify(self) -> None:
        """Load every listed segment now (sha256, step column, dtypes); raise RunLogError if bad."""
        self._load()

    # ---- loading -------------------------------------------------------------------------------

    def _load(self) -> dict[str, np.ndarray]:
        if self._arrays is None:
            parts: dict[str, list[np.ndarray]] = {name: [] for name in ("step", *self._schema)}
            for seg in self.segments:
                for name, arr in self._load_segment(seg).items():
                    parts[name].append(arr)
            arrays = {"step": np.concatenate(parts["step"]) if self.segments else np.zeros(0, np.int64)}
            for name, spec in self._schema.items():
                arrays[name] = (np.concatenate(parts[name]) if self.segments
                                else np.zeros((0, *spec.shape), dtype=spec.dtype))
            for arr in arrays.values():
                arr.flags.writeable = False
            self._arrays = arrays
        return self._arrays

    def _load_segment(self, seg: dict) -> dict[str, np.ndarray]:
        path = self.path / SEGMENT_DIR / str(seg["name"])
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise RunLogError(f"segment listed in manifest.json cannot be read ({exc})", path) from None
        digest = hashlib.sha256(data).hexdigest()
        if digest != seg.get("sha256"):
            raise RunLogError(
                f"segment is corrupt: sha256 {digest} does not match {seg.get('sha256')} in manifest.json",
                path,
            )
        try:
            table = pq.read_table(pa.BufferReader(data))
            out = {"step": table.column("step").to_numpy().astype(np.int64, copy=False)}
            for name, spec in self._schema.items():
                out[name] = from_arrow(spec, table.column(name))
        except (pa.ArrowException, KeyError, ValueError) as exc:
            raise RunLogError(f"segment does not match the manifest schema ({exc})", path) from None
        first, n = seg["first_step"], seg["n_steps"]
        if not np.array_equal(out["step"], np.arange(first, first + n)):
            raise RunLogError(f"segment step column is not {first}..{first + n - 1} as listed", path)
        return out
