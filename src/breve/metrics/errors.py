"""Errors raised by :mod:`breve.metrics`."""

from __future__ import annotations

from breve.errors import BreveError


class MetricsError(BreveError):
    """A gate definition or the signals handed to the scorecard are unusable (not a missing
    signal: that is reported as an ``n/a`` row)."""
