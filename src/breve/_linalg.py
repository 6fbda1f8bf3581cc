"""Small dense SPD solves through LAPACK directly, and the error of a failed one.

On the 3x3 to 12x12 systems of the step loop, NumPy's wrappers cost 3-7x the factorization
itself (see :func:`spd_solve`); this keeps NumPy's contract (raise ``LinAlgError`` when the
matrix is not positive definite) without the overhead. The compiled kernels call the same
LAPACK routines through :mod:`breve._lapack_jit`.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack


def spd_solve(A: np.ndarray, b: np.ndarray, what: str) -> np.ndarray:
    """x = A^-1 b for symmetric positive definite A by one Cholesky solve (LAPACK ``posv``).

    Uses one triangle of A. Timing on 9 x 9 (median of 2e4 calls, this machine, numpy 2.4 /
    scipy 1.17): ``lapack.dposv`` 1.1 us, ``np.linalg.solve`` (LU) 6.6-7.1 us,
    ``cho_factor`` + ``cho_solve`` 11.1 us, ``np.linalg.cholesky`` + two ``np.linalg.solve``
    12.4 us, ``scipy.linalg.solve(assume_a="pos")`` 26 us: the wrappers, not the flops, dominate
    at this size, so go to LAPACK directly (as ``breve.dynamics`` does for its SVD and LU).

    Args:
        A: (n, n) SPD matrix.
        b: (n,) or (n, k) right-hand side.
        what: how to name A in the error message (e.g. ``"M + dt D"``).

    Raises:
        numpy.linalg.LinAlgError: A is not positive definite.
    """
    _, x, info = lapack.dposv(A, b)
    if info != 0:
        raise not_spd(what, info, "dposv")
    return x


def not_spd(what: str, info: int, routine: str) -> np.linalg.LinAlgError:
    """The error of a failed Cholesky factorization of ``what`` (LAPACK ``routine``'s ``info``)."""
    if info < 0:
        return np.linalg.LinAlgError(f"LAPACK {routine} rejected argument {-info} while factoring {what}")
    return np.linalg.LinAlgError(
        f"{what} is not positive definite (Cholesky failed at leading minor {info}): M_breve must "
        "be SPD and D_breve, S symmetric PSD and finite; near a singular Gamma check s_min_G and "
        "the reconstruction damping"
    )
