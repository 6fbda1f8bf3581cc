"""Reductions of a per-step signal over the operating window.

Every reduction takes ``values``, a ``(n,)`` float array of one scalar per scored step (see
:func:`per_step_scalar`), and returns a float in the signal's unit (``frac_*``: a fraction in [0, 1]).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from breve.metrics.errors import MetricsError


def per_step_scalar(x: np.ndarray) -> np.ndarray:
    """``(n,)`` float64 per-step value of a signal of shape ``(n, *shape)``.

    A scalar signal ``(n,)`` is returned as float64; any other shape is reduced to its per-step
    Euclidean norm over all non-time axes (Frobenius for matrices; ``abs`` for ``(n, 1)``).
    """
    x = np.asarray(x)
    if x.ndim == 0:
        raise MetricsError("a signal needs a time axis: expected shape (n, *shape), got a scalar")
    x = x.astype(np.float64, copy=False)
    if x.ndim == 1:
        return x
    return np.sqrt(np.sum(x.reshape(len(x), -1) ** 2, axis=1))


def window_mask(t: np.ndarray, window_start: float) -> np.ndarray:
    """``(n,)`` bool mask of scored steps: ``t >= window_start``. ``t``: (n,) time [s]."""
    return np.asarray(t, dtype=np.float64).reshape(-1) >= window_start


def mean(values: np.ndarray) -> float:
    return float(np.mean(values))


def rms(values: np.ndarray) -> float:
    """Root mean square ``sqrt(mean(x**2))``."""
    return float(np.sqrt(np.mean(np.square(values))))


def p99(values: np.ndarray) -> float:
    """99th percentile, NumPy's default linear interpolation (p99 of 0, 1, ..., 100 is 99)."""
    return float(np.percentile(values, 99.0, method="linear"))


def maximum(values: np.ndarray) -> float:
    return float(np.max(values))


def minimum(values: np.ndarray) -> float:
    return float(np.min(values))


def final(values: np.ndarray) -> float:
    """Last value in the window."""
    return float(values[-1])


def frac_below(values: np.ndarray, threshold: float) -> float:
    """Fraction of scored steps with ``value < threshold`` (strict)."""
    return float(np.count_nonzero(values < threshold) / values.size)


def frac_above(values: np.ndarray, threshold: float) -> float:
    """Fraction of scored steps with ``value > threshold`` (strict)."""
    return float(np.count_nonzero(values > threshold) / values.size)


PLAIN: dict[str, Callable[[np.ndarray], float]] = {
    "mean": mean, "rms": rms, "p99": p99, "max": maximum, "min": minimum, "final": final,
}
THRESHOLDED: dict[str, Callable[[np.ndarray, float], float]] = {"frac_below": frac_below, "frac_above": frac_above}
REDUCTIONS = (*PLAIN, *THRESHOLDED)


def reduce(values: np.ndarray, reduction: str, threshold: float | None = None) -> float:
    """Apply the named reduction to ``values`` (n,), n >= 1.

    Args:
        reduction: one of :data:`REDUCTIONS`.
        threshold: required by ``frac_below`` / ``frac_above``, in the signal's unit.
    """
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if values.size == 0:
        raise MetricsError(f"cannot compute {reduction} of an empty window")
    if reduction in PLAIN:
        return PLAIN[reduction](values)
    if reduction in THRESHOLDED:
        if threshold is None:
            raise MetricsError(f"reduction {reduction} needs a threshold")
        return THRESHOLDED[reduction](values, float(threshold))
    raise MetricsError(f"unknown reduction {reduction!r}; use one of {list(REDUCTIONS)}")
