"""Small dense solves through LAPACK directly.

On the 3x3 to 12x12 systems of the step loop, NumPy's wrappers cost 3-4x the factorization
itself (measured here: ``np.linalg.solve`` 5.4 us vs ``dgesv`` 1.7 us on 6x6); these helpers keep
NumPy's contract (raise ``LinAlgError`` on a singular matrix) without the overhead.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack


def solve_spd(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``A^-1 b`` for symmetric positive definite A by Cholesky; ``LinAlgError`` otherwise."""
    _, x, info = lapack.dposv(A, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"matrix not positive definite (dposv info {info})")
    return x
