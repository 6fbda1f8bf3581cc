"""Array-into-array copies for the compiled kernels, by loops (Numba, cached on disk).

Numba's own ``dst[a:b] = src`` (an array into a slice or a row) carries the shape-mismatch
``ValueError`` whose message it formats at run time, and formatting a string in compiled code
compiles some forty of Numba's string and builtin helpers the first time a process needs them:
3.3 s and 2.1 s of the warm-up's first compile in each of its processes (``bench/compile_cost.py``,
their compile time counted exclusive of their callers). The kernels copy with these loops instead
(the same values, to the bit: a copy), and a slow test keeps the warm-up free of those helpers
(tests/test_kernels.py). A scalar into a slice (``a[:3] = 0.0``) and an element (``a[i] = x``)
compile none of them and stay as they are.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def put(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[:] = src`` for 1-D arrays of the same length (a slice or a row as ``dst``)."""
    n = dst.shape[0]
    if src.shape[0] != n:
        raise ValueError("put: the arrays' lengths differ")
    for i in range(n):
        dst[i] = src[i]


@njit(cache=True)
def put2(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[:, :] = src`` for 2-D arrays of the same shape (a block as ``dst``)."""
    n, m = dst.shape
    if src.shape[0] != n or src.shape[1] != m:
        raise ValueError("put2: the arrays' shapes differ")
    for i in range(n):
        for j in range(m):
            dst[i, j] = src[i, j]
