"""Stability number of the damping mode: ``dt * mu_max`` with ``mu_max = max eig(M^-1 D)``.

The decay rates mu of ``e_dot = -M^-1 D e`` solve the generalized symmetric eigenproblem

    D u = mu M u,   M SPD, D symmetric PSD  =>  mu real, >= 0                            (1)

Explicit Euler is stable iff ``dt * mu_max < 2`` (docs/seed_diagnosis.md); compare the number with
``DampingLaw.stability_limit`` for any registered method.

These are called every control step on 9 x 9, so they go to LAPACK ``dsygv`` (values only;
compiled, :func:`breve.damping_laws._kernel.max_damping_rate`, the digital controller's period
calls the same kernel).
Median of 1e4 calls on 9 x 9 (this machine, numpy 2.4 / scipy 1.17):

    lapack.dsygv(D, M, jobz="N")                          5.4 us   <- used
    lapack.dsygvd / dsygvx(range="I", il=iu=n)             5.5 / 5.8 us
    dpotrf + dsygst + dsyevd / dsyevr(range="I")           6.5 / 6.7 us
    dpotrf + dtrtri + L^-1 D L^-T + dsyevd                 7.9 us
    scipy.linalg.eigh(D, M, eigvals_only=True)            15.2 us
    scipy.linalg.eigh(..., subset_by_index=[n-1, n-1])    18.3 us
    np.linalg.eigvals(np.linalg.solve(M, D)).real.max()   23.3 us
    np.linalg.cholesky + 2 solve_triangular + eigvalsh    29.8 us

All agree to 2e-13 relative. Asking for only the largest eigenvalue does not pay at n = 9.
"""

from __future__ import annotations

import math

import numpy as np

from breve.damping_laws import _kernel


def max_damping_rate(M: np.ndarray, D: np.ndarray) -> float:
    """mu_max = max eig(M^-1 D) [1/s] of eq. (1): the fastest damping decay rate.

    Args:
        M: (nb, nb) SPD reduced inertia (one triangle is read).
        D: (nb, nb) symmetric PSD damping.

    Returns:
        mu_max >= 0 (a rounding-level negative value for D = 0 is returned as 0).

    Raises:
        numpy.linalg.LinAlgError: M is not positive definite, or the eigensolver failed.
    """
    mu_max, info = _kernel.max_damping_rate(M, D)
    if info != 0:
        raise damping_rate_error(info, M.shape[0])
    return mu_max


def damping_rate_error(info: int, n: int) -> np.linalg.LinAlgError:
    """The error of a failed ``mu_max`` (dsygv's ``info`` on (n, n) matrices)."""
    if info > n:
        return np.linalg.LinAlgError(
            f"M is not positive definite (leading minor {info - n} of the Cholesky factor): "
            "M_breve must be SPD; near a singular Gamma check s_min_G"
        )
    return np.linalg.LinAlgError(f"LAPACK dsygv failed (info = {info}) on D u = mu M u")


def stability_number(M: np.ndarray, D: np.ndarray, dt: float) -> float:
    """``dt * mu_max`` (dimensionless): explicit Euler rings above 1 and diverges above 2.

    Args:
        M: (nb, nb) SPD reduced inertia.
        D: (nb, nb) symmetric PSD damping.
        dt: integration timestep [s].
    """
    return dt * max_damping_rate(M, D)


def critical_step(M: np.ndarray, D: np.ndarray) -> float:
    """Explicit Euler's critical timestep ``dt* = 2 / mu_max`` [s] (``math.inf`` when D = 0).

    Stable iff ``dt < dt*``; for ``explicit_euler_substeps`` with N substeps the bound is N dt*.
    """
    mu_max = max_damping_rate(M, D)
    return 2.0 / mu_max if mu_max > 0.0 else math.inf
