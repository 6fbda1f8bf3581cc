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

import ctypes

import llvmlite.binding as llvm
import numpy as np
from numba import config, njit, types
from numba.extending import get_cython_function_address


def _external(name: str, nargs: int):
    address = get_cython_function_address("scipy.linalg.cython_lapack", name)
    if config.DISABLE_JIT:
        # The interpreted fallback (NUMBA_DISABLE_JIT=1) runs these sources in Python, where a
        # Numba ExternalFunction would do nothing at all: call the same symbol through ctypes.
        return ctypes.CFUNCTYPE(None, *([ctypes.c_void_p] * nargs))(address)
    symbol = f"breve_lapack_{name}"
    llvm.add_symbol(symbol, address)
    return types.ExternalFunction(symbol, types.void(*([types.voidptr] * nargs)))


# dgesdd(jobz, m, n, a, lda, s, u, ldu, vt, ldvt, work, lwork, iwork, info)
_dgesdd = _external("dgesdd", 14)
# dgesv(n, nrhs, a, lda, ipiv, b, ldb, info)
_dgesv = _external("dgesv", 8)
# dgetrf(m, n, a, lda, ipiv, info)
_dgetrf = _external("dgetrf", 6)
# dgetri(n, a, lda, ipiv, work, lwork, info)
_dgetri = _external("dgetri", 7)
# dposv(uplo, n, nrhs, a, lda, b, ldb, info)
_dposv = _external("dposv", 8)
# dpotrf(uplo, n, a, lda, info)
_dpotrf = _external("dpotrf", 5)
# dpotrs(uplo, n, nrhs, a, lda, b, ldb, info)
_dpotrs = _external("dpotrs", 8)
# dsygv(itype, jobz, uplo, n, a, lda, b, ldb, w, work, lwork, info)
_dsygv = _external("dsygv", 12)
# dsyevd(jobz, uplo, n, a, lda, w, work, lwork, iwork, liwork, info)
_dsyevd = _external("dsyevd", 11)

_JOBZ_N = np.array([ord("N")], dtype=np.int8)
_JOBZ_A = np.array([ord("A")], dtype=np.int8)
_JOBZ_V = np.array([ord("V")], dtype=np.int8)
_UPLO_U = np.array([ord("U")], dtype=np.int8)
_UPLO_L = np.array([ord("L")], dtype=np.int8)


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


@njit(cache=True)
def general_solve(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """``x = A^-1 b`` for square ``A`` (n, n) and one right-hand side ``b`` (n,) by LU with
    partial pivoting, as ``lapack.dgesv(A, b)``; info > 0: ``A`` is exactly singular."""
    n = A.shape[0]
    F = to_fortran(A)
    x = b.copy()
    piv = np.empty(n, dtype=np.int32)
    ints = np.array([n, 1, n, n, 0], dtype=np.int32)  # n nrhs lda ldb info
    _dgesv(ints[0:].ctypes, ints[1:].ctypes, F.ctypes, ints[2:].ctypes, piv.ctypes, x.ctypes, ints[3:].ctypes,
           ints[4:].ctypes)
    return x, ints[4]


@njit(cache=True)
def general_solve_columns(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, int]:
    """``X = A^-1 B`` for square ``A`` (n, n) and ``B`` (n, k) by LU with partial pivoting
    (``dgesv`` on column-major copies, as Numba's ``np.linalg.solve``, whose ~5 s compile this
    spares): ``X`` (n, k) column-major (a transposed view); info > 0: ``A`` is exactly singular."""
    n, k = B.shape
    F = to_fortran(A)
    X = to_fortran(B)   # (k, n) C order: B column-major
    piv = np.empty(n, dtype=np.int32)
    ints = np.array([n, k, n, n, 0], dtype=np.int32)  # n nrhs lda ldb info
    _dgesv(ints[0:].ctypes, ints[1:].ctypes, F.ctypes, ints[2:].ctypes, piv.ctypes, X.ctypes, ints[3:].ctypes,
           ints[4:].ctypes)
    return X.T, ints[4]


@njit(cache=True)
def symmetric_eigen(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Eigenvalues (n,) ascending and eigenvectors (n, n) column-major (a transposed view) of the
    symmetric ``A``, from its lower triangle: ``dsyevd`` with its workspace query first, exactly
    as Numba's ``np.linalg.eigh`` calls it (whose compile, ~2 s, this spares); info > 0: it did not
    converge."""
    n = A.shape[0]
    F = to_fortran(A)
    w = np.empty(n)
    query = np.empty(1)
    iquery = np.zeros(1, dtype=np.int32)
    ints = np.array([n, n, -1, -1, 0], dtype=np.int32)  # n lda lwork liwork info
    _dsyevd(_JOBZ_V.ctypes, _UPLO_L.ctypes, ints[0:].ctypes, F.ctypes, ints[1:].ctypes, w.ctypes, query.ctypes,
            ints[2:].ctypes, iquery.ctypes, ints[3:].ctypes, ints[4:].ctypes)
    ints[2] = int(query[0])
    ints[3] = iquery[0]
    work = np.empty(ints[2])
    iwork = np.empty(ints[3], dtype=np.int32)
    _dsyevd(_JOBZ_V.ctypes, _UPLO_L.ctypes, ints[0:].ctypes, F.ctypes, ints[1:].ctypes, w.ctypes, work.ctypes,
            ints[2:].ctypes, iwork.ctypes, ints[3:].ctypes, ints[4:].ctypes)
    return w, F.T, ints[4]


@njit(cache=True)
def spd_solve(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """``x = A^-1 b`` for SPD ``A`` (n, n) and one right-hand side ``b`` (n,), as
    ``lapack.dposv(A, b)`` (upper triangle of A's column-major copy); info > 0: not SPD."""
    n = A.shape[0]
    F = to_fortran(A)
    x = b.copy()
    ints = np.array([n, 1, n, n, 0], dtype=np.int32)  # n nrhs lda ldb info
    _dposv(_UPLO_U.ctypes, ints[0:].ctypes, ints[1:].ctypes, F.ctypes, ints[2:].ctypes, x.ctypes,
           ints[3:].ctypes, ints[4:].ctypes)
    return x, ints[4]


@njit(cache=True)
def cholesky_upper(A: np.ndarray) -> tuple[np.ndarray, int]:
    """The upper Cholesky factor of SPD ``A`` as ``lapack.dpotrf(A, lower=0, clean=0)`` (the
    column-major factor, its strict lower part left as A's); info > 0: not SPD."""
    n = A.shape[0]
    F = to_fortran(A)
    ints = np.array([n, n, 0], dtype=np.int32)  # n lda info
    _dpotrf(_UPLO_U.ctypes, ints[0:].ctypes, F.ctypes, ints[1:].ctypes, ints[2:].ctypes)
    return F, ints[2]


@njit(cache=True)
def cholesky_solve(F: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x = A^-1 b`` from ``cholesky_upper``'s column-major factor ``F``, as
    ``lapack.dpotrs(c, b, lower=0)``."""
    n = F.shape[0]
    x = b.copy()
    ints = np.array([n, 1, n, n, 0], dtype=np.int32)
    _dpotrs(_UPLO_U.ctypes, ints[0:].ctypes, ints[1:].ctypes, F.ctypes, ints[2:].ctypes, x.ctypes,
            ints[3:].ctypes, ints[4:].ctypes)
    return x


@njit(cache=True)
def generalized_eigenvalues(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, int]:
    """Eigenvalues (ascending) of ``A u = w B u`` for symmetric ``A`` and SPD ``B``, as
    ``lapack.dsygv(A, B, jobz="N")`` (itype 1, lower triangles, scipy's ``lwork = 3 n - 1``);
    info > n: B is not positive definite (leading minor ``info - n``)."""
    n = A.shape[0]
    FA = to_fortran(A)
    FB = to_fortran(B)
    w = np.empty(n)
    lwork = max(3 * n - 1, 1)
    work = np.empty(lwork)
    ints = np.array([1, n, n, n, lwork, 0], dtype=np.int32)  # itype n lda ldb lwork info
    _dsygv(ints[0:].ctypes, _JOBZ_N.ctypes, _UPLO_L.ctypes, ints[1:].ctypes, FA.ctypes, ints[2:].ctypes,
           FB.ctypes, ints[3:].ctypes, w.ctypes, work.ctypes, ints[4:].ctypes, ints[5:].ctypes)
    return w, ints[5]
