"""The vector arithmetic of the multibody plant's Runge-Kutta-Munthe-Kaas step, compiled.

The Pinocchio calls of a stage (ABA, integrate, exp6, Jlog6) stay in Python; what lies between
them (a stage's tangent point and velocity, the free flyer's tangent rate, the final weighted
sums) is done here in one call each instead of a few NumPy operations each, and so is the
joint-stop gap checked after every plant step (see :mod:`breve.sim.plants.multibody` for the
scheme). The operations are NumPy's, in its order and
through BLAS for the product, so the step is the one the pure-Python code took, to the bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def stage(k: np.ndarray, v0: np.ndarray, a: np.ndarray, h: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """(xi, v) of the next stage: ``xi = c h k`` (tangent point) and ``v = v0 + c h a``."""
    ch = c * h
    return ch * k, v0 + ch * a


@njit(cache=True)
def tangent_rate(J6: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``xi_dot`` for ``q = q0 (+) xi`` moving at ``w``: ``J6 w[:6]`` on the free flyer (``J6`` =
    ``Jlog6(exp6(xi[:6]))``), ``w`` itself on the arm."""
    out = w.copy()
    out[:6] = np.dot(J6, w[:6].copy())
    return out


@njit(cache=True)
def first_stage(v0: np.ndarray, a: np.ndarray, h: float, K: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stage 1 (rate ``k1 = v0``: the tangent map is the identity at ``xi = 0``) stored in row 0 of
    ``K`` and ``A``, and stage 2's point."""
    K[0] = v0
    A[0] = a
    return stage(v0, v0, a, h, 0.5)


@njit(cache=True)
def rate_and_stage(J6: np.ndarray, w: np.ndarray, v0: np.ndarray, a: np.ndarray, h: float, c: float,
                   K: np.ndarray, A: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
    """One call between two ABA evaluations: stage ``i``'s tangent rate ``k_i`` (of
    :func:`tangent_rate`, at velocity ``w``) and the next stage's point (of :func:`stage`);
    ``k_i`` and the acceleration ``a`` are stored in row ``i`` of ``K`` and ``A`` (3, nv) for
    :func:`finish`."""
    k = tangent_rate(J6, w)
    K[i] = k
    A[i] = a
    return stage(k, v0, a, h, c)


@njit(cache=True)
def finish(J6: np.ndarray, w: np.ndarray, a: np.ndarray, K: np.ndarray, A: np.ndarray, v0: np.ndarray,
           h: float) -> tuple[np.ndarray, np.ndarray]:
    """The last stage's rate and :func:`combine` of the four stored stages."""
    k4 = tangent_rate(J6, w)
    return combine(K[0], K[1], K[2], k4, A[0], A[1], A[2], a, v0, h)


@njit(cache=True)
def combine(k1, k2, k3, k4, a1, a2, a3, a4, v0, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The step's tangent displacement ``h/6 (k1 + 2 (k2 + k3) + k4)`` and new velocity
    ``v0 + h/6 (a1 + 2 (a2 + a3) + a4)``."""
    w = h / 6.0
    return w * (k1 + 2.0 * (k2 + k3) + k4), v0 + w * (a1 + 2.0 * (a2 + a3) + a4)


@njit(cache=True)
def joint_gap(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Largest distance [rad] of a joint past its range, ``max(max(theta - upper), max(lower -
    theta))`` (<= 0: every joint inside; NaN propagates as in NumPy's ``max``)."""
    a = np.max(theta - upper)
    b = np.max(lower - theta)
    return b if b > a else a  # Python's max(a, b), which keeps a NaN ``a``

