"""Gate definitions: which signal, which reduction, and the pass condition ``value op limit``."""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass, fields

from breve.metrics.errors import MetricsError
from breve.metrics.reductions import REDUCTIONS, THRESHOLDED

OPS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}


@dataclass(frozen=True)
class Gate:
    """One scorecard row's definition (the same fields as ``breve.spec.schema.GateSpec``).

    Attributes:
        name: identifier of the row.
        signal: logged signal it reduces.
        reduction: one of ``mean, rms, p99, max, final, frac_below, frac_above``.
        threshold: threshold of ``frac_below`` / ``frac_above``, in the signal's unit.
        op: ``"<"``, ``"<="``, ``">"``, ``">="``; None reports the value without gating it.
        limit: right-hand side of ``value op limit``, in ``unit``.
        unit: unit of the reduced value (``""`` for fractions).
        label: human-readable description.
        window_start: this row's own window start [s] (0: the whole log, end included); None
            uses the scorecard's (``metrics.window_start``).
    """

    name: str
    signal: str
    reduction: str
    threshold: float | None = None
    op: str | None = None
    limit: float | None = None
    unit: str = ""
    label: str = ""
    window_start: float | None = None

    def __post_init__(self):
        where = f"gate '{self.name}'"
        if self.reduction not in REDUCTIONS:
            raise MetricsError(f"{where}: unknown reduction {self.reduction!r}; use one of {list(REDUCTIONS)}")
        if self.reduction in THRESHOLDED and (self.threshold is None or not math.isfinite(self.threshold)):
            raise MetricsError(f"{where}: reduction {self.reduction} needs a finite threshold")
        if self.op is not None and self.op not in OPS:
            raise MetricsError(f"{where}: op must be one of {list(OPS)} or None, got {self.op!r}")
        if (self.op is None) != (self.limit is None):
            raise MetricsError(f"{where}: give both op and limit, or neither")
        if self.limit is not None and not math.isfinite(self.limit):
            raise MetricsError(f"{where}: limit must be finite, got {self.limit}")
        if self.window_start is not None and not (math.isfinite(self.window_start) and self.window_start >= 0):
            raise MetricsError(f"{where}: window_start must be finite and >= 0, got {self.window_start}")

    @property
    def gated(self) -> bool:
        """True if the row has a pass condition (False: report only)."""
        return self.op is not None

    def check(self, value: float) -> bool | None:
        """``value op limit``, or None for a report-only row."""
        return None if self.op is None else bool(OPS[self.op](value, self.limit))


_FIELDS = tuple(f.name for f in fields(Gate))


def as_gate(obj) -> Gate:
    """A :class:`Gate` from a ``Gate``, a ``GateSpec`` (or any object with the same attributes),
    or a mapping with those keys (unknown keys are refused)."""
    if isinstance(obj, Gate):
        return obj
    if isinstance(obj, Mapping):
        unknown = sorted(set(obj) - set(_FIELDS))
        if unknown:
            raise MetricsError(f"gate {obj.get('name')!r}: unknown keys {unknown}; allowed are {list(_FIELDS)}")
        values = dict(obj)
    else:
        values = {f: getattr(obj, f) for f in _FIELDS if hasattr(obj, f)}
    missing = [f for f in ("name", "signal", "reduction") if f not in values]
    if missing:
        raise MetricsError(f"gate {values.get('name')!r}: missing {missing}")
    for key in ("threshold", "limit", "window_start"):
        if values.get(key) is not None:
            values[key] = float(values[key])
    return Gate(**values)
