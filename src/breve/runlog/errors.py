"""Errors raised by :mod:`breve.runlog`. Each names the run directory or the signal at fault."""

from __future__ import annotations

from pathlib import Path

from breve.errors import BreveError


class RunLogError(BreveError):
    """A run directory is missing, corrupt, or used out of order.

    Attributes:
        path: the run directory (or file inside it) at fault, if any.
        detail: the message without the path.
    """

    def __init__(self, message: str, path: str | Path | None = None):
        super().__init__(f"{path}: {message}" if path is not None else message)
        self.path = None if path is None else str(path)
        self.detail = message


class RecordSchemaError(RunLogError):
    """A record does not match the schema fixed by the first record (names, dtypes, shapes)."""


class NonFiniteRecordError(RunLogError):
    """A record holds a NaN or an infinity; nothing of that record was buffered (R8 of
    docs/reliability.md).

    Attributes:
        field: name of the first non-finite signal.
        index: flat index of the first non-finite component within that signal (0 for a scalar).
        step: step index the record would have had.
    """

    def __init__(self, field: str, index: int, step: int, value: float):
        self.field = field
        self.index = int(index)
        self.step = int(step)
        self.value = float(value)
        self.reason = f"non-finite value {self.value!r} in signal '{field}' at index {self.index}, step {self.step}"
        super().__init__(
            f"{self.reason}; the record was not logged. Stop the run and close it with "
            f"status 'diverged' and error=exc.to_error()."
        )

    def to_error(self) -> dict:
        """The ``error`` record for :meth:`RunWriter.close`: field, index, step, message."""
        return {"field": self.field, "index": self.index, "step": self.step, "message": self.reason}


class CorruptSegmentWarning(UserWarning):
    """A run has corrupt segments: the reader returns only the contiguous intact prefix of its
    steps (see :attr:`breve.runlog.RunReader.corrupt_segments`). The message says which steps
    were read and which segments are corrupt."""
