"""Crash-safe writer of a run directory (R8, R10 and R11 of docs/reliability.md).

Layout of a run directory::

    <run_dir>/
      manifest.json        status, created/closed time, caller's provenance, schema, segments
      spec.json            the resolved spec
      spec.yaml            (optional) the spec as the user wrote it
      summary.json         (optional) written by close()
      segments/
        seg_000000.parquet steps [0, segment_steps)
        seg_000001.parquet steps [segment_steps, 2 segment_steps)
        seg_000001.state   (with a checkpoint) the mission's state at the end of segment 1
        ...

Checkpoints. Given ``checkpoint`` (a callable returning the mission's state as bytes, or None
when there is none to give), the writer publishes it beside each segment as ``seg_NNNNNN.state``
(but the last of a run closed ``complete`` or ``diverged``, which no resume continues),
after the segment and before the manifest that lists both (the segment's record carries the
state's name, sha256 and size); the states of the last :data:`KEEP_STATES` segments are kept, older
ones deleted once the manifest no longer lists them. :meth:`RunWriter.reopen` continues a run from
the end of one of its segments (``breve run --resume``).

Publication order makes every state a reader can observe consistent:

1. The directory is prepared under a hidden temp name next to ``run_dir`` (spec files and a
   ``running`` manifest, all fsynced) and renamed into place, so ``run_dir`` either does not exist
   or has a manifest.
2. Each full segment is written to ``segments/.seg_NNNNNN.parquet.tmp``, fsynced, renamed and the
   folder fsynced; only then is the manifest, listing the segment with its sha256, replaced the same
   way. A crash between the two leaves an unlisted segment, which readers ignore.
3. ``close()`` publishes the open partial segment (the same way: only whole, accepted records
   are ever buffered), then ``summary.json``, then the final manifest, the first to list that
   last segment (a manifest of its own just before would add two fsyncs and an encoding a run).

A SIGKILL therefore loses at most the steps buffered since the last published segment
(fewer than ``segment_steps``) and the run reads as ``incomplete``. A run stopped on purpose by a
signal (SIGINT, SIGTERM: see :func:`breve.run`) is closed with status ``interrupted`` and loses
nothing: its manifest's ``interrupt`` record says which signal and at which step.

A write that fails (disk full, I/O error) raises :class:`RunLogError` naming the file; the run is
then closed with status ``failed`` and that error in the manifest (``close()`` does it whatever
status it was asked for, then raises), keeping every segment published so far (the steps buffered
since are lost; the error record says how many). So that the final manifest can still be written
on a full disk, the writer holds ``.space-reserve.tmp`` (:data:`RESERVE_BYTES`, or twice the
manifest if larger) from the start and deletes it just before the final manifest is written.
If even that write fails, the error says so and the run reads as ``incomplete``.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
from collections.abc import Callable, Mapping
from datetime import datetime, timezone
from operator import attrgetter, itemgetter
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from breve.runlog._atomic import fsync_dir, json_bytes, publish_bytes, write_all_synced
from breve.runlog.errors import NonFiniteRecordError, RecordSchemaError, RunLogError
from breve.runlog.schema import SignalSpec, infer_signal, to_arrow

FORMAT = "breve.runlog"
#: 1: the first format; 2: adds the final status ``interrupted`` with its ``interrupt`` record
#: (SIGINT/SIGTERM). Readers read every version up to theirs and refuse newer ones.
FORMAT_VERSION = 2
FINAL_STATUSES = ("complete", "diverged", "failed", "interrupted")
#: The final statuses ``breve run --resume`` continues (a complete or diverged run it refuses):
#: only a run closing as one of these publishes a state beside its last segment.
RESUMABLE_STATUSES = ("failed", "interrupted")
RESERVED_KEYS = frozenset(
    {"format", "format_version", "status", "created", "closed", "segment_steps", "schema", "n_steps",
     "segments", "error", "interrupt", "resumed"}
)
#: Segments whose mission state is kept (the last one's and the one before, should the last
#: segment be found corrupt).
KEEP_STATES = 2
SEGMENT_DIR = "segments"
#: Hidden file of disk space held for the final manifest (a temp name: readers ignore it).
RESERVE_NAME = ".space-reserve.tmp"
#: Its least size [bytes]; a mission's manifest is ~9 KB with 4 segments, ~+150 B per segment.
RESERVE_BYTES = 64 * 1024

# Value types accepted without conversion on the fast path, per stored dtype. ``bool`` is not an
# ``int`` here (``type(True) is bool``), so a flag never lands silently in a numeric signal.
_SCALAR_TYPES = {
    "float64": frozenset({float, int, np.float64, np.float32, np.float16, np.int64, np.int32, np.int16, np.int8}),
    "int64": frozenset({int, np.int64, np.int32, np.int16, np.int8, np.uint32, np.uint16, np.uint8}),
    "bool": frozenset({bool, np.bool_}),
}
_ARRAY_KINDS = {"float64": "fiu", "int64": "iu", "bool": "b"}


_SHAPE = attrgetter("shape")


def _getter(names) -> Callable[[Mapping], tuple] | None:
    """A C-level getter of ``names`` from a record, always returning a tuple (None: no names)."""
    names = tuple(names)
    if not names:
        return None
    if len(names) == 1:
        get = itemgetter(names[0])
        return lambda record: (get(record),)
    return itemgetter(*names)


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _chained(exc: RunLogError, more: str) -> RunLogError:
    """``exc`` with ``more`` said after it, same path (one line for the command line)."""
    out = RunLogError(f"{exc}; {more}")
    out.path, out.detail = exc.path, f"{exc.detail}; {more}"
    return out


def state_name(index: int) -> str:
    """File name of the mission state at the end of segment ``index``."""
    return f"seg_{index:06d}.state"


def segment_name(index: int) -> str:
    """File name of segment ``index`` inside ``segments/``."""
    return f"seg_{index:06d}.parquet"


class RunWriter:
    """Writes one run: a step record at a time, published in Parquet segments.

    Args:
        run_dir: directory to create; it must not exist or be empty.
        spec: the resolved spec, a JSON-serializable mapping (or a pydantic model, dumped in JSON
            mode); written to ``spec.json``.
        manifest: caller's provenance merged at the top level of ``manifest.json``: package
            versions (see :func:`breve.runlog.provenance`), seed, integrator, ``dt`` [s], ...
            Strict JSON; keys reserved by the format (``status``, ``segments``, ...) are refused.
        segment_steps: steps per published segment file; a SIGKILL loses fewer than this many.
        spec_yaml: optional source text of the spec, written verbatim to ``spec.yaml``.
        checkpoint: called at each segment's publication; the bytes it returns (the mission's
            state at the segment's end) are published beside the segment, None publishes none.

    Use as a context manager: leaving the block normally closes with ``"complete"`` (unless
    :meth:`close` was called), a :class:`NonFiniteRecordError` closes with ``"diverged"`` and its
    field/index/step, a ``KeyboardInterrupt`` with ``"interrupted"`` (``interrupt``: the signal,
    ``SIGINT`` unless the exception's ``signal`` attribute says otherwise, and the step), and any
    other exception with ``"failed"``; the exception is re-raised.
    """

    def __init__(self, run_dir: Path | str, spec: Mapping, manifest: Mapping | None = None,
                 segment_steps: int = 500, *, spec_yaml: str | None = None,
                 checkpoint: Callable[[], bytes | None] | None = None):
        self.run_dir = Path(run_dir)
        self._checkpoint = checkpoint
        self._expected_schema = None   # a reopened run's schema, which its records must keep
        if not isinstance(segment_steps, int) or isinstance(segment_steps, bool) or segment_steps < 1:
            raise RunLogError(f"segment_steps must be a positive int, got {segment_steps!r}", self.run_dir)
        self.segment_steps = segment_steps
        manifest = dict(manifest or {})
        clash = sorted(RESERVED_KEYS & manifest.keys())
        if clash:
            raise RunLogError(f"manifest keys {clash} are reserved by the run-log format; rename them", self.run_dir)
        if hasattr(spec, "model_dump"):
            spec = spec.model_dump(mode="json")
        spec_bytes = self._strict_json(spec, "spec")
        self._manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "status": "running",
            "created": _now(),
            **manifest,
            "segment_steps": segment_steps,
            "schema": None,
            "n_steps": 0,
            "segments": [],
        }
        manifest_bytes = self._strict_json(self._manifest, "manifest")

        self._specs: list[SignalSpec] | None = None
        self._names: frozenset[str] = frozenset()
        self._slots: list[tuple] = []
        self._fast: list[tuple] = []
        self._blocks: dict[str, np.ndarray] = {}
        self._fblock: np.ndarray | None = None
        self._fill = 0           # steps buffered in the open segment
        self._published = 0      # steps in published segments
        self._closed = False
        self._reserve_bytes = RESERVE_BYTES   # size of RESERVE_NAME, 0 once released
        self._open_directory(spec_bytes, manifest_bytes, spec_yaml)

    # ---- opening -------------------------------------------------------------------------------

    def _strict_json(self, obj, what: str) -> bytes:
        try:
            return json_bytes(obj)
        except (TypeError, ValueError) as exc:
            raise RunLogError(
                f"{what} is not strict JSON ({exc}); pass plain dicts/lists/str/finite numbers", self.run_dir
            ) from None

    def _open_directory(self, spec_bytes: bytes, manifest_bytes: bytes, spec_yaml: str | None) -> None:
        run_dir = self.run_dir
        if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
            raise RunLogError("run directory already exists and is not empty; choose a new run_dir", run_dir)
        parent = run_dir.parent
        parent.mkdir(parents=True, exist_ok=True)
        # Prepared under a hidden name and renamed into place: run_dir never exists without a
        # manifest. A SIGKILL here leaves only the hidden staging folder behind.
        stage = parent / f".{run_dir.name}.opening-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            stage.mkdir()
            (stage / SEGMENT_DIR).mkdir()
            # not fsynced: its bytes are never read, and the space is held from the write on
            (stage / RESERVE_NAME).write_bytes(bytes(RESERVE_BYTES))
            files = [(stage / "spec.json", spec_bytes), (stage / "manifest.json", manifest_bytes)]
            if spec_yaml is not None:
                files.insert(1, (stage / "spec.yaml", spec_yaml.encode()))
            write_all_synced(files, [stage / SEGMENT_DIR, stage])   # all durable before the rename
            os.rename(stage, run_dir)   # replaces an empty run_dir; fails if it was filled meanwhile
        except OSError as exc:
            shutil.rmtree(stage, ignore_errors=True)
            raise RunLogError(f"cannot create the run directory: {exc}", run_dir) from exc
        fsync_dir(parent)
        self._segment_dir = run_dir / SEGMENT_DIR

    @classmethod
    def reopen(cls, run_dir: Path | str, keep: int, resumed: Mapping,
               checkpoint: Callable[[], bytes | None] | None = None) -> RunWriter:
        """Continue a run (killed, interrupted or failed) after its first ``keep`` segments.

        The manifest is republished first, status ``running``, listing those segments and a
        ``resumed`` record more (``resumed``: a strict-JSON mapping, e.g. the step and the time);
        then the later segments, their states and ``summary.json`` are deleted (a crash in between
        leaves files that no manifest lists). The next records must have the run's schema.

        Raises:
            RunLogError: no readable manifest, or ``keep`` outside the run's segments.
        """
        self = cls.__new__(cls)
        self.run_dir = Path(run_dir)
        path = self.run_dir / "manifest.json"
        try:
            manifest = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise RunLogError(f"cannot reopen the run: manifest.json is unreadable ({exc})", path) from None
        segments = list(manifest.get("segments") or [])
        if not 0 <= keep <= len(segments):
            raise RunLogError(f"cannot keep {keep} segments of a run that has {len(segments)}", self.run_dir)
        kept, later = segments[:keep], segments[keep:]
        for key in ("closed", "error", "interrupt"):
            manifest.pop(key, None)
        manifest.update(status="running", segments=kept, n_steps=sum(e["n_steps"] for e in kept))
        manifest["resumed"] = [*manifest.get("resumed", []), dict(resumed)]
        self._strict_json(manifest, "manifest")
        self.segment_steps = int(manifest["segment_steps"])
        self._manifest = manifest
        self._checkpoint = checkpoint
        self._expected_schema = manifest.get("schema") if kept else None
        self._unfix_schema()
        self._fill = 0
        self._published = manifest["n_steps"]
        self._closed = False
        self._segment_dir = self.run_dir / SEGMENT_DIR
        self._reserve_bytes = 0
        try:
            (self.run_dir / RESERVE_NAME).write_bytes(bytes(RESERVE_BYTES))
            self._reserve_bytes = RESERVE_BYTES
        except OSError:
            pass   # a full disk: the resume goes on without its reserve (a failure is still recorded if it can be)
        self._write_manifest()
        listed = {e["name"] for e in kept} | {e["state"]["name"] for e in kept if "state" in e}
        for entry in later:
            for name in (entry["name"], (entry.get("state") or {}).get("name")):
                if name and name not in listed:
                    (self._segment_dir / name).unlink(missing_ok=True)
        (self.run_dir / "summary.json").unlink(missing_ok=True)
        return self

    # ---- schema --------------------------------------------------------------------------------

    def _fix_schema(self, record: Mapping) -> None:
        """Preallocate the segment buffer from the first record: one (segment_steps, width) block
        per dtype, each signal a (segment_steps, *shape) view into it, so that the finiteness check
        of a whole record is one call on one float row.

        Within a block the array signals come first and the scalars after them (the columns keep
        the record's order), so that :meth:`append` fills a row with one ``np.concatenate`` of
        the arrays and one assignment of the scalars instead of one NumPy call per signal."""
        if not isinstance(record, Mapping) or not record:
            raise RecordSchemaError("a record is a non-empty mapping of signal name to value", self.run_dir)
        specs = [infer_signal(name, value) for name, value in record.items()]
        widths = {dtype: sum(s.size for s in specs if s.dtype == dtype) for dtype in ("float64", "int64", "bool")}
        blocks = {d: np.zeros((self.segment_steps, w), dtype=d) for d, w in widths.items()}
        offsets = {}
        for dtype in widths:
            off = 0
            for s in sorted((s for s in specs if s.dtype == dtype), key=lambda s: s.shape == ()):
                offsets[s.name] = off
                off += s.size
        slots = []
        for s in specs:
            off = offsets[s.name]
            block = blocks[s.dtype]
            if s.shape == ():
                view = block[:, off]
            else:   # splitting the contiguous last axis: always a view, never a copy
                view = block[:, off:off + s.size].reshape((self.segment_steps, *s.shape))
            assert np.shares_memory(view, block)
            slots.append((s.name, view, s.shape, s.dtype, _SCALAR_TYPES[s.dtype], _ARRAY_KINDS[s.dtype], off, s.size))
        fast = []
        for dtype, block in blocks.items():
            arrays = sorted((s for s in specs if s.dtype == dtype and s.shape != ()), key=lambda s: offsets[s.name])
            scalars = sorted((s for s in specs if s.dtype == dtype and s.shape == ()), key=lambda s: offsets[s.name])
            if arrays or scalars:
                fast.append((block, _getter(s.name for s in arrays), [np.ndarray] * len(arrays),
                             [s.shape for s in arrays], tuple(len(s.shape) != 1 for s in arrays),
                             sum(s.size for s in arrays), _getter(s.name for s in scalars), _SCALAR_TYPES[dtype]))
        self._specs = specs
        self._names = frozenset(s.name for s in specs)
        self._slots = slots
        self._fast = fast
        self._blocks = blocks
        self._fblock = blocks["float64"] if widths["float64"] else None

    def _unfix_schema(self) -> None:
        self._specs, self._names, self._slots, self._blocks, self._fblock = None, frozenset(), [], {}, None
        self._fast = []

    @property
    def schema(self) -> dict[str, SignalSpec] | None:
        """Signal specs by name, in column order; None before the first accepted record."""
        return None if self._specs is None else {s.name: s for s in self._specs}

    # ---- appending -----------------------------------------------------------------------------

    @property
    def n_steps(self) -> int:
        """Steps accepted so far (published and buffered)."""
        return self._published + self._fill

    @property
    def closed(self) -> bool:
        return self._closed

    def append(self, record: Mapping[str, float | int | bool | np.ndarray]) -> None:
        """Log one step.

        Args:
            record: signal name -> value. The first accepted record fixes names, dtypes and shapes;
                each value must then have the same shape (``()`` for scalars) and a compatible
                dtype (ints are accepted in float signals, nothing else is converted).

        Raises:
            RecordSchemaError: a name is missing or extra, or a shape/dtype differs.
            NonFiniteRecordError: a float value is NaN or infinite; nothing of the record is kept.
        """
        if self._closed:
            raise RunLogError("append() after close()", self.run_dir)
        if self._fill == self.segment_steps:   # a previous flush failed: retry it first
            self._flush()
        first = self._specs is None
        if first:
            self._fix_schema(record)
            if self._expected_schema is not None and \
                    {sp.name: sp.to_json() for sp in self._specs} != self._expected_schema:
                self._unfix_schema()
                raise RecordSchemaError("the resumed run's records do not have the signals of the run it "
                                        "continues (another code version?)", self.run_dir)
        i = self._fill
        try:
            try:
                same_keys = record.keys() == self._names
            except AttributeError:
                raise RecordSchemaError(f"a record is a mapping of signal name to value, got {type(record).__name__}",
                                        self.run_dir) from None
            if not same_keys:
                self._key_error(record)
            if not self._fill_fast(record, i):
                self._fill_checked(record, i)
            fblock = self._fblock
            if fblock is not None and not np.isfinite(fblock[i]).all():
                self._non_finite(i)
        except BaseException:
            for block in self._blocks.values():
                block[i] = 0   # nothing of a refused record stays in the buffer
            if first:
                self._unfix_schema()
            raise
        self._fill = i + 1
        if self._fill == self.segment_steps:
            self._flush()

    def _fill_fast(self, record: Mapping, i: int) -> bool:
        """Row ``i`` from a record whose arrays have exactly their stored dtype and shape and whose
        scalars are of an accepted type (what a simulation loop sends): per block one
        ``np.concatenate`` of the arrays and one assignment of the scalars. False (nothing
        guaranteed about the row) when a value needs :meth:`_fill_checked`'s conversions or
        errors."""
        for block, arrays_of, plain, shapes, flatten, width, scalars_of, scalar_types in self._fast:
            row = block[i]
            if arrays_of is not None:
                values = arrays_of(record)
                # plain ndarrays only (np.matrix and other subclasses take the checked path), each
                # of exactly its signal's shape (a size-preserving mix-up would shift columns);
                # map() with a C callable: one pass each, no Python frame per value
                if list(map(type, values)) != plain or list(map(_SHAPE, values)) != shapes:
                    return False
                if True in flatten:
                    values = [v.reshape(-1) if f else v for v, f in zip(values, flatten)]
                try:
                    # casting "no": only the block's own dtype goes in unconverted (checked before
                    # anything is written); anything else takes the checked path's rules
                    np.concatenate(values, out=row[:width], casting="no")
                except TypeError:
                    return False
            if scalars_of is not None:
                scalars = scalars_of(record)
                if not set(map(type, scalars)) <= scalar_types:
                    return False
                row[width:] = scalars
        return True

    def _fill_checked(self, record: Mapping, i: int) -> None:
        """Row ``i`` signal by signal, converting what may be converted and refusing the rest."""
        for name, view, shape, dtype, scalar_types, kinds, _, _ in self._slots:
            value = record[name]
            if type(value) is np.ndarray:
                if value.shape != shape or value.dtype.kind not in kinds:
                    self._value_error(name, value, shape, dtype)
                view[i] = value
            elif type(value) in scalar_types and shape == ():
                view[i] = value
            else:
                view[i] = self._coerce(name, value, shape, dtype)

    def _key_error(self, record) -> None:
        keys = set(record.keys()) if isinstance(record, Mapping) else set()
        missing, extra = sorted(self._names - keys), sorted(keys - self._names)
        raise RecordSchemaError(
            f"record at step {self.n_steps} does not match the schema fixed by the first record: "
            f"missing {missing}, extra {extra}; every record must carry the same signals",
            self.run_dir,
        )

    def _value_error(self, name, value, shape, dtype) -> None:
        got = np.asarray(value)
        raise RecordSchemaError(
            f"signal '{name}' at step {self.n_steps}: got {got.dtype} of shape {got.shape}, the first record "
            f"fixed {dtype} of shape {shape}",
            self.run_dir,
        )

    def _coerce(self, name, value, shape, dtype):
        """Slow path: lists, tuples, NumPy scalars of other types; refuses lossy conversions."""
        arr = np.asarray(value)
        if arr.shape != shape or arr.dtype.kind not in _ARRAY_KINDS[dtype]:
            self._value_error(name, arr, shape, dtype)
        return arr

    def _non_finite(self, i: int) -> None:
        for name, _view, _shape, dtype, _, _, off, size in self._slots:
            if dtype != "float64":
                continue
            row = self._fblock[i, off:off + size]
            bad = np.flatnonzero(~np.isfinite(row))
            if bad.size:
                raise NonFiniteRecordError(name, int(bad[0]), self.n_steps, float(row[bad[0]]))
        raise AssertionError("non-finite row without a non-finite signal")  # unreachable

    # ---- publishing ----------------------------------------------------------------------------

    def _flush(self, manifest: bool = True, state: bool = True) -> list[str]:
        """Publish the buffered steps as the next segment, with (``state``) the checkpoint's state
        beside it, then (``manifest``) the manifest listing it. Returns the names of the older states the manifest no longer lists: deleted here once
        it is published, or left to the caller (``manifest=False``: :meth:`close`, whose final
        manifest follows, deletes them after it)."""
        n = self._fill
        if n == 0:
            return []
        first_step = self._published
        fields = [pa.field("step", pa.int64(), nullable=False)]
        columns = [pa.array(np.arange(first_step, first_step + n, dtype=np.int64))]
        for spec, slot in zip(self._specs, self._slots):
            field, column = to_arrow(spec, slot[1][:n])
            fields.append(field)
            columns.append(column)
        table = pa.Table.from_arrays(columns, schema=pa.schema(fields, metadata={"format": FORMAT}))
        sink = pa.BufferOutputStream()
        # No dictionary encoding (floats rarely repeat). Snappy: half the cost of zstd for a few
        # percent more bytes on float data (measured 1.9 vs 3.9 ms per 500 x 30-signal segment).
        pq.write_table(table, sink, compression="snappy", use_dictionary=False)
        data = sink.getvalue().to_pybytes()
        name = segment_name(len(self._manifest["segments"]))
        try:
            publish_bytes(self._segment_dir / name, data)
        except OSError as exc:
            raise RunLogError(f"cannot publish segment {name}: {exc}", self.run_dir) from exc
        entry = {"name": name, "first_step": first_step, "n_steps": n, "sha256": hashlib.sha256(data).hexdigest(),
                 "bytes": len(data)}
        dropped = self._publish_state(entry) if state else []
        self._manifest["segments"].append(entry)
        self._manifest["schema"] = {s.name: s.to_json() for s in self._specs}
        self._manifest["n_steps"] = first_step + n
        self._published = first_step + n
        self._fill = 0
        if not manifest:
            return dropped
        self._write_manifest()
        self._unlink_states(dropped)
        return []

    def _unlink_states(self, names: list[str]) -> None:
        for old in names:   # no longer listed: a crash before this leaves a file readers ignore
            (self._segment_dir / old).unlink(missing_ok=True)

    def _publish_state(self, entry: dict) -> list[str]:
        """Publish the checkpoint's bytes beside the segment ``entry`` (recorded in it); the names
        of the older states the manifest stops listing (to delete once it is published)."""
        if self._checkpoint is None:
            return []
        state = self._checkpoint()
        if state is None:
            return []
        name = state_name(len(self._manifest["segments"]))
        try:
            publish_bytes(self._segment_dir / name, state)
        except OSError as exc:
            raise RunLogError(f"cannot publish the mission state {name}: {exc}", self.run_dir) from exc
        entry["state"] = {"name": name, "sha256": hashlib.sha256(state).hexdigest(), "bytes": len(state)}
        listed = [e for e in self._manifest["segments"] if "state" in e]
        return [e.pop("state")["name"] for e in listed[:max(0, len(listed) + 1 - KEEP_STATES)]]

    def _write_manifest(self, final: bool = False) -> None:
        """Publish the manifest. ``final``: release the space reserve first (the last write)."""
        data = json_bytes(self._manifest)
        if final:
            self._release_reserve()
        try:
            publish_bytes(self.run_dir / "manifest.json", data)
        except OSError as exc:
            raise RunLogError(f"cannot publish manifest.json: {exc}", self.run_dir) from exc
        if not final and 2 * len(data) > self._reserve_bytes:   # once per doubling, never per step
            self._grow_reserve(2 * len(data))

    def _release_reserve(self) -> None:
        if self._reserve_bytes:
            (self.run_dir / RESERVE_NAME).unlink(missing_ok=True)
            self._reserve_bytes = 0

    def _grow_reserve(self, size: int) -> None:
        """Best effort: a disk too full to grow the reserve keeps the one it has."""
        try:
            with open(self.run_dir / RESERVE_NAME, "r+b") as fh:
                fh.seek(0, os.SEEK_END)
                fh.write(bytes(size - fh.tell()))
            self._reserve_bytes = size
        except OSError:
            pass

    # ---- closing -------------------------------------------------------------------------------

    def close(self, status: str, summary: Mapping | None = None, error: Mapping | None = None,
              interrupt: Mapping | None = None) -> None:
        """Publish the open segment, ``summary.json`` (if given) and the final manifest.

        Args:
            status: ``"complete"``, ``"diverged"``, ``"failed"`` or ``"interrupted"`` (stopped on
                purpose by a signal, every accepted step published).
            summary: strict-JSON mapping written to ``summary.json`` (e.g. a scorecard).
            error: strict-JSON mapping stored as the manifest's ``error``, e.g.
                ``{"field": "v", "index": 3, "step": 1200, "message": "..."}``
                (:meth:`NonFiniteRecordError.to_error` builds one).
            interrupt: strict-JSON mapping stored as the manifest's ``interrupt`` (only with
                ``"interrupted"``), e.g. ``{"signal": "SIGTERM", "step": 410, "t": 12.3}``.
        """
        if self._closed:
            raise RunLogError("close() called twice", self.run_dir)
        if status not in FINAL_STATUSES:
            raise RunLogError(f"status must be one of {FINAL_STATUSES}, got {status!r}", self.run_dir)
        if interrupt is not None and status != "interrupted":
            raise RunLogError(f"an interrupt record goes with status 'interrupted', not {status!r}", self.run_dir)
        summary_bytes = None if summary is None else self._strict_json(dict(summary), "summary")
        if error is not None:
            error = dict(error)
            self._strict_json(error, "error")
        if interrupt is not None:
            interrupt = dict(interrupt)
            self._strict_json(interrupt, "interrupt")
        dropped: list[str] = []
        try:
            # the last segment without a manifest of its own: the final one lists it (a crash
            # before that loses this segment only, as a crash before any segment's manifest would)
            # and no state beside it where the run closes as what no resume continues
            dropped = self._flush(manifest=False, state=status in RESUMABLE_STATUSES)
            if summary_bytes is not None:
                try:
                    publish_bytes(self.run_dir / "summary.json", summary_bytes)
                except OSError as exc:
                    raise RunLogError(f"cannot publish summary.json: {exc}", self.run_dir) from exc
        except RunLogError as exc:   # a write failed: the run cannot close as `status`
            self._close_failed(exc, status, error)
        self._manifest["status"] = status
        self._manifest["closed"] = _now()
        self._manifest["n_steps"] = self._published
        if self._specs is not None:
            self._manifest["schema"] = {s.name: s.to_json() for s in self._specs}
        if error is not None:
            self._manifest["error"] = error
        if interrupt is not None:
            self._manifest["interrupt"] = interrupt
        try:
            self._write_manifest(final=True)
        except RunLogError as exc:
            raise RunLogError(f"manifest.json could not be updated ({exc.__cause__}): the run is not recorded as "
                              f"{status} and reads as incomplete", self.run_dir) from exc
        finally:
            self._closed = True
        self._unlink_states(dropped)

    def _close_failed(self, exc: RunLogError, status: str, error: dict | None) -> None:
        """Close as ``failed`` after a write error while closing as ``status``, then raise: the
        error given to :meth:`close` (a write error from :meth:`append`, reported by ``__exit__``)
        or else this one is recorded, with the steps lost and the status intended."""
        lost = self._fill
        record = dict(error) if error is not None and status == "failed" else {
            "type": type(exc).__name__, "message": str(exc), "step": self.n_steps}
        record.update(published_steps=self._published, unpublished_steps=lost)
        if record.get("message") != str(exc):   # another failure closed the run: keep both
            record["write_error"] = str(exc)
        if status != "failed":
            record["intended_status"] = status
        self._fill = 0   # the buffered steps cannot be published: the manifest lists what is
        self._manifest.update(status="failed", closed=_now(), n_steps=self._published, error=record)
        try:
            self._write_manifest(final=True)
        except RunLogError as manifest_exc:
            raise _chained(exc, f"manifest.json could not be updated either ({manifest_exc.__cause__}): the run "
                                "is not recorded as failed and reads as incomplete") from exc
        finally:
            self._closed = True
        raise _chained(exc, f"the run is closed as failed, {self._published} steps published and {lost} "
                            "buffered steps lost") from exc

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self._closed:
            return False
        if exc is None:
            self.close("complete")
            return False
        interrupt = None
        if isinstance(exc, NonFiniteRecordError):
            status, error = "diverged", exc.to_error()
        elif isinstance(exc, KeyboardInterrupt):   # Ctrl-C: every accepted step is still whole
            status, error = "interrupted", None
            interrupt = {"signal": str(getattr(exc, "signal", None) or "SIGINT"), "step": self.n_steps}
        else:
            status, error = "failed", {"type": exc_type.__name__, "message": str(exc), "step": self.n_steps}
        try:
            self.close(status, error=error, interrupt=interrupt)
        except RunLogError as close_exc:
            if isinstance(exc, RunLogError):   # a write error: one message says what became of the run
                raise (close_exc if str(exc) in str(close_exc) else _chained(exc, close_exc.detail)) from exc
            exc.add_note(f"closing the run log {self.run_dir} also failed: {close_exc}")
        except Exception as close_exc:  # keep the original exception; say the log may be incomplete
            exc.add_note(f"closing the run log {self.run_dir} also failed: {close_exc}")
        return False
