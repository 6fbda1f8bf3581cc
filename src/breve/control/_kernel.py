"""The control law of one step, compiled (Numba, cached on disk).

The only copy of the building blocks of :mod:`breve.control.laws` (conditioning ramp, quaternion
error and its rate Jacobian, CoM force, pointing angle) and of the coordinated law's arithmetic,
eqs. (1)-(3) of :mod:`breve.control.coordinated` (see their docstrings for the mathematics). The
Python classes keep the spec, the gains and the law's state and call :func:`law`; products go
through BLAS (``np.dot``) as NumPy's ``@`` computes them, so the numbers are the pure-Python
implementation's, bit for bit. ``func.py_func`` runs the same source in the interpreter.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from breve.dynamics._kernel import generalized_force
from breve.damping_laws._kernel import max_damping_rate, reduced_step
from breve._guard import within
from breve._put import put, put2
from breve._lapack_jit import general_solve_columns, symmetric_eigen

#: ``controller.mode`` codes.
MODES = {"coordinated": 0, "base": 1, "com": 2}


class LawConfig(NamedTuple):
    """The coordinated law's configuration, built once from the spec
    (:attr:`breve.control.coordinated.CoordinatedController.config`): everything :func:`law`
    reads besides the state, as one typed record that the compiled law and the interpreted one
    (``law.py_func``) read alike (Numba types a named tuple field by field)."""

    com_K: float           # CoM stiffness [N/m] (shaped: its rate squared [1/s^2])
    com_D: float           # CoM damping [N s/m] (shaped: its rate [1/s])
    F_max: float           # CoM force limit [N]
    c_low: float           # conditioning ramp: s_min_G at and below which the gains are c_floor
    c_high: float          # ... and at and above which they are whole
    c_floor: float
    K_b: np.ndarray        # (3,) bus attitude stiffness (shaped: rates squared)
    D_b: np.ndarray        # (3,) bus attitude damping (shaped: rates)
    K_e: np.ndarray        # (6,) camera position, rotation stiffness
    D_e: np.ndarray        # (6,) camera position, rotation damping
    derate_bus: bool       # the ramp scales the bus gains too
    mode: int              # MODES
    integ_on: bool         # camera position integral
    K_i: float             # its gain
    integ_limit: float     # its clamp per axis [m s]
    r_cam: float           # camera standoff from the CoM [m]
    n_null: int            # null-space coordinates (n - 6)
    posture_on: bool       # the null-space posture pull, eq. (3)
    K_N: float
    D_N: float
    with_stiffness: bool   # return the linearised stiffness (implicit-stiffness damping laws)
    shaped: bool           # controller.gains: auto (the gains are rates)


class PeriodConfig(NamedTuple):
    """The digital controller's configuration for :func:`controller_period`, built once from the
    spec and the robot (:class:`breve.control.digital.DigitalController`; rebuilt when its joint
    limits are set): the law's, the period and the actuators'."""

    law: LawConfig
    dt: float              # control period [s]
    thrust_limit: float    # [N] per bus axis (0.0 when not limited)
    thrust_limited: bool
    wheel_limit: float     # [N m] per bus axis (0.0 when not limited)
    wheel_limited: bool
    damping: int           # the damping law's kernel code (breve.damping_laws._kernel)
    substeps: int          # its substeps per period
    absurd: float          # the divergence guard's bound on the outputs
    joint_limit: np.ndarray  # (n,) joint torque limits [N m]
    speed_limit: np.ndarray  # (n,) joint rated speeds [rad/s]


@njit(cache=True)
def conditioning_ramp(s_min: float, low: float, high: float, floor: float) -> float:
    """Gain scale gamma(s_min): ``floor`` at and below ``low``, 1 at and above ``high``, linear between."""
    if s_min <= low:
        return floor
    if s_min >= high:
        return 1.0
    return floor + (1.0 - floor) * (s_min - low) / (high - low)


@njit(cache=True)
def quaternion_error(R_err: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit quaternion (epsilon (3,), eta) of a rotation matrix, with eta >= 0 (shortest way)."""
    tr = R_err[0, 0] + R_err[1, 1] + R_err[2, 2]
    eps = np.zeros(3)
    if tr > 0.0:
        w = 0.5 * math.sqrt(1.0 + tr)
        d = 4.0 * w
        eps[0] = (R_err[2, 1] - R_err[1, 2]) / d
        eps[1] = (R_err[0, 2] - R_err[2, 0]) / d
        eps[2] = (R_err[1, 0] - R_err[0, 1]) / d
        return eps, w
    # Near a half turn: take the largest diagonal term for a stable extraction.
    i = 0
    if R_err[1, 1] > R_err[0, 0]:
        i = 1
    if R_err[2, 2] > R_err[i, i]:
        i = 2
    j, k = (i + 1) % 3, (i + 2) % 3
    r = math.sqrt(max(1.0 + R_err[i, i] - R_err[j, j] - R_err[k, k], 0.0))
    eps[i] = 0.5 * r
    s = 0.5 / r
    w = (R_err[k, j] - R_err[j, k]) * s
    eps[j] = (R_err[j, i] + R_err[i, j]) * s
    eps[k] = (R_err[k, i] + R_err[i, k]) * s
    if w < 0.0:
        return -eps, -w
    return eps, w


@njit(cache=True)
def attitude_error(R_err: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """(eps (3,), eta, J (3, 3)) of ``R_err = R_desired^T R_actual``: the quaternion-error vector
    and its rate Jacobian ``J = 0.5 (eta I + [eps]x)`` (rate in the actual body frame)."""
    eps, eta = quaternion_error(R_err)
    h, x, y, z = 0.5 * eta, 0.5 * eps[0], 0.5 * eps[1], 0.5 * eps[2]
    J = np.empty((3, 3))
    J[0, 0], J[0, 1], J[0, 2] = h, -z, y
    J[1, 0], J[1, 1], J[1, 2] = z, h, -x
    J[2, 0], J[2, 1], J[2, 2] = -y, x, h
    return eps, eta, J


@njit(cache=True)
def angle_between_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two unit vectors [deg]: ``2 atan2(|a - b|, |a + b|)``, accurate near 0 and
    near 180 deg, where ``acos(a . b)`` loses half the digits."""
    d, s = a - b, a + b
    return math.degrees(2.0 * math.atan2(math.sqrt(np.dot(d, d)), math.sqrt(np.dot(s, s))))


@njit(cache=True)
def com_force(mass, p_c, v_c, p_cd, v_cd, a_cd, K, D, F_max) -> tuple[np.ndarray, bool]:
    """CoM law ``f_c = m a_cd - K (p_c - p_cd) - D (v_c - v_cd)``, norm-saturated at ``F_max``;
    returns (f_c_W (3,) [N], saturated)."""
    f = mass * a_cd - K * (p_c - p_cd) - D * (v_c - v_cd)
    n = math.sqrt(np.dot(f, f))
    if n > F_max:
        return f * (F_max / n), True
    return f, False


@njit(cache=True)
def gains(gamma: float, K_b, D_b, K_e, D_e, n_null: int, derate_bus: bool, mode: int):
    """(K (nb,), D (nb,)) diagonal gains after the conditioning ramp and the mode (see
    :meth:`breve.control.coordinated.CoordinatedController.gains`)."""
    k_bus = gamma if derate_bus else 1.0
    nb = 9 + n_null
    K = np.zeros(nb)
    D = np.zeros(nb)
    put(K[:3], k_bus * K_b)
    put(D[:3], k_bus * D_b)
    put(K[3:9], gamma * K_e)
    put(D[3:9], gamma * D_e)
    if mode == 1:
        K[3:] = 0.0
    elif mode == 2:
        K[:] = 0.0
    return K, D


@njit(cache=True)
def task_jacobian(J_b: np.ndarray, J_e: np.ndarray, R_W_cam: np.ndarray, n_null: int) -> np.ndarray:
    """J_x (nb, nb) of eq. (1): ``blkdiag(J_b, I3, J_e R_e^T, I_null)``."""
    nb = 9 + n_null
    J_x = np.zeros((nb, nb))
    put2(J_x[0:3, 0:3], J_b)
    J_x[3, 3] = J_x[4, 4] = J_x[5, 5] = 1.0
    put2(J_x[6:9, 6:9], np.dot(J_e, R_W_cam.T))
    for i in range(9, nb):
        J_x[i, i] = 1.0
    return J_x


@njit(cache=True)
def task_stiffness(K: np.ndarray, J_x: np.ndarray) -> np.ndarray:
    """``J_x^T diag(K) J_x`` (nb, nb): the diagonal gains' linearised stiffness (the law's
    ``S``; at zero task error :meth:`~breve.control.coordinated.CoordinatedController.matrices`)."""
    return np.dot(J_x.T, K.reshape(-1, 1) * J_x)


@njit(cache=True)
def damping_matrix(D_diag: np.ndarray, R_W_cam: np.ndarray) -> np.ndarray:
    """D_breve (nb, nb): diagonal, with the camera's rotational block in camera axes (``R D R^T``)."""
    D = np.diag(D_diag)
    Rd = R_W_cam * D_diag[6:9]  # R diag(d) without forming diag(d)
    put2(D[6:9, 6:9], np.dot(Rd, R_W_cam.T))
    return D


@njit(cache=True)
def spd_sqrt(M: np.ndarray) -> np.ndarray:
    """The symmetric square root ``M^(1/2)`` (n, n) of a symmetric positive definite ``M``."""
    if not np.all(np.isfinite(M)):
        raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
    w, V, info = symmetric_eigen(M)   # dsyevd, as np.linalg.eigh
    if info > 0:
        raise np.linalg.LinAlgError("Internal algorithm failed to converge.")
    return np.dot(V * np.sqrt(np.maximum(w, 0.0)), V.T)


@njit(cache=True)
def task_inertia(M_breve: np.ndarray, n_null: int) -> np.ndarray:
    """The (9, 9) inertia the task block moves with: ``M_breve``'s task block, or for a redundant
    arm the Schur complement ``M_tt - M_tN M_NN^-1 M_Nt``, whose inverse is the task block of
    ``M_breve^-1`` (the null coordinate is free to move under a task force: the posture acts
    through its own columns, eq. (3) of :mod:`breve.control.coordinated`)."""
    M_tt = np.ascontiguousarray(M_breve[:9, :9])
    if n_null == 0:
        return M_tt
    M_tN = np.ascontiguousarray(M_breve[:9, 9:])
    M_NN = np.ascontiguousarray(M_breve[9:, 9:])
    if not (np.all(np.isfinite(M_NN)) and np.all(np.isfinite(M_tN))):
        raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
    X, info = general_solve_columns(M_NN, M_tN.T.copy())
    if info > 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
    return M_tt - np.dot(M_tN, X)


@njit(cache=True)
def modal_matrices(M_task: np.ndarray, K_rate: np.ndarray, D_rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inertia-shaped (modal) task gains, ``controller.gains: auto`` (see
    :mod:`breve.control.tuning`): ``D = M^(1/2) diag(D_rate) M^(1/2)`` and
    ``K_lin = M^(1/2) diag(K_rate) M^(1/2)`` on the task inertia ``M`` (:func:`task_inertia`), so
    that ``M^-1 D`` has exactly the eigenvalues ``D_rate`` [1/s] and ``M^-1 K_lin`` the eigenvalues
    ``K_rate`` [1/s^2], with common eigenvectors: in the mass-normalised coordinates
    ``M^(1/2) e`` every mode is a decoupled second-order system at its asked rate."""
    R = spd_sqrt(M_task)
    return np.dot(R * D_rate, R), np.dot(R * K_rate, R)


@njit(cache=True)
def law(cfg, mass, p_c, v_c, v_c_true, R_WB, R_We, p_cam, s_min_G, M_breve, C_breve, C_c, v, q_arm, Z,
        p_cd, v_cd, a_cd, R_bd, omega_bd_D, R_ed, nu_des, theta_ref, dt, v_des_prev, has_prev, integral):
    """One decision of the coordinated law (eqs. (1)-(3) of :mod:`breve.control.coordinated`)
    under its configuration ``cfg`` (a :class:`LawConfig`).

    ``shaped`` (``controller.gains: auto``): the gains are rates, not gains. ``com_K``,
    ``com_D`` [1/s^2, 1/s] are multiplied by the mass, and ``K``/``D`` per task axis give the
    task block's damping and stiffness through :func:`modal_matrices`; the stiffness acts on the
    small-angle error ``W x = [2 eps_b; x_pos; 2 R_e eps_e]`` through ``(W J_x)^T`` (``W J_x = I``
    at zero error, so ``K_lin`` is the linearised stiffness itself).

    ``p_c``, ``v_c`` are the CoM position and velocity as navigation reports them, ``v_c_true``
    the true one (``dyn.v_c``); ``theta_ref`` (n,) is the posture reference (the arm angles
    themselves when none is set).

    Returns:
        ``(f_c, f_sat, D, f_explicit, v_des, S, F_breve, x, e, gamma, K, Dd, z_b_deg, z_e_deg,
        integral)``: the CoM force and its saturation flag, the damping matrix, the explicit
        forces, the desired velocity, the linearised stiffness (empty unless ``with_stiffness``),
        the commanded reduced wrench, task and velocity errors, the ramp and the gains used, the
        pointing errors [deg] and the updated camera position integral.
    """
    n_null, mode, shaped, r_cam = cfg.n_null, cfg.mode, cfg.shaped, cfg.r_cam
    nb = 9 + n_null
    com_K, com_D = cfg.com_K, cfg.com_D
    if shaped:
        com_K, com_D = mass * com_K, mass * com_D
    f_c, f_sat = com_force(mass, p_c, v_c, p_cd, v_cd, a_cd, com_K, com_D, cfg.F_max)
    R_err_b = np.dot(R_bd.T, R_WB)
    eps_b, _, J_b = attitude_error(R_err_b)
    eps_e, _, J_e = attitude_error(np.dot(R_ed.T, R_We))
    omega_des_B = np.dot(R_err_b.T, omega_bd_D)
    x_pos = (p_cam - p_c) - r_cam * R_ed[:, 2]
    x = np.zeros(nb)
    put(x[0:3], eps_b)
    put(x[3:6], x_pos)
    put(x[6:9], eps_e)
    if n_null > 0:
        put(x[9:], np.dot(Z.T, q_arm - theta_ref))
    gamma = conditioning_ramp(s_min_G, cfg.c_low, cfg.c_high, cfg.c_floor)
    K, Dd = gains(gamma, cfg.K_b, cfg.D_b, cfg.K_e, cfg.D_e, n_null, cfg.derate_bus, mode)
    v_des = np.zeros(nb)
    put(v_des[0:3], omega_des_B)
    put(v_des[3:9], nu_des)
    if mode == 1:
        v_des[3:] = 0.0
    elif mode == 2:
        v_des[:] = 0.0
    a_des = (v_des - v_des_prev) / dt if has_prev else np.zeros(nb)
    J_x = task_jacobian(J_b, J_e, R_We, n_null)
    e = v - v_des
    if shaped:
        D = np.zeros((nb, nb))
        D_task, K_lin = modal_matrices(task_inertia(M_breve, n_null), K[:9].copy(), Dd[:9].copy())
        put2(D[:9, :9], D_task)
        # W J_x (9, nb), W = blkdiag(2 I, I, 2 R_e): the rows of the task block
        WJ = J_x[:9, :].copy()
        for i in range(3):
            for j in range(3):
                WJ[i, j] *= 2.0
        put2(WJ[6:9, 6:9], 2.0 * np.dot(R_We, np.ascontiguousarray(J_x[6:9, 6:9])))
        WJ_T = np.ascontiguousarray(WJ.T)
        Wx = x[:9].copy()
        for i in range(3):
            Wx[i] *= 2.0
        put(Wx[6:9], 2.0 * np.dot(R_We, x[6:9].copy()))
        stiffness = np.dot(WJ_T, np.dot(K_lin, Wx))
    else:
        D = damping_matrix(Dd, R_We)
        stiffness = np.dot(J_x.T, K * x)
    if cfg.integ_on and mode == 0:
        # Camera position integral with anti-windup: the integrated error is clamped per axis.
        integral = np.minimum(np.maximum(integral + dt * x_pos, -cfg.integ_limit), cfg.integ_limit)
        pull = gamma * cfg.K_i * integral
        for i in range(3):
            stiffness[3 + i] += pull[i]
    FF = np.dot(M_breve, a_des)
    coupling = -np.dot(C_c, v_c_true)  # the plant's own CoM coupling, at the true CoM velocity
    f_explicit = -np.dot(C_breve, e) - stiffness + coupling + FF
    F_breve = FF + np.dot(C_breve, v_des) - np.dot(D, e) - stiffness
    if cfg.posture_on and n_null > 0:
        # eq. (3): through the inertia's null columns, invisible to the task
        a_N = -cfg.K_N * x[9:] - cfg.D_N * v[9:]
        posture = np.dot(M_breve[:, 9:].copy(), a_N)
        f_explicit = f_explicit + posture
        F_breve = F_breve + posture
    if cfg.with_stiffness and shaped:
        S = np.dot(WJ_T, np.dot(K_lin, WJ))
    elif cfg.with_stiffness:
        S = task_stiffness(K, J_x)
    else:
        S = np.empty((0, 0))
    z_b = angle_between_deg(R_WB[:, 2].copy(), R_bd[:, 2].copy())
    z_e = angle_between_deg(R_We[:, 2].copy(), R_ed[:, 2].copy())
    return f_c, f_sat, D, f_explicit, v_des, S, F_breve, x, e, gamma, K, Dd, z_b, z_e, integral


@njit(cache=True)
def _clip_block(tau: np.ndarray, start: int, limit: float, limited: bool) -> np.ndarray:
    """Clip ``tau[start:start+3]`` in place to ``[-limit, limit]``; the saturated axes."""
    sat = np.zeros(3, dtype=np.bool_)
    if limited:
        for k in range(3):
            a = tau[start + k]
            if abs(a) > limit:
                sat[k] = True
                tau[start + k] = min(max(a, -limit), limit)
    return sat


@njit(cache=True)
def command(M, v, v_next, dt, C_hat_rows, y, Gamma, f_c, thrust_limit, thrust_limited, wheel_limit,
            wheel_limited, joint_limit, speed_limit, theta_dot):
    """The actuator command of a decision (:meth:`breve.control.digital.DigitalController.command`).

    ``F = M (v_next - v) / dt + C_hat[3:] y`` is the reduced wrench under which the nominal model
    moves as the damping law says; ``tau = Gamma^T [f_c; F]`` (eq. (5) of the dynamics), then the
    thruster and wheel limits per bus axis, the joint drives' rated speed (no torque that would
    drive a joint past it) and their torque limits.

    Returns:
        (tau, demand, F, thrust_sat (3,), wheel_sat (3,), joint_sat (n,), speed_limited (n,)).
    """
    F = np.dot(M, v_next - v) / dt + np.dot(C_hat_rows, y)
    demand = generalized_force(Gamma, f_c, F)
    tau = demand.copy()
    thrust_sat = _clip_block(tau, 0, thrust_limit, thrust_limited)
    wheel_sat = _clip_block(tau, 3, wheel_limit, wheel_limited)
    n = tau.shape[0] - 6
    speed_lim = np.zeros(n, dtype=np.bool_)
    joint_sat = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        a = tau[6 + i]
        if abs(theta_dot[i]) >= speed_limit[i] and a * theta_dot[i] > 0.0:
            speed_lim[i] = True  # the drive withholds torque that would drive it past its rated speed
            a = 0.0
        if abs(a) > joint_limit[i]:
            joint_sat[i] = True
            a = min(max(a, -joint_limit[i]), joint_limit[i])
        tau[6 + i] = a
    return tau, demand, F, thrust_sat, wheel_sat, joint_sat, speed_lim


#: :func:`controller_period`'s status: the damping law's factorization or dsygv failed (the caller raises).
PERIOD_OK, PERIOD_STEP_FAILED, PERIOD_EIG_FAILED = 0, 1, 2


#: What :func:`controller_period` returns packed, in this order: its float outputs in one (L,)
#: array (each (m, m) matrix row by row) and its flags in one bool array. Numba boxes every
#: array a kernel returns to Python at ~0.45 us each (a Python-level call to fetch the array's
#: type, here), while a slice of one returned array costs ~0.18: 21 arrays a period made the
#: period's return its dearest part. The lengths are in :func:`period_slices`.
PERIOD_FLOATS = (
    "f_c",          # (3,) CoM force [N], after its limit
    "D",            # (nb, nb) damping matrix
    "f_explicit",   # (nb,) the explicit forces of the reduced step
    "v_des",        # (nb,) desired reduced velocity
    "S",            # (nb, nb) linearised stiffness ((0, 0) unless with_stiffness)
    "F_law",        # (nb,) the law's reduced wrench
    "x",            # (nb,) task errors
    "e",            # (nb,) velocity errors
    "K",            # (nb,) stiffness after the ramp and mode
    "Dd",           # (nb,) damping after the ramp and mode
    "integral",     # (3,) the camera position integral, updated
    "f_applied",    # (3,) the CoM force with actuation noise
    "v_next",       # (nb,) the damping law's next reduced velocity
    "tau",          # (nv,) the command [f_B; tau_B; tau_arm], limited
    "demand",       # (nv,) the command before the limits
    "F",            # (nb,) the reduced wrench the command gives
)
PERIOD_FLAGS = (
    "thrust_sat",   # (3,) thrust limited per bus axis
    "wheel_sat",    # (3,) wheel torque limited per bus axis
    "joint_sat",    # (n,) joint torque limited
    "speed_lim",    # (n,) joint at its rated speed
)


def period_slices(nb: int, nv: int, with_stiffness: bool) -> tuple[tuple[slice, ...], tuple[slice, ...]]:
    """The slices of :data:`PERIOD_FLOATS` in the packed float array and of :data:`PERIOD_FLAGS`
    in the packed flags, for ``nb`` reduced coordinates, ``nv`` velocities (``n = nv - 6`` joints)."""
    n = nv - 6
    lengths = {"f_c": 3, "D": nb * nb, "S": nb * nb if with_stiffness else 0, "integral": 3, "f_applied": 3,
               "tau": nv, "demand": nv, "thrust_sat": 3, "wheel_sat": 3, "joint_sat": n, "speed_lim": n}

    def cut(names):
        out, at = [], 0
        for name in names:
            size = lengths.get(name, nb)
            out.append(slice(at, at + size))
            at += size
        return tuple(out)

    return cut(PERIOD_FLOATS), cut(PERIOD_FLAGS)


@njit(cache=True)
def _put_at(buf, at, a):
    """Copy the (m,) or (m, k) array ``a`` (row by row) into ``buf`` from ``at``; the next offset."""
    for value in a.flat:
        buf[at] = value
        at += 1
    return at


@njit(cache=True)
def _packed(f_c, D, f_explicit, v_des, S, F_law, x, e, K, Dd, integral, f_applied, v_next, tau, demand, F,
            thrust_sat, wheel_sat, joint_sat, speed_lim):
    """:data:`PERIOD_FLOATS` and :data:`PERIOD_FLAGS` packed (copies: the same values)."""
    floats = np.empty(f_c.size + D.size + f_explicit.size + v_des.size + S.size + F_law.size + x.size + e.size
                      + K.size + Dd.size + integral.size + f_applied.size + v_next.size + tau.size + demand.size
                      + F.size)
    at = _put_at(floats, 0, f_c)
    at = _put_at(floats, at, D)
    at = _put_at(floats, at, f_explicit)
    at = _put_at(floats, at, v_des)
    at = _put_at(floats, at, S)
    at = _put_at(floats, at, F_law)
    at = _put_at(floats, at, x)
    at = _put_at(floats, at, e)
    at = _put_at(floats, at, K)
    at = _put_at(floats, at, Dd)
    at = _put_at(floats, at, integral)
    at = _put_at(floats, at, f_applied)
    at = _put_at(floats, at, v_next)
    at = _put_at(floats, at, tau)
    at = _put_at(floats, at, demand)
    _put_at(floats, at, F)
    flags = np.empty(thrust_sat.size + wheel_sat.size + joint_sat.size + speed_lim.size, np.bool_)
    at = _put_at(flags, 0, thrust_sat)
    at = _put_at(flags, at, wheel_sat)
    at = _put_at(flags, at, joint_sat)
    _put_at(flags, at, speed_lim)
    return floats, flags


def flat_config(cfg: PeriodConfig) -> tuple:
    """``cfg`` as the plain nested tuple :func:`controller_period` takes (``(law fields, dt, ...)``).

    Numba types a plain tuple's fields in C but a named tuple's field by field in Python: the
    controller's configuration crossed into the compiled period in 2.93 us a call as a
    :class:`PeriodConfig` and crosses in 0.86 us as this tuple (a no-op kernel, this machine);
    the period rebuilds the named tuples inside, where they cost nothing.
    """
    return (tuple(cfg.law), *cfg[1:])


@njit(cache=True)
def controller_period(cfg_flat, mass, p_c, v_c, v_c_true, R_WB, R_We, p_cam, s_min_G, M_breve, C_breve, C_c, v, q_arm, Z,
                      C_hat_rows, y, Gamma, theta_dot, p_cd, v_cd, a_cd, R_bd, omega_bd_D, R_ed, nu_des,
                      theta_ref, v_des_prev, has_prev, integral, force_offset, force_noisy):
    """One whole control period of the digital controller, in one call: the law (:func:`law`),
    the actuation noise on the saturated CoM force (``+ force_offset`` when ``force_noisy``),
    the damping law's reduced step (:func:`breve.damping_laws._kernel.reduced_step`), the
    actuator command with its limits (:func:`command`) and ``mu_max`` of the law's ``(M, D)``
    (:func:`breve.damping_laws._kernel.max_damping_rate`).

    ``cfg_flat`` is the configuration (a :class:`PeriodConfig` as :func:`flat_config` flattens
    it). The divergence guard's common path is
    folded in: the ``sound`` bit says that the CoM force, the law's wrench and the command (``F``,
    ``tau``) are finite and within ``cfg.absurd``.

    Returns:
        ``(status, info, which, floats, flags, f_sat, gamma, z_b, z_e, mu_max, sound)``: the array
        outputs packed (:data:`PERIOD_FLOATS`, :data:`PERIOD_FLAGS`, cut by
        :func:`period_slices`); ``f_sat`` the CoM force was limited, ``gamma`` the conditioning
        ramp, ``z_b``, ``z_e`` the bus and camera pointing errors [deg], ``mu_max`` the fastest
        damping rate of ``(M, D)`` [1/s], ``sound`` the outputs are finite and within
        ``cfg.absurd``. ``status`` says which stage failed (``info`` its LAPACK info, ``which``
        the factored matrix of a failed reduced step); the outputs are then empty.
    """
    cfg = PeriodConfig(LawConfig(*cfg_flat[0]), *cfg_flat[1:])
    lc = cfg.law
    dt = cfg.dt
    (f_c, f_sat, D, f_explicit, v_des, S, F_law, x, e, gamma, K, Dd, z_b, z_e, integral_next) = law(
        lc, mass, p_c, v_c, v_c_true, R_WB, R_We, p_cam, s_min_G, M_breve, C_breve, C_c, v, q_arm, Z,
        p_cd, v_cd, a_cd, R_bd, omega_bd_D, R_ed, nu_des, theta_ref, dt, v_des_prev, has_prev, integral)
    f_applied = f_c + force_offset if force_noisy else f_c
    v_next, info, which = reduced_step(cfg.damping, cfg.substeps, M_breve, D, S, f_explicit, v, v_des, dt)
    if info != 0:
        return PERIOD_STEP_FAILED, info, which, np.zeros(0), np.zeros(0, np.bool_), f_sat, gamma, z_b, z_e, 0.0, False
    tau, demand, F, thrust_sat, wheel_sat, joint_sat, speed_lim = command(
        M_breve, v, v_next, dt, C_hat_rows, y, Gamma, f_applied, cfg.thrust_limit, cfg.thrust_limited,
        cfg.wheel_limit, cfg.wheel_limited, cfg.joint_limit, cfg.speed_limit, theta_dot)
    bound = cfg.absurd
    sound = within(f_c, bound) and within(F_law, bound) and within(F, bound) and within(tau, bound)
    if lc.shaped:
        # the shaped damping's rates are the asked ones by construction (M^-1 D is similar to
        # diag(rates) on the task inertia, whose inverse is M_breve^-1's task block): no dsygv
        mu_max, info = float(np.max(Dd[:9])), 0
    else:
        mu_max, info = max_damping_rate(M_breve, D)
    if info != 0:
        return PERIOD_EIG_FAILED, info, 0, np.zeros(0), np.zeros(0, np.bool_), f_sat, gamma, z_b, z_e, 0.0, False
    floats, flags = _packed(f_c, D, f_explicit, v_des, S, F_law, x, e, K, Dd, integral_next, f_applied, v_next, tau,
                            demand, F, thrust_sat, wheel_sat, joint_sat, speed_lim)
    return PERIOD_OK, 0, 0, floats, flags, f_sat, gamma, z_b, z_e, mu_max, sound
