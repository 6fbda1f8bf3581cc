"""Exceptions raised by breve. Every message says what is wrong, where, and what to do."""

from __future__ import annotations


class BreveError(Exception):
    """Base class of every error breve raises on purpose."""


class ModelError(BreveError):
    """A robot description cannot be loaded or is physically invalid.

    Attributes:
        path: the file at fault, if any.
    """

    def __init__(self, message: str, path: str | None = None):
        super().__init__(f"{path}: {message}" if path else message)
        self.path = path


class SpecError(BreveError):
    """A mission or campaign specification is invalid.

    The message names the dotted key path and, when the value came from a file, its
    ``file:line:col``, and says what is expected.

    Attributes:
        key: dotted key path at fault (``""`` for the whole document).
        location: ``file:line:col`` of the value, if known.
    """

    def __init__(self, message: str, key: str = "", location: str | None = None):
        where = " ".join(p for p in (location, key and f"[{key}]") if p)
        super().__init__(f"{where}: {message}" if where else message)
        self.key = key
        self.location = location


class OutputWriteError(BreveError):
    """An output (a report, a recording) cannot be written: disk full, no permission, ...; nothing
    half-written is left behind. The message names the file or folder and says what to do.

    Attributes:
        path: the file or folder that could not be written.
    """

    def __init__(self, message: str, path: str | None = None):
        super().__init__(f"{path}: {message}" if path else message)
        self.path = None if path is None else str(path)


class ResumeError(BreveError):
    """A run cannot be resumed (``breve run --resume``): it is complete or diverged, it has no
    checkpoint, or its spec, code or machine differ from the resuming process's. The message
    names the run directory and what differs, and says what to do."""


class DivergenceError(BreveError):
    """A simulation state went non-finite or absurd; the run was stopped and recorded."""


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by a signal, its run directory already closed with status ``interrupted``.

    Raised by :func:`breve.run` on SIGINT (Ctrl-C) once the loop has stopped at the end of a step
    and every step is published; breve's own commands that run missions as one part of a larger
    job (a synchronous campaign, replay, baseline check, the causal reruns) also raise it on SIGTERM,
    so that the job ends instead of going on to its next run. It is a ``KeyboardInterrupt``: code
    that stops on Ctrl-C keeps doing so. Not a :class:`BreveError` (nothing was wrong with the input).

    Attributes:
        result: the interrupted run's :class:`~breve.api.RunResult` (status ``interrupted``).
        signal: ``"SIGINT"`` or ``"SIGTERM"``.
        exit_code: the shell's convention for a process ended by that signal, 128 + its number
            (130 for SIGINT, 143 for SIGTERM).
    """

    def __init__(self, message: str, signal: str = "SIGINT", exit_code: int = 130, result=None):
        super().__init__(message)
        self.signal = signal
        self.exit_code = exit_code
        self.result = result
