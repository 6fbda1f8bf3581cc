"""Data-side evidence of a ripple: SVD directions of a logged signal and their lag-1 correlation.

A period-2 (Nyquist) ripple flips sign every step: its lag-1 correlation coefficient reads -1,
while any signal that is smooth at the step scale reads near +1, whatever the step. We use the
correlation *coefficient* ``corr(x_k, x_(k+1))`` rather than the classical autocorrelation
``sum x_k x_(k+1) / sum x_k^2``: on a growing geometric period-2 sequence (rho < -1) the classical
form reads ``1/rho`` (e.g. -0.35 at rho = -2.84) and would let a diverging ripple pass a "> -0.5"
test, while the coefficient reads -1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def lag1(x: np.ndarray) -> float:
    """Lag-1 correlation coefficient of a 1-D signal; 0.0 for a constant signal."""
    x = np.asarray(x, dtype=float)
    a, b = x[:-1] - x[:-1].mean(), x[1:] - x[1:].mean()
    den = np.sqrt((a @ a) * (b @ b))
    return float(a @ b / den) if den > 0 else 0.0


@dataclass(frozen=True)
class DirectionEvidence:
    """SVD of a (n_steps, d) signal window with its mean removed.

    Attributes:
        singular_values: (r,) in decreasing order.
        directions: (r, d) right singular vectors (unit rows), the signal-space directions.
        lag1: (r,) lag-1 correlation coefficient of the signal projected on each direction.
        std: (r,) standard deviation of each projection (signal units).
    """

    singular_values: np.ndarray
    directions: np.ndarray
    lag1: np.ndarray
    std: np.ndarray

    @property
    def dominant_lag1(self) -> float:
        return float(self.lag1[0])

    @property
    def dominant_direction(self) -> np.ndarray:
        return self.directions[0]


def direction_evidence(signal: np.ndarray) -> DirectionEvidence:
    """Per-direction evidence of a (n_steps, d) window (needs n_steps >= 3)."""
    X = np.asarray(signal, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    if X.shape[0] < 3:
        raise ValueError(f"need at least 3 steps in the window, got {X.shape[0]}")
    X = X - X.mean(axis=0)
    _, s, Vt = np.linalg.svd(X, full_matrices=False)
    proj = X @ Vt.T
    return DirectionEvidence(
        singular_values=s,
        directions=Vt,
        lag1=np.array([lag1(proj[:, i]) for i in range(proj.shape[1])]),
        std=proj.std(axis=0),
    )


@dataclass(frozen=True)
class JumpStats:
    """Per-step jump ``||x_k - x_(k-1)||`` over a window."""

    mean: float
    median: float
    p99: float
    max: float

    def as_dict(self) -> dict:
        return {"mean": self.mean, "median": self.median, "p99": self.p99, "max": self.max}


def jump_stats(signal: np.ndarray) -> JumpStats:
    X = np.asarray(signal, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    j = np.linalg.norm(np.diff(X, axis=0), axis=1)
    return JumpStats(float(j.mean()), float(np.median(j)), float(np.percentile(j, 99)), float(j.max()))
