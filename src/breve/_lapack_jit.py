"""LAPACK from compiled (Numba nopython) code: the routines ``scipy.linalg.lapack`` wraps.

The compiled kernels call the same LAPACK build scipy's wrappers call (the function pointers
scipy exports in ``scipy.linalg.cython_lapack``), with the same arguments the wrappers pass by
default (column-major copies, the wrappers' default workspace sizes), so that their results are
bit-identical to the Python path's: a different ``lwork`` can change a blocked algorithm's path
and with it the last bits.

Each routine is registered with llvmlite under a fixed symbol name rather than called through a
ctypes pointer: Numba's on-disk cache stores the symbol name, which this module re-registers in
every process, whereas a cached pointer would be stale in the next one.

All matrix arguments are column-major (``F`` below: ``F[j, i]`` holds ``A[i, j]`` of a C-order
array), LAPACK integers are 32-bit, and every call returns LAPACK's ``info``.
"""

from __future__ import annotations

import llvmlite.binding as llvm
import numpy as np
from numba import njit, types
from numba.extending import get_cython_function_address


def _external(name: str, nargs: int):
    address = get_cython_function_address("scipy.linalg.cython_lapack", name)
    symbol = f"breve_lapack_{name}"
    llvm.add_symbol(symbol, address)
    return types.ExternalFunction(symbol, types.void(*([types.voidptr] * nargs)))


# dgesdd(jobz, m, n, a, lda, s, u, ldu, vt, ldvt, work, lwork, iwork, info)
_dgesdd = _external("dgesdd", 14)
# dgetrf(m, n, a, lda, ipiv, info)
_dgetrf = _external("dgetrf", 6)
# dgetri(n, a, lda, ipiv, work, lwork, info)
_dgetri = _external("dgetri", 7)

_JOBZ_N = np.array([ord("N")], dtype=np.int8)
_JOBZ_A = np.array([ord("A")], dtype=np.int8)


@njit(cache=True)
def to_fortran(A: np.ndarray) -> np.ndarray:
    """A column-major copy of the C-order matrix ``A`` (m, n), as a C array of shape (n, m)."""
    m, n = A.shape
    F = np.empty((n, m))
    for i in range(m):
        for j in range(n):
            F[j, i] = A[i, j]
    return F


@njit(cache=True)
def gesdd_lwork(m: int, n: int, vectors: bool) -> int:
    """scipy's default ``lwork`` for ``dgesdd`` (``compute_uv`` on or off)."""
    k, big = min(m, n), max(m, n)
    if vectors:
        return max(4 * k * k + big + 9 * k, 1)
    return max(max(14 * k + 4, 10 * k + 2 + 25 * (25 + 8)) + big, 1)


@njit(cache=True)
def singular_values(A: np.ndarray) -> tuple[np.ndarray, int]:
    """Singular values of ``A`` (m, n), descending, as ``lapack.dgesdd(A, compute_uv=0)``."""
    m, n = A.shape
    F = to_fortran(A)
    k = min(m, n)
    s = np.empty(k)
    lwork = gesdd_lwork(m, n, False)
    work = np.empty(lwork)
    iwork = np.empty(8 * k, dtype=np.int32)
    ints = np.array([m, n, m, 1, 1, lwork, 0], dtype=np.int32)  # m n lda ldu ldvt lwork info
    dummy = np.empty(1)
    _dgesdd(_JOBZ_N.ctypes, ints[0:].ctypes, ints[1:].ctypes, F.ctypes, ints[2:].ctypes, s.ctypes,
            dummy.ctypes, ints[3:].ctypes, dummy.ctypes, ints[4:].ctypes, work.ctypes, ints[5:].ctypes,
            iwork.ctypes, ints[6:].ctypes)
    return s, ints[6]


@njit(cache=True)
def svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Full SVD ``A = U diag(s) Vt`` of ``A`` (m, n), as ``lapack.dgesdd(A, full_matrices=1)``.

    Returns U (m, m), s (min(m, n),), Vt (n, n) as C-order arrays, and info.
    """
    m, n = A.shape
    F = to_fortran(A)
    k = min(m, n)
    s = np.empty(k)
    UF = np.empty((m, m))
    VtF = np.empty((n, n))
    lwork = gesdd_lwork(m, n, True)
    work = np.empty(lwork)
    iwork = np.empty(8 * k, dtype=np.int32)
    ints = np.array([m, n, m, m, n, lwork, 0], dtype=np.int32)
    _dgesdd(_JOBZ_A.ctypes, ints[0:].ctypes, ints[1:].ctypes, F.ctypes, ints[2:].ctypes, s.ctypes,
            UF.ctypes, ints[3:].ctypes, VtF.ctypes, ints[4:].ctypes, work.ctypes, ints[5:].ctypes,
            iwork.ctypes, ints[6:].ctypes)
    return UF.T.copy(), s, VtF.T.copy(), ints[6]


@njit(cache=True)
def lu_factor(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """LU of the square ``A`` (``dgetrf``): the column-major factor, the pivots, info."""
    n = A.shape[0]
    F = to_fortran(A)
    piv = np.empty(n, dtype=np.int32)
    ints = np.array([n, n, n, 0], dtype=np.int32)
    _dgetrf(ints[0:].ctypes, ints[1:].ctypes, F.ctypes, ints[2:].ctypes, piv.ctypes, ints[3:].ctypes)
    return F, piv, ints[3]


@njit(cache=True)
def inverse(A: np.ndarray) -> tuple[np.ndarray, int]:
    """``A^-1`` by LU (``dgetrf`` + ``dgetri`` with scipy's default ``lwork = 3 n``); info is
    nonzero when A is exactly singular (the returned array is then meaningless)."""
    n = A.shape[0]
    F, piv, info = lu_factor(A)
    if info != 0:
        return F, info
    lwork = 3 * n
    work = np.empty(lwork)
    ints = np.array([n, n, lwork, 0], dtype=np.int32)
    _dgetri(ints[0:].ctypes, F.ctypes, ints[1:].ctypes, piv.ctypes, work.ctypes, ints[2:].ctypes, ints[3:].ctypes)
    return F.T.copy(), ints[3]


@njit(cache=True)
def det_sign(A: np.ndarray) -> float:
    """The sign of ``det A`` (+1, -1, or 0 when exactly singular) from its LU factor."""
    F, piv, info = lu_factor(A)
    if info > 0:
        return 0.0
    sign = 1.0
    for i in range(A.shape[0]):
        if F[i, i] < 0.0:
            sign = -sign
        if piv[i] != i + 1:
            sign = -sign
    return sign
