"""Stopping the mission loop on SIGINT or SIGTERM at the end of a step (used by :func:`breve.run`).

While a :class:`SignalStop` is active, SIGINT and SIGTERM only *record* that they arrived; the
loop polls :meth:`SignalStop.requested` between steps and ends after the last whole one, so the
run can be closed as ``interrupted`` with every step published. Handlers are installed only in
the main thread (Python delivers signals nowhere else: a run in a worker thread, e.g. a Dask
worker's, keeps the process's own behaviour) and never over a signal that is ignored
(``SIG_IGN``, e.g. SIGINT of a background job); the previous handlers are restored on exit.

Before the loop, during start-up (imports, robot, target, kernels), Ctrl-C must stop the run too.
Python's own handler raises ``KeyboardInterrupt`` wherever the main thread is, and some libraries
import their optional parts under ``except BaseException`` (trimesh does), which swallows it: a
Ctrl-C 1.5 s into ``breve run`` was ignored and the run completed. :class:`StartupSigint` keeps
Python's behaviour (it raises ``KeyboardInterrupt``) and also records the arrival, so that
:func:`raise_if_sigint_swallowed`, called before the run directory opens, raises it again.
"""

from __future__ import annotations

import signal
import threading
from datetime import datetime, timezone

#: The signals that stop a run cleanly.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _SigintRecorder:
    """A SIGINT handler that does what Python's default does (raise ``KeyboardInterrupt``) and
    remembers that it did, for the case where library code catches the exception."""

    def __init__(self) -> None:
        self.arrived = False

    def __call__(self, signum, frame) -> None:  # noqa: ARG002 - the signal module's signature
        self.arrived = True
        raise KeyboardInterrupt


_RECORDER = _SigintRecorder()

#: The message of the ``KeyboardInterrupt`` re-raised for a swallowed start-up SIGINT.
STARTUP_MESSAGE = "interrupted by SIGINT during start-up, before the run directory opened: nothing written"


class StartupSigint:
    """Context manager over a command's start-up: SIGINT raises ``KeyboardInterrupt`` as usual and
    is also recorded (see the module docstring). Installed only in the main thread and only over
    Python's default handler (or an outer :class:`StartupSigint`'s); restored on exit. Leaving the
    block normally with a swallowed SIGINT recorded raises it then."""

    def __init__(self) -> None:
        self._previous = None

    def __enter__(self) -> StartupSigint:
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if previous is signal.default_int_handler or previous is _RECORDER:
                signal.signal(signal.SIGINT, _RECORDER)
                self._previous = previous
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            if self._previous is not _RECORDER:  # the outermost block: the record ends with it
                swallowed, _RECORDER.arrived = _RECORDER.arrived, False
                if swallowed and exc_type is None:
                    raise KeyboardInterrupt(STARTUP_MESSAGE)
            self._previous = None
        return False


def raise_if_sigint_swallowed() -> None:
    """Raise ``KeyboardInterrupt`` if a SIGINT arrived under :class:`StartupSigint` and was caught
    by library code; call it before anything is written (the run directory opening)."""
    if _RECORDER.arrived:
        _RECORDER.arrived = False
        raise KeyboardInterrupt(STARTUP_MESSAGE)


class SignalStop:
    """Context manager: SIGINT/SIGTERM set a flag instead of acting, until the block ends.

    Attributes:
        signum: the first stop signal received (None if none was).
        received: UTC ISO time it arrived.
        installed: the signals whose handler this instance replaced (empty outside the main
            thread, or when both are ignored).
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.received: str | None = None
        self._previous: dict[int, object] = {}

    @property
    def installed(self) -> tuple[int, ...]:
        return tuple(self._previous)

    @property
    def name(self) -> str | None:
        """``"SIGINT"``, ``"SIGTERM"`` or None."""
        return None if self.signum is None else signal.Signals(self.signum).name

    def requested(self) -> bool:
        """True once a stop signal arrived (the loop's poll; cheap)."""
        return self.signum is not None

    def _handle(self, signum, frame) -> None:  # noqa: ARG002 - the signal module's signature
        if self.signum is None:   # the first one says why; a repeat changes nothing
            self.signum = signum
            self.received = datetime.now(timezone.utc).isoformat(timespec="milliseconds")

    def __enter__(self) -> SignalStop:
        if threading.current_thread() is not threading.main_thread():
            return self
        if _RECORDER.arrived:  # a start-up SIGINT swallowed after the last check: stop at once
            _RECORDER.arrived = False
            self._handle(signal.SIGINT, None)
        for signum in STOP_SIGNALS:
            previous = signal.getsignal(signum)
            if previous is None or previous == signal.SIG_IGN:   # not ours to override (or to restore)
                continue
            try:
                signal.signal(signum, self._handle)
            except (ValueError, OSError):   # not the main interpreter, or not settable here
                continue
            self._previous[signum] = previous
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        while self._previous:
            signum, previous = self._previous.popitem()
            signal.signal(signum, previous)
        return False

    def redeliver(self) -> None:
        """Act on a signal that arrived too late to stop the loop (during its last step): raise it
        again now that the previous handlers are back, so that it is not lost."""
        if self.signum is not None and not self._previous:
            signal.raise_signal(self.signum)
