"""Scorecard of a run: reductions of logged signals over the operating window, and pass gates.

:func:`compute_scorecard` takes a mapping of signals or a :class:`breve.runlog.RunReader`, the
gates (``GateSpec`` instances or dicts) and the window start [s]; see :mod:`breve.metrics.scorecard`
for the JSON form and :mod:`breve.metrics.reductions` for the reductions.
"""

from breve.metrics.errors import MetricsError
from breve.metrics.gates import OPS, Gate, as_gate
from breve.metrics.reductions import REDUCTIONS, per_step_scalar, reduce, window_mask
from breve.metrics.scorecard import Scorecard, ScoreRow, Window, compute_scorecard

__all__ = [
    "OPS",
    "REDUCTIONS",
    "Gate",
    "MetricsError",
    "ScoreRow",
    "Scorecard",
    "Window",
    "as_gate",
    "compute_scorecard",
    "per_step_scalar",
    "reduce",
    "window_mask",
]
