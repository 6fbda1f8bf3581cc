"""The reduced steps and the stability number, compiled (Numba, cached on disk).

The only copy of the updates (E1), (I1), (I2) and (S1) of :mod:`breve.damping_laws.euler` and of
``mu_max`` of :mod:`breve.damping_laws.stability` (see their docstrings for the mathematics). The
Python classes keep the traits, options and counters and call :func:`reduced_step`; the digital
controller calls it from its own compiled period (:func:`breve.control._kernel.controller_period`), so a
mission's step and a direct ``DampingLaw.step`` are the same code. LAPACK goes through
:mod:`breve._lapack_jit` with the arguments scipy's wrappers pass (bit-equal to them).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from breve._lapack_jit import cholesky_solve, cholesky_upper, generalized_eigenvalues, spd_solve

#: ``DampingLaw.kernel_code`` of the shipped reduced steps.
EXPLICIT, IMEX, IMPLICIT_PD, SUBSTEPS = 0, 1, 2, 3
#: Which matrix a failed factorization was of (``reduced_step``'s third value), for the message.
FACTORED = ("M", "M + dt D", "M + dt D + dt^2 S")


@njit(cache=True)
def reduced_step(code: int, substeps: int, M: np.ndarray, D: np.ndarray, S: np.ndarray, f_explicit: np.ndarray,
                 v: np.ndarray, v_des: np.ndarray, dt: float) -> tuple[np.ndarray, int, int]:
    """One step of ``M v_dot = f_explicit - D (v - v_des)`` by the method ``code``.

    Args:
        code: ``EXPLICIT`` (E1), ``IMEX`` (I1), ``IMPLICIT_PD`` (I2; ``S`` (nb, nb), or (0, 0)
            for none, which is I1) or ``SUBSTEPS`` (S1, ``substeps`` of ``dt / substeps``).
        M, D: (nb, nb) SPD inertia and PSD damping; f_explicit, v, v_des: (nb,); dt: step [s].

    Returns:
        ``(v_next (nb,), info, which)``: LAPACK's info of the factorization (> 0: the matrix
        ``FACTORED[which]`` is not positive definite; v_next is then meaningless).
    """
    r = f_explicit - np.dot(D, v - v_des)
    if code == EXPLICIT:
        x, info = spd_solve(M, dt * r)
        return v + x, info, 0
    if code == IMEX or (code == IMPLICIT_PD and S.shape[0] == 0):
        x, info = spd_solve(M + dt * D, dt * r)
        return v + x, info, 1
    if code == IMPLICIT_PD:
        r = r - dt * np.dot(S, v - v_des)
        x, info = spd_solve(M + dt * D + (dt * dt) * S, dt * r)
        return v + x, info, 2
    h = dt / substeps
    F, info = cholesky_upper(M)
    if info != 0:
        return v.copy(), info, 0
    w = v + cholesky_solve(F, h * r)
    for _ in range(substeps - 1):
        w = w + cholesky_solve(F, h * (f_explicit - np.dot(D, w - v_des)))
    return w, 0, 0


@njit(cache=True)
def max_damping_rate(M: np.ndarray, D: np.ndarray) -> tuple[float, int]:
    """``(mu_max, info)``: the largest eigenvalue of ``D u = mu M u`` [1/s], clipped at 0 (a
    rounding-level negative value for D = 0), and dsygv's info (> nb: M is not SPD)."""
    w, info = generalized_eigenvalues(D, M)
    mu = w[-1]
    return (0.0 if 0.0 > mu else mu), info  # Python's max(mu, 0.0), NaN passed through
