"""The arithmetic around the ray casts, compiled (Numba, cached on disk).

The only copy of :mod:`breve.inspection.raycast`'s ray normalisation and of the float64 distance
recompute on the hit triangle's plane (eq. 1 there), with NumPy's own operation order so that the bits are
those the vectorized NumPy code gave: ``np.einsum("ij,ij->i", a, b)`` over three columns sums
``(a0 b0 + a2 b2) + a1 b1`` (its SIMD pairing; ``tests/test_inspection.py`` holds the results
to the NumPy code's bit for bit), and products with a matrix go through BLAS (``np.dot``) as ``@``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from breve._put import put


@njit(cache=True, inline="always")
def _dot3(a, b) -> float:
    # np.einsum("ij,ij->i")'s order over three columns (see the module docstring)
    return (a[0] * b[0] + a[2] * b[2]) + a[1] * b[1]


@njit(cache=True, error_model="numpy")  # IEEE division: a zero divisor gives inf/NaN, as NumPy's
def unit(d: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(d / |d| row by row (N, 3), every row non-zero)``; the rows of a zero one are NaN."""
    n = d.shape[0]
    u = np.empty_like(d)
    nonzero = True
    for i in range(n):
        r = np.sqrt(_dot3(d[i], d[i]))
        if not r > 0.0:
            nonzero = False
        for j in range(3):
            u[i, j] = d[i, j] / r
    return u, nonzero


@njit(cache=True, error_model="numpy")
def first_hits(o: np.ndarray, u: np.ndarray, tri32: np.ndarray, normal: np.ndarray, offset: np.ndarray,
               t_min: float) -> tuple[np.ndarray, np.ndarray]:
    """Embree's per-ray triangles ``tri32`` (N,) (-1: miss) with the distance recomputed in
    float64 on each hit triangle's plane, ``t = (n . a - n . o) / (n . u)`` [m], from the shared
    origin ``o`` (3,) along the unit ``u`` (N, 3); a hit at ``t <= t_min`` is dropped.

    Returns ``(tri (N,) int64, -1 where dropped or missed; t (N,), inf there)``."""
    n = u.shape[0]
    N = np.empty((n, 3))
    for i in range(n):  # a miss reads triangle 0's plane (cheaper than compressing to the hits)
        put(N[i], normal[max(tri32[i], 0)])
    n_o = np.dot(N, o)
    tri = np.empty(n, dtype=np.int64)
    t = np.empty(n)
    for i in range(n):
        k = tri32[i]
        ti = (offset[max(k, 0)] - n_o[i]) / _dot3(N[i], u[i])
        if k >= 0 and ti > t_min:
            tri[i], t[i] = k, ti
        else:
            tri[i], t[i] = -1, np.inf
    return tri, t


@njit(cache=True, error_model="numpy")
def first_hits_from(o: np.ndarray, u: np.ndarray, tri32: np.ndarray, normal: np.ndarray, offset: np.ndarray,
                    t_min: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`first_hits` with one origin per ray, ``o`` (N, 3)."""
    n = u.shape[0]
    tri = np.empty(n, dtype=np.int64)
    t = np.empty(n)
    for i in range(n):
        k = tri32[i]
        a = normal[max(k, 0)]
        ti = (offset[max(k, 0)] - _dot3(a, o[i])) / _dot3(a, u[i])
        if k >= 0 and ti > t_min:
            tri[i], t[i] = k, ti
        else:
            tri[i], t[i] = -1, np.inf
    return tri, t
