"""The circumcentroidal algebra after the Pinocchio pass, compiled (Numba, cached on disk).

This is the only copy of eqs. (1)-(3) and (6) of :mod:`breve.dynamics.circumcentroidal` (see its
docstring for the mathematics): Gamma and Gamma_dot from the centroidal map and the camera
Jacobian, the null rows of a redundant arm, the smallest singular values, the LU inverse and
the transformed inertia and Coriolis matrices. LAPACK goes through :mod:`breve._lapack_jit`
with the arguments scipy's wrappers use and the products through BLAS as NumPy's ``@`` does, so
the numbers are those the pure-Python implementation gave, bit for bit on the 6-DoF robots.

``algebra.py_func`` is the same source run by the interpreter (``NUMBA_DISABLE_JIT=1`` makes
every kernel do so): the explicit fallback, which a test runs against the compiled kernel.
"""

from __future__ import annotations

import numpy as np
from numba import njit

import math

from breve._put import put, put2
from breve._lapack_jit import det_sign, general_solve, inverse, singular_values, spd_solve, svd

#: Status codes of :func:`algebra`.
OK, SINGULAR, SVD_FAILED = 0, 1, 2
#: Tiers of :func:`reconstruct` (``breve.dynamics.reconstruction.ReconstructionTier``).
TIER_EXACT, TIER_DAMPED, TIER_HOLD = 0, 1, 2


@njit(cache=True)
def _assemble(J_com: np.ndarray, J_cam: np.ndarray, nv: int) -> np.ndarray:
    """Rows ``[J_com; 0; J_cam - [J_com; 0]; 0]`` (nv, nv): Gamma without its selector, or
    Gamma_dot from the time variations (the bus-rate rows are a constant selector)."""
    G = np.zeros((nv, nv))
    for j in range(nv):
        for i in range(3):
            G[i, j] = J_com[i, j]
            G[6 + i, j] = J_cam[i, j] - J_com[i, j]
            G[9 + i, j] = J_cam[3 + i, j]
    return G


@njit(cache=True)
def transformed(Gi: np.ndarray, Gd: np.ndarray, M: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M_hat = Gi^T M Gi`` (symmetrized) and ``C_hat = Gi^T (C - M Gi Gd) Gi``, eqs. (2)-(3)."""
    MH = np.dot(np.dot(Gi.T, M), Gi)
    MH = 0.5 * (MH + MH.T)
    CH = np.dot(np.dot(Gi.T, C - np.dot(M, np.dot(Gi, Gd))), Gi)
    return MH, CH


@njit(cache=True)
def algebra(Ag: np.ndarray, dAg: np.ndarray, J_cam: np.ndarray, dJ_cam: np.ndarray, M: np.ndarray,
            C: np.ndarray, v: np.ndarray, mass: float, held: np.ndarray, has_held: bool, freeze_floor: float):
    """Every post-Pinocchio term of one state.

    Args:
        Ag, dAg: (6, nv) centroidal map and its time variation (``data.Ag``, ``data.dAg``).
        J_cam, dJ_cam: (6, nv) camera Jacobian and its time variation, LOCAL_WORLD_ALIGNED.
        M, C: (nv, nv) mass and Coriolis matrices; v: (nv,) generalized velocity.
        mass: total mass [kg].
        held: (n,) the caller's last null basis vector (n = 7), used when ``has_held``.
        freeze_floor: ``s_min_J`` below which ``held`` is kept.

    Returns:
        ``(status, J_com, Gamma, Gamma_dot, Gamma_inv, M_hat, C_hat, y, z, s_min_G, s_min_J,
        frozen)``; ``status`` is ``SINGULAR`` when Gamma could not be inverted (the caller then
        falls back to a pseudo-inverse; M_hat, C_hat are not computed) and ``SVD_FAILED`` when
        LAPACK's SVD did not converge. ``z`` is (n,) for n = 7 and empty for n = 6.
    """
    nv = M.shape[0]
    J_com = Ag[:3] / mass
    dJ_com = dAg[:3] / mass
    G = _assemble(J_com, J_cam, nv)
    G[3, 3] = 1.0
    G[4, 4] = 1.0
    G[5, 5] = 1.0
    Gd = _assemble(dJ_com, dJ_cam, nv)
    J_e = G[6:12, 6:].copy()
    frozen = False
    z = np.zeros(nv - 6 if nv > 12 else 0)  # the (n,) kernel vector of a redundant arm
    Gi = np.empty((0, 0))
    MH, CH = Gi, Gi
    s_min_G, s_min_J = 0.0, 0.0
    status = OK
    if nv == 12:
        sv_J, info = singular_values(J_e)
        s_min_J = sv_J[-1]
    else:
        # eq. (6): the oriented unit kernel of J_e, its rate -J_e^+ J_e_dot z, the freeze.
        U, sv_J, Vt, info = svd(J_e)
        s_min_J = sv_J[-1]
        put(z, Vt[6])
        aug = np.empty((7, 7))
        put2(aug[:6], J_e)
        put(aug[6], z)
        if det_sign(aug) < 0.0:
            put(z, -z)
        frozen = has_held and s_min_J < freeze_floor
        if has_held and not frozen and np.dot(z, held) < 0.0:
            put(z, -z)  # along a trajectory the sign follows the previous basis
        if frozen:
            put(z, held)
        elif sv_J[-1] > 0.0:  # J_e^+ = Vt[:6]^T diag(1/s) U^T (exactly singular: rate left 0)
            w = np.dot(Gd[6:12, 6:].copy(), z)
            put(Gd[12, 6:], -np.dot(Vt[:6].T.copy(), np.dot(U.T.copy(), w) / sv_J))
        put(G[12, 6:], z)
    y = np.dot(G, v)
    if info != 0:
        status = SVD_FAILED
    else:
        sv_G, info = singular_values(G)
        s_min_G = sv_G[-1]
        if info != 0:
            status = SVD_FAILED
        else:
            Gi, info = inverse(G)
            if info != 0:
                status = SINGULAR
            else:
                MH, CH = transformed(Gi, Gd, M, C)
    return status, J_com, G, Gd, Gi, MH, CH, y, z, s_min_G, s_min_J, frozen


@njit(cache=True)
def generalized_force(Gamma: np.ndarray, f_c: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``tau = Gamma^T [f_c; F]`` (nv,), eq. (5): the actuator-frame generalized force ``[f_B; tau_B;
    tau_arm]`` of the CoM force ``f_c`` (3,) [N, world] and the reduced wrench ``F`` (nv - 3,). The
    one copy: the controller's command, the seed's plant and
    :func:`breve.dynamics.circumcentroidal.generalized_forces` call it."""
    wrench = np.empty(F.shape[0] + 3)
    put(wrench[:3], f_c)
    put(wrench[3:], F)
    return np.dot(Gamma.T, wrench)


@njit(cache=True)
def com_increment(f_c: np.ndarray, C_hat: np.ndarray, y: np.ndarray, mass: float, dt: float) -> np.ndarray:
    """``dt (f_c - C_hat[:3] y) / m`` (3,): the CoM channel's row of eq. (4) over ``dt`` [s] (``dt``
    1: the CoM acceleration ``v_c_dot`` itself; the Coriolis row is zero to round-off, the
    channel decouples). The one copy (the seed's plant, :func:`breve.dynamics.circumcentroidal.reduced_acceleration`)."""
    return dt * (f_c - np.dot(np.ascontiguousarray(C_hat[:3]), y)) / mass


@njit(cache=True)
def rate_corrected(y_next: np.ndarray, Gamma_dot: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    """``y_next - dt Gamma_dot v`` (nv,): what a step reconstructs at the current configuration
    (``breve.dynamics.circumcentroidal.gamma_rate_corrected`` explains why)."""
    return y_next - dt * np.dot(Gamma_dot, v)


@njit(cache=True)
def reconstruct(Gamma: np.ndarray, y: np.ndarray, lam: float, theta_dot_last: np.ndarray) -> tuple[np.ndarray, int]:
    """``v = Gamma^-1 y`` row by row in priority order (:mod:`breve.dynamics.reconstruction`, its
    only copy): ``omega_B`` exactly, the arm rates by an exact LU solve (``lam == 0``) or the
    Tikhonov-damped normal equations, held at ``theta_dot_last`` (n,) when that fails or is not
    finite, then ``v_B`` from the CoM row. Returns ``(v (nv,), tier)``."""
    n = Gamma.shape[0] - 6
    omega = y[3:6].copy()
    rhs = y[6:] - np.dot(np.ascontiguousarray(Gamma[6:, 3:6]), omega)
    tier = TIER_EXACT if lam == 0.0 else TIER_DAMPED
    theta_dot = theta_dot_last.copy()
    solved = False
    if math.isfinite(rhs.sum()):  # a sum is non-finite iff some entry is
        J = np.ascontiguousarray(Gamma[6:, 6:])
        if tier == TIER_EXACT:
            x, info = general_solve(J, rhs)
        else:
            x, info = spd_solve(np.dot(J.T, J) + lam * lam * np.eye(n), np.dot(J.T, rhs))
        if info == 0 and math.isfinite(x.sum()):
            theta_dot, solved = x, True
    if not solved:
        tier = TIER_HOLD
    v_B = com_row_solve(Gamma, y[0:3], np.concatenate((omega, theta_dot)))
    return np.concatenate((v_B, omega, theta_dot)), tier


@njit(cache=True)
def com_row_solve(J_com: np.ndarray, v_c: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """``v_B`` (3,) [m/s, bus frame] from the CoM row ``J_com v = v_c`` (``J_com`` (3, nv), or
    Gamma's first three rows) with the rest of ``v`` (nv - 3,) given. The row's ``v_B`` block is
    exactly ``R_WB`` (the CoM moves rigidly with a bus translation), so its inverse is the
    transpose. The one copy: :func:`reconstruct` and
    :func:`breve.dynamics.reconstruction.project_momentum` call it."""
    return np.dot(np.ascontiguousarray(J_com[0:3, 0:3]).T, v_c - np.dot(np.ascontiguousarray(J_com[0:3, 3:]), rest))
