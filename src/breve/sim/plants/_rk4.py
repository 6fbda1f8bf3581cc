"""The multibody plant's step compiled whole: RK4 on the group (Runge-Kutta-Munthe-Kaas), a run of
free flight in one call, the joints resting on their stops, the gyrostat's wheels (see
:mod:`breve.sim.plants.multibody` for the scheme). A plant step (four ABA evaluations, three
stage points and the final point on the group) is one compiled call instead of some twenty
Python to C++ calls. The tree is passed to every kernel as its first three arguments
(``rk4_step(*tree, q, v, tau, ...)``; :mod:`breve.sim.plants._tree`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from breve._lapack_jit import general_solve
from breve.sim.plants._aba import aba_into, workspace
from breve.sim.plants._liegroup import integrate_into, jlog6_exp6_into


@njit(cache=True)
def _rate_into(J, w, k):
    """``k = xi_dot``: ``J w[:6]`` on the free flyer, ``w`` on the arm."""
    for r in range(6):
        s = 0.0
        for j in range(6):
            s += J[r, j] * w[j]
        k[r] = s
    for r in range(6, w.shape[0]):
        k[r] = w[r]


@njit(cache=True)
def _resting_into(joint, body, extra, q, v, tau, lower, upper, ws, a):
    """Hold the joints resting on a stop: a joint on its stop, not moving out and accelerated
    outward is held there by the joint torque that zeroes its acceleration, ``a += M^-1 E lambda``
    with ``E^T (a + M^-1 E lambda) = 0`` over those joints (columns ``E``; arm angles ``q[7:]``,
    rates ``v[6:]``). ``M^-1 E`` is read off ABA itself: ``ABA(q, 0, e_j) - ABA(q, 0, 0)``."""
    nv = v.shape[0]
    n_arm = nv - 6
    cols = np.empty(n_arm, dtype=np.int64)
    r = 0
    for j in range(n_arm):
        theta, theta_dot, alpha = q[7 + j], v[6 + j], a[6 + j]
        if ((theta >= upper[j] and theta_dot >= 0.0 and alpha > 0.0)
                or (theta <= lower[j] and theta_dot <= 0.0 and alpha < 0.0)):
            cols[r] = 6 + j
            r += 1
    if r == 0:
        return
    zero, unit = np.zeros(nv), np.zeros(nv)
    bias, col = np.empty(nv), np.empty(nv)
    Minv_E = np.empty((nv, r))
    aba_into(joint, body, extra, q, zero, zero, ws, bias)  # M^-1 (-g): zero without gravity
    for c in range(r):
        unit[cols[c]] = 1.0
        aba_into(joint, body, extra, q, zero, unit, ws, col)
        unit[cols[c]] = 0.0
        for i in range(nv):
            Minv_E[i, c] = col[i] - bias[i]
    G = np.empty((r, r))
    rhs = np.empty(r)
    for c in range(r):
        rhs[c] = -a[cols[c]]
        for d in range(r):
            G[c, d] = Minv_E[cols[c], d]
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(rhs))):
        return  # a state gone non-finite: leave it to the loop's divergence check (no LinAlgError)
    lam, info = general_solve(G, rhs)   # dgesv, as np.linalg.solve (without its ~5 s compile)
    if info > 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
    for i in range(nv):
        s = 0.0
        for c in range(r):
            s += Minv_E[i, c] * lam[c]
        a[i] += s
    # Exactly zero, against rounding (as the impact zeroes the rates): a held joint's stage
    # velocity then stays exactly 0, and the next stage's "not moving out" test cannot flip on
    # a -1e-19 from the solve's last bit (it did: the joint then went unheld for a stage).
    for c in range(r):
        a[cols[c]] = 0.0


@njit(cache=True)
def _acceleration_into(joint, body, extra, q, v, tau, on_stop, lower, upper, ws, a):
    """``a = ABA(q, v, tau)``, with the resting stop torques (:func:`_resting_into`) when
    ``on_stop`` (the step started with a joint on a stop)."""
    aba_into(joint, body, extra, q, v, tau, ws, a)
    if on_stop:
        _resting_into(joint, body, extra, q, v, tau, lower, upper, ws, a)


@njit(cache=True)
def acceleration(joint, body, extra, q, v, tau, on_stop, lower, upper):
    """(nv,) :func:`aba` with the resting stop torques when ``on_stop`` (see
    :func:`_resting_into`; ``lower``, ``upper`` (n_arm,) the arm's limits [rad])."""
    a = np.empty_like(v)
    _acceleration_into(joint, body, extra, q, v, tau, on_stop, lower, upper, workspace(joint.shape[0]), a)
    return a


def rk4_step(joint, body, extra, q0, v0, tau, h, on_stop, lower, upper):
    """One Runge-Kutta-Munthe-Kaas step of order 4 (``PinocchioPlant._rk4``'s scheme).

    Stages in the tangent space at ``q0``, ``q = q0 (+) xi``, with the tangent rate
    ``xi_dot = Jlog6(exp6(xi)) w[:6]`` on the free flyer and ``w`` on the arm::

        a1 = ABA(q0, v0),                 k1 = v0
        v2 = v0 + h/2 a1, xi2 = h/2 k1,   a2 = ABA(q0 (+) xi2, v2), k2 = J(xi2) v2
        v3 = v0 + h/2 a2, xi3 = h/2 k2,   a3 = ABA(q0 (+) xi3, v3), k3 = J(xi3) v3
        v4 = v0 + h a3,   xi4 = h k3,     a4 = ABA(q0 (+) xi4, v4), k4 = J(xi4) v4
        q = q0 (+) h/6 (k1 + 2 (k2 + k3) + k4),   v = v0 + h/6 (a1 + 2 (a2 + a3) + a4)

    Not bit-identical to the same scheme on Pinocchio's calls: besides ABA's arithmetic, ``J`` here is the accurate
    :func:`jlog6_exp6`, where Pinocchio's ``Jlog6`` carries up to ~1e-8 of rounding at stage
    points ``|xi| ~ h |v| ~ 1e-4 .. 1e-2``; one step differs by ~1e-12 relative in ``q`` (and
    ~1e-16 in ``v``) on mission-like states (tests/test_aba_kernel.py).

    Args:
        joint, body, extra: the :class:`Tree`. q0: (nq,), v0: (nv,) state. tau: (nv,) held
        generalized force. h: step [s]. on_stop: the step starts with a joint on a stop (every
        stage's acceleration then holds the joints resting there, :func:`_resting_into`).
        lower, upper: (n_arm,) the arm's joint limits [rad].

    Returns:
        (q, v): (nq,), (nv,) new arrays.

    A Python call of :func:`rk4_gyro_step` without wheels: a compiled caller would pass its
    ``False`` as a literal and :data:`NO_WHEELS` as a read-only constant, and Numba compiles a
    second copy of the whole RK4 for those argument types (the first compile's cost).
    """
    return rk4_gyro_step(joint, body, extra, q0, v0, tau, h, bool(on_stop), lower, upper, NO_WHEELS, False)


#: The wheels' momentum of a bus without wheels (never read: ``gyro`` False).
NO_WHEELS = np.zeros((2, 3))


@njit(cache=True)
def rk4_gyro_step(joint, body, extra, q0, v0, tau, h, on_stop, lower, upper, Hw, gyro):
    """:func:`rk4_step` on a gyrostat: the bus carries wheels of absolute momentum ``Hw[0] +
    t Hw[1]`` (bus axes, [N m s]; ``t`` into the step) whose gyroscopic torque ``-omega x H_w``
    acts on the bus at every stage (:func:`gyro_tau`); ``gyro`` False is :func:`rk4_step`."""
    q = np.empty_like(q0)
    v = np.empty_like(v0)
    rk4_into(joint, body, extra, q0, v0, tau, h, on_stop, lower, upper, workspace(joint.shape[0]),
              np.empty((10, v0.shape[0])), np.empty((6, 6)), np.empty_like(q0), q, v, Hw, gyro)
    return q, v


@njit(cache=True)
def gyro_tau(tau, v, Hw, c, gyro, out):
    """The generalized force of a stage: ``tau``, and on a gyrostat (``gyro``) the wheels'
    gyroscopic torque on the bus ``-omega x H_w`` added, with ``omega = v[3:6]`` the bus rate
    (bus frame) and ``H_w = Hw[0] + c Hw[1]`` the wheels' absolute momentum in bus axes at the
    stage's time ``c`` into the step (it is linear in time under held motor torques). Returns
    ``tau`` itself when not ``gyro`` (bit-identical to a plant without wheels)."""
    if not gyro:
        return tau
    for r in range(tau.shape[0]):
        out[r] = tau[r]
    hx, hy, hz = Hw[0, 0] + c * Hw[1, 0], Hw[0, 1] + c * Hw[1, 1], Hw[0, 2] + c * Hw[1, 2]
    wx, wy, wz = v[3], v[4], v[5]
    out[3] -= wy * hz - wz * hy
    out[4] -= wz * hx - wx * hz
    out[5] -= wx * hy - wy * hx
    return out


@njit(cache=True)
def _stage_into(joint, body, extra, q0, v0, tau, ch, k, a, on_stop, lower, upper, ws, J, xi, vs, qs, a_out, k_out,
                Hw, gyro, tau_s):
    """The RK4 stage at ``xi = ch k``, ``v = v0 + ch a``: its acceleration ``a_out`` and tangent
    rate ``k_out`` (``xi``, ``vs``, ``qs`` hold the stage's point; ``Hw``, ``gyro``: the
    wheels, :func:`gyro_tau`, ``tau_s`` its work array)."""
    for r in range(v0.shape[0]):
        xi[r] = ch * k[r]
        vs[r] = v0[r] + ch * a[r]
    integrate_into(joint, q0, xi, qs)
    _acceleration_into(joint, body, extra, qs, vs, gyro_tau(tau, vs, Hw, ch, gyro, tau_s), on_stop, lower, upper,
                       ws, a_out)
    jlog6_exp6_into(xi, J)
    _rate_into(J, vs, k_out)


@njit(cache=True)
def rk4_into(joint, body, extra, q0, v0, tau, h, on_stop, lower, upper, ws, S, J, qs, q, v, Hw, gyro):
    """:func:`rk4_step` into ``q``, ``v``, with the work arrays ``ws`` (:func:`workspace`),
    ``S`` (10, nv), ``J`` (6, 6) and ``qs`` (nq,); on a gyrostat (``gyro``) with the wheels'
    momentum ``Hw`` (2, 3) (:func:`gyro_tau`)."""
    a1, a2, a3, a4, k2, k3, k4, xi, vs, tau_s = S[0], S[1], S[2], S[3], S[4], S[5], S[6], S[7], S[8], S[9]
    _acceleration_into(joint, body, extra, q0, v0, gyro_tau(tau, v0, Hw, 0.0, gyro, tau_s), on_stop, lower, upper,
                       ws, a1)
    hh = 0.5 * h
    _stage_into(joint, body, extra, q0, v0, tau, hh, v0, a1, on_stop, lower, upper, ws, J, xi, vs, qs, a2, k2,
                Hw, gyro, tau_s)
    _stage_into(joint, body, extra, q0, v0, tau, hh, k2, a2, on_stop, lower, upper, ws, J, xi, vs, qs, a3, k3,
                Hw, gyro, tau_s)
    _stage_into(joint, body, extra, q0, v0, tau, h, k3, a3, on_stop, lower, upper, ws, J, xi, vs, qs, a4, k4,
                Hw, gyro, tau_s)
    w = h / 6.0
    for r in range(v0.shape[0]):  # k1 = v0; NumPy's order for w * (k1 + 2 (k2 + k3) + k4)
        xi[r] = w * (v0[r] + 2.0 * (k2[r] + k3[r]) + k4[r])
        v[r] = v0[r] + w * (a1[r] + 2.0 * (a2[r] + a3[r]) + a4[r])
    integrate_into(joint, q0, xi, q)


@njit(cache=True)
def joint_gap(theta, lower, upper):
    """Largest distance [rad] of a joint past its range, ``max(theta - upper, lower - theta)``
    over the joints (<= 0: every joint inside; a NaN angle gives NaN, as NumPy's ``max`` would)."""
    g = -math.inf
    for j in range(theta.shape[0]):
        d = theta[j] - upper[j]
        e = lower[j] - theta[j]
        if math.isnan(d) or math.isnan(e):
            return math.nan
        g = max(g, d, e)
    return g


@njit(cache=True)
def run_free(joint, body, extra, q, v, tau, h, n, lower, upper, Hw, gyro):
    """Up to ``n`` :func:`rk4_step` of ``h`` [s] under the held ``tau``, while no joint meets a stop.

    The arm angles are ``q[7:]`` with limits ``lower``, ``upper`` (n_arm,). A step after which
    :func:`joint_gap` is > 0 is discarded: the run returns the state before it, so that the caller
    redoes that step with its stop handling. A state that starts on or past a stop (gap >= 0)
    returns at once.

    A NaN state is not a stop (NaN > 0 is false, as in the Python plant): divergence is the
    caller's check. On a gyrostat (``gyro``) the wheels' momentum is ``Hw[0] + t Hw[1]`` (bus
    axes, ``t`` from the run's start; :func:`rk4_gyro_step`).

    Returns:
        (q, v, k_done): the state after ``k_done`` accepted steps (copies), ``0 <= k_done <= n``.
    """
    q = q.copy()
    v = v.copy()
    # on a stop (or NaN): the caller's business. The flag passed on is this runtime False, not a
    # literal: a literal would make Numba compile rk4_into a second time for its type.
    on_stop = not joint_gap(q[7:], lower, upper) < 0.0
    if on_stop:
        return q, v, 0
    ws, S, J, qs = workspace(joint.shape[0]), np.empty((10, v.shape[0])), np.empty((6, 6)), np.empty_like(q)
    q_next, v_next = np.empty_like(q), np.empty_like(v)
    Hk = Hw.copy()
    for k in range(n):
        rk4_into(joint, body, extra, q, v, tau, h, on_stop, lower, upper, ws, S, J, qs, q_next, v_next, Hk, gyro)
        if joint_gap(q_next[7:], lower, upper) > 0.0:
            return q, v, k
        q, q_next = q_next, q
        v, v_next = v_next, v
        for r in range(3):   # the wheels' momentum at the next step's start
            Hk[0, r] = Hw[0, r] + (k + 1) * h * Hw[1, r]
    return q, v, n
