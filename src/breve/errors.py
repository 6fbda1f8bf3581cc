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
