"""The scorecard: each gate's reduced value over the operating window and whether it passes.

JSON form (:meth:`Scorecard.to_json`), keys in this order and stable across versions::

    {
      "passed":  bool,        # every gated row passed (an n/a gated row does not pass)
      "n_gated": int, "n_failed": int, "n_na": int,
      "window": {"start": float [s] | None, "n_steps": int, "n_total": int,
                 "t_first": float [s] | None, "t_last": float [s] | None},
      "rows": [{"name", "label", "signal", "reduction", "threshold", "value", "unit",
                "op", "limit", "passed", "status", "note", "window_start"}, ...]   # in gate order

A row's ``window_start`` [s] is the start of the window it was reduced over: the scorecard's,
or the gate's own (``0``: the whole log, end included); None when a mask was given.
    }

``status`` is ``"pass"``, ``"fail"``, ``"report"`` (no op) or ``"n/a"`` (signal missing, or no
step in the window); ``value`` is None for n/a rows and for windows holding non-finite values
(which fail a gated row). ``note`` is what the scorer has to say about the row (why it is n/a,
its non-finite values, its own window); a row without one gets what its value means for this run
when the caller knows (``notes=`` of :func:`compute_scorecard`: ``breve.run`` explains
``dt_mu_max`` under the run's ``controller.damping``); else it is empty. A row of a vector
signal (reduced over its per-step norm) says so in its note (``norm over the 3
components at each step (not per axis)``).
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numpy as np
from rich.console import Console
from rich.table import Table

from breve.metrics.errors import MetricsError
from breve.metrics.gates import Gate, as_gate
from breve.metrics.reductions import per_step_scalar, reduce, window_mask


@dataclass(frozen=True)
class ScoreRow:
    """One gate's outcome. ``value`` is in ``unit``; ``passed`` is None for report-only and n/a rows."""

    name: str
    label: str
    signal: str
    reduction: str
    threshold: float | None
    value: float | None
    unit: str
    op: str | None
    limit: float | None
    passed: bool | None
    status: str
    note: str = ""
    window_start: float | None = None

    def to_json(self) -> dict:
        return {
            "name": self.name, "label": self.label, "signal": self.signal, "reduction": self.reduction,
            "threshold": self.threshold, "value": self.value, "unit": self.unit, "op": self.op,
            "limit": self.limit, "passed": self.passed, "status": self.status, "note": self.note,
            "window_start": self.window_start,
        }


@dataclass(frozen=True)
class Window:
    """The scored steps. ``start`` [s] (None when a mask was given), ``n_steps`` scored of
    ``n_total`` logged, first and last scored time [s] (None without a time signal)."""

    start: float | None
    n_steps: int
    n_total: int
    t_first: float | None
    t_last: float | None

    def to_json(self) -> dict:
        return {"start": self.start, "n_steps": self.n_steps, "n_total": self.n_total,
                "t_first": self.t_first, "t_last": self.t_last}


@dataclass(frozen=True)
class Scorecard:
    rows: tuple[ScoreRow, ...]
    window: Window

    @property
    def passed(self) -> bool:
        """True iff every gated row passed. A gated row that is n/a (missing signal, empty
        window) does not pass, so a misspelt signal name cannot hide a failure."""
        return all(row.passed is True for row in self.rows if row.op is not None)

    @property
    def n_failed(self) -> int:
        return sum(row.status == "fail" for row in self.rows)

    @property
    def n_na(self) -> int:
        return sum(row.status == "n/a" for row in self.rows)

    def row(self, name: str) -> ScoreRow:
        for row in self.rows:
            if row.name == name:
                return row
        raise KeyError(name)

    def to_json(self) -> dict:
        """Strict-JSON dict with the keys documented in :mod:`breve.metrics.scorecard`."""
        return {
            "passed": self.passed,
            "n_gated": sum(row.op is not None for row in self.rows),
            "n_failed": self.n_failed,
            "n_na": self.n_na,
            "window": self.window.to_json(),
            "rows": [row.to_json() for row in self.rows],
        }

    def to_table(self) -> Table:
        w = self.window
        start = "mask" if w.start is None else f"t >= {w.start:g} s"
        table = Table(title=f"scorecard ({start}: {w.n_steps} of {w.n_total} steps)",
                      caption=f"overall: {'PASS' if self.passed else 'FAIL'}")
        for header, justify in (("gate", "left"), ("value", "right"), ("unit", "left"), ("limit", "left"),
                                ("result", "left"), ("note", "left")):
            table.add_column(header, justify=justify)
        for row in self.rows:
            value = "-" if row.value is None else f"{row.value:.4g}"
            limit = "" if row.op is None else f"{row.op} {row.limit:g}"
            table.add_row(row.label or row.name, value, row.unit, limit, row.status.upper(), row.note)
        return table

    def render(self, width: int = 120) -> str:
        """Plain-text table."""
        console = Console(record=True, width=width, file=io.StringIO(), color_system=None)
        console.print(self.to_table())
        return console.export_text()


#: The note of a row reduced from a vector signal: its value is of the per-step Euclidean norm
#: (:func:`~breve.metrics.reductions.per_step_scalar`), which a per-axis plot of the same signal
#: does not show (the wheel torque's norm reads up to sqrt(3) times its per-axis peak).
_NORM_NOTE = "norm over the {n} components at each step (not per axis)"


def _accessor(signals):
    """(names, get, n_steps or None) for a mapping or a RunReader-like object."""
    if isinstance(signals, Mapping):
        return set(signals), signals.__getitem__, None
    if hasattr(signals, "signals") and hasattr(signals, "signal"):
        return set(signals.signals()), signals.signal, getattr(signals, "n_steps", None)
    raise MetricsError(f"signals must be a mapping of name to array or a RunReader, got {type(signals).__name__}")


def compute_scorecard(signals, t: np.ndarray | None, gates: Iterable, window_start: float = 0.0, *,
                      mask: np.ndarray | None = None, notes: Mapping[str, str] | None = None) -> Scorecard:
    """Reduce each gate's signal over the operating window and check its condition.

    Args:
        signals: name -> ``(n, *shape)`` array, or a :class:`breve.runlog.RunReader`.
        t: ``(n,)`` time of each step [s]; None uses the ``"t"`` signal if present.
        gates: ``Gate`` / ``GateSpec`` instances or dicts with the same fields.
        window_start: steps with ``t < window_start`` [s] are not scored.
        mask: ``(n,)`` bool, scored steps; overrides ``t`` and ``window_start``.
        notes: signal name -> what its value means for this run (e.g. ``dt_mu_max`` under the
            run's damping law): the note of every row of that signal that has none of its own
            (n/a, non-finite and own-window rows keep theirs). Names, values and verdicts are
            unchanged.

    Returns:
        A :class:`Scorecard`; a gate whose signal is not in ``signals`` becomes an ``n/a`` row.

    Raises:
        MetricsError: a gate is malformed, a signal's length differs from the window's, or a
            positive ``window_start`` is given without any time.
    """
    names, get, n_total = _accessor(signals)
    gates = [as_gate(g) for g in gates]
    t_arr = None
    if mask is not None:
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        start = None
    else:
        start = float(window_start)
        if t is None and "t" in names:
            t = get("t")
        if t is not None:
            t_arr = np.asarray(t, dtype=np.float64).reshape(-1)
            mask = window_mask(t_arr, start)
        elif start > 0:
            raise MetricsError(f"window_start={start} s needs a time: pass t or log a 't' signal")
    rows = []
    for gate in gates:
        if gate.signal not in names:
            rows.append(_na(gate, f"signal '{gate.signal}' is not in the log"))
            continue
        x = np.asarray(get(gate.signal))
        if mask is None:   # no window: every step is scored
            mask = np.ones(len(x), dtype=bool)
        if x.ndim == 0 or len(x) != len(mask):
            raise MetricsError(
                f"gate '{gate.name}': signal '{gate.signal}' has {0 if x.ndim == 0 else len(x)} steps, "
                f"the window has {len(mask)}"
            )
        row_mask, row_start = mask, start
        if gate.window_start is not None and t_arr is not None and start is not None:
            row_mask, row_start = window_mask(t_arr, gate.window_start), gate.window_start
        row = _score(gate, per_step_scalar(x)[row_mask], row_start)
        n_components = int(np.prod(x.shape[1:], dtype=np.int64)) if x.ndim > 1 else 1
        if n_components > 1 and row.value is not None:   # say the value is a norm, not a per-axis value
            row = replace(row, note="; ".join(filter(None, (row.note, _NORM_NOTE.format(n=n_components)))))
        rows.append(row)
    if notes:
        rows = [replace(row, note=notes[row.signal]) if row.signal in notes and not row.note else row
                for row in rows]
    if mask is None:
        mask = np.ones(n_total or 0, dtype=bool)
    scored_t = t_arr[mask] if t_arr is not None else None
    window = Window(
        start=start,
        n_steps=int(np.count_nonzero(mask)),
        n_total=int(len(mask)),
        t_first=float(scored_t[0]) if scored_t is not None and scored_t.size else None,
        t_last=float(scored_t[-1]) if scored_t is not None and scored_t.size else None,
    )
    return Scorecard(rows=tuple(rows), window=window)


def _row(gate: Gate, value, passed, status, note="", start=None) -> ScoreRow:
    if start is not None and gate.window_start is not None and not note:
        note = "whole log" if start == 0 else f"t >= {start:g} s"
    return ScoreRow(name=gate.name, label=gate.label, signal=gate.signal, reduction=gate.reduction,
                    threshold=gate.threshold, value=value, unit=gate.unit, op=gate.op, limit=gate.limit,
                    passed=passed, status=status, note=note, window_start=start)


def _na(gate: Gate, note: str, start=None) -> ScoreRow:
    return _row(gate, None, None, "n/a", note, start)


def _score(gate: Gate, values: np.ndarray, start: float | None = None) -> ScoreRow:
    if values.size == 0:
        return _na(gate, "no step in the scoring window", start)
    if not np.isfinite(values).all():
        note = f"{np.count_nonzero(~np.isfinite(values))} non-finite values in the window"
        return _row(gate, None, False, "fail", note, start) if gate.gated else _na(gate, note, start)
    value = reduce(values, gate.reduction, gate.threshold)
    passed = gate.check(value)
    return _row(gate, value, passed, "report" if passed is None else ("pass" if passed else "fail"), start=start)
