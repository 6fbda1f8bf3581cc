"""How breve's warnings reach a person: one ``warning: <message>`` line on stderr.

Python's default format (``api.py:163: StabilityWarning: ...`` and the source line) tells where in
breve a warning was raised, which is no help to whoever reads it; what matters is the message,
which names the key and what to do. :func:`one_line_warnings` shows warnings of breve's own
categories (defined in a ``breve.*`` module) that way and leaves every other warning to the
handler it found. ``breve`` (every command), the campaign driver's cases (also in Dask worker
processes) and the examples use it.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager


def one_line_handler(fallback: Callable) -> Callable:
    """A ``warnings.showwarning`` that prints breve's warnings as one ``warning: ...`` line on
    ``sys.stderr`` (no source line) and hands the others to ``fallback``."""

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        if category.__module__.startswith("breve."):
            print(f"warning: {message}", file=sys.stderr, flush=True)
        else:
            fallback(message, category, filename, lineno, file, line)

    show.one_line = True
    return show


@contextmanager
def one_line_warnings() -> Iterator[None]:
    """Within the block, breve's warnings print as one ``warning: <message>`` line on stderr (see
    the module docstring); the previous ``warnings.showwarning`` is restored after it. Nesting is
    harmless (an inner block keeps the outer handler)."""
    previous = warnings.showwarning
    if not getattr(previous, "one_line", False):
        warnings.showwarning = one_line_handler(previous)
    try:
        yield
    finally:
        warnings.showwarning = previous


__all__ = ["one_line_handler", "one_line_warnings"]
