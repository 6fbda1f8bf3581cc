"""Crash-safe run directories: append-only Parquet segments plus an atomically replaced manifest.

Write with :class:`RunWriter` (a context manager), read with :func:`open_run`. See
:mod:`breve.runlog.writer` for the directory layout and publication order, and
:mod:`breve.runlog.schema` for the column layout. Arrays are stored pickle-free; R8 (no non-finite
value is ever published), R10 (a SIGKILL loses at most one segment and reads as ``incomplete``) and
R11 (identical records give identical files and array hashes), figures of docs/reliability.md, are
tested in ``tests/test_runlog.py``.
A corrupt segment never has its values returned: the reader returns the intact prefix of the steps
and names the corrupt segments (:attr:`RunReader.corrupt_segments`), or raises with ``strict``.
"""

from breve.runlog.errors import CorruptSegmentWarning, NonFiniteRecordError, RecordSchemaError, RunLogError
from breve.runlog.provenance import provenance
from breve.runlog.reader import CorruptSegment, RunReader, open_run
from breve.runlog.schema import SignalSpec
from breve.runlog.writer import FINAL_STATUSES, RunWriter

__all__ = [
    "FINAL_STATUSES",
    "CorruptSegment",
    "CorruptSegmentWarning",
    "NonFiniteRecordError",
    "RecordSchemaError",
    "RunLogError",
    "RunReader",
    "RunWriter",
    "SignalSpec",
    "open_run",
    "provenance",
]
