"""Pinocchio's articulated-body algorithm as a Numba kernel on the flattened tree
(:mod:`breve.sim.plants._tree`; conventions there): ``a = ABA(q, v, tau)``, checked against
``pin.aba`` in tests/test_aba_kernel.py. The multibody plant's step around it:
:mod:`breve.sim.plants._rk4`; the free flyer's Lie-group maps: :mod:`breve.sim.plants._liegroup`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from breve.sim.plants._spatial import act_inv_motion, inertia_matrix, joint_rotation, quat_matrix
from breve.sim.plants._tree import B_AXIS, B_POS, B_ROT, FREE_FLYER, J_IQ, J_IV, J_KIND, J_PARENT


@njit(cache=True)
def workspace(nb):
    """ABA's work arrays for ``nb`` bodies, allocated once per compiled call (an allocation costs
    ~60 ns, as much as a body's forward pass)."""
    return (np.empty((nb, 3, 3)), np.empty((nb, 3)), np.empty((6, nb, 6)), np.empty((nb, 6, 6)),
            np.empty((2, nb)), np.empty((3, 3)), np.empty((4, 6)), np.empty((6, 6)))


@njit(cache=True)
def aba(joint, body, extra, q, v, tau):
    """(nv,) ``a = ABA(q, v, tau)`` [m/s^2, rad/s^2], Featherstone's articulated-body algorithm.

    Pinocchio's local-frame formulation (``pinocchio/algorithm/aba.hxx``), three passes:

    1. out: ``v_i = vJ_i + X_i^-1 v_parent``, ``c_i = v_i x vJ_i``, ``IA_i = I_i``,
       ``pA_i = v_i x* (I_i v_i)``;
    2. in (leaves first, 1-dof joints ``S = [0; e]``): ``U = IA S``, ``D = S^T U + armature``,
       ``u = tau - S^T pA``; the parent gets ``X* (IA - U U^T / D) X*^T`` and
       ``X* (pA + IA^a c + U u / D)``;
    3. out: ``a_i = X_i^-1 a_parent + c_i``, ``qdd_i = (u - U^T a_i) / D``, ``a_i += S qdd_i``,
       from ``a_universe = -gravity``; the free-flyer root (``S = 1_6``) solves
       ``(IA + diag(armature)) qdd = tau_B - pA - IA a_0`` by Cholesky.

    Args:
        joint, body, extra: the :class:`Tree`.
        q: (nq,) configuration. v: (nv,) velocity. tau: (nv,) generalized force [N, N m].

    As ``pin.aba``: ``model.gravity`` and ``model.armature`` are honoured, ``model.damping`` and
    ``model.friction`` are not; the quaternion is used as given (not normalised).
    """
    a = np.empty(v.shape[0])
    aba_into(joint, body, extra, q, v, tau, workspace(joint.shape[0]), a)
    return a


@njit(cache=True)
def aba_into(joint, body, extra, q, v, tau, ws, a):
    """:func:`aba` into ``a`` (nv,), with the work arrays ``ws`` of :func:`workspace`."""
    nb = joint.shape[0]
    R, P, rows, IA, DU, Rj, small, T = ws
    # R, P: parent_from_child rotation and translation (liMi); V: body twist, body frame;
    # Cb: velocity-product acceleration c_i (then the body's acceleration); IA, PA: articulated
    # inertia and bias force; U = IA S; D, u: S^T IA S (+ armature), tau - S^T pA
    V, Cb, PA, U = rows[0], rows[1], rows[2], rows[3]
    D, u = DU[0], DU[1]
    vJ, t6, g, rhs = small[0], small[1], small[2], small[3]

    # pass 1: kinematics and rigid-body bias forces
    for i in range(nb):
        kind, iq, iv = joint[i, J_KIND], joint[i, J_IQ], joint[i, J_IV]
        b = body[i]
        if kind == FREE_FLYER:
            quat_matrix(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6], Rj)
            pj0, pj1, pj2 = q[iq], q[iq + 1], q[iq + 2]
            for k in range(6):
                vJ[k] = v[iv + k]
        else:
            theta = q[iq]
            joint_rotation(kind, b[B_AXIS:B_AXIS + 3], math.cos(theta), math.sin(theta), Rj)
            pj0, pj1, pj2 = 0.0, 0.0, 0.0
            for k in range(3):
                vJ[k] = 0.0
                vJ[3 + k] = b[B_AXIS + k] * v[iv]
        for r in range(3):  # liMi = jointPlacement * M_joint
            P[i, r] = b[B_POS + r] + b[B_ROT + 3 * r] * pj0 + b[B_ROT + 3 * r + 1] * pj1 + b[B_ROT + 3 * r + 2] * pj2
            for k in range(3):
                R[i, r, k] = (b[B_ROT + 3 * r] * Rj[0, k] + b[B_ROT + 3 * r + 1] * Rj[1, k]
                              + b[B_ROT + 3 * r + 2] * Rj[2, k])
        parent = joint[i, J_PARENT]
        if parent >= 0:
            act_inv_motion(R[i], P[i], V[parent], t6)
            for k in range(6):
                V[i, k] = vJ[k] + t6[k]
        else:
            for k in range(6):
                V[i, k] = vJ[k]
        vi = V[i]
        # c = v x vJ (motion cross: [w x vJ_lin + v_lin x wJ; w x wJ])
        Cb[i, 0] = vi[4] * vJ[2] - vi[5] * vJ[1] + vi[1] * vJ[5] - vi[2] * vJ[4]
        Cb[i, 1] = vi[5] * vJ[0] - vi[3] * vJ[2] + vi[2] * vJ[3] - vi[0] * vJ[5]
        Cb[i, 2] = vi[3] * vJ[1] - vi[4] * vJ[0] + vi[0] * vJ[4] - vi[1] * vJ[3]
        Cb[i, 3] = vi[4] * vJ[5] - vi[5] * vJ[4]
        Cb[i, 4] = vi[5] * vJ[3] - vi[3] * vJ[5]
        Cb[i, 5] = vi[3] * vJ[4] - vi[4] * vJ[3]
        inertia_matrix(b, IA[i])
        for r in range(6):  # h = I v
            s = 0.0
            for k in range(6):
                s += IA[i, r, k] * vi[k]
            t6[r] = s
        # pA = v x* h = [w x f; w x n + v_lin x f]
        PA[i, 0] = vi[4] * t6[2] - vi[5] * t6[1]
        PA[i, 1] = vi[5] * t6[0] - vi[3] * t6[2]
        PA[i, 2] = vi[3] * t6[1] - vi[4] * t6[0]
        PA[i, 3] = vi[4] * t6[5] - vi[5] * t6[4] + vi[1] * t6[2] - vi[2] * t6[1]
        PA[i, 4] = vi[5] * t6[3] - vi[3] * t6[5] + vi[2] * t6[0] - vi[0] * t6[2]
        PA[i, 5] = vi[3] * t6[4] - vi[4] * t6[3] + vi[0] * t6[1] - vi[1] * t6[0]

    # pass 2: articulated inertias, leaves first (every non-root body is a 1-dof revolute)
    for i in range(nb - 1, 0, -1):
        iv = joint[i, J_IV]
        e0, e1, e2 = body[i, B_AXIS], body[i, B_AXIS + 1], body[i, B_AXIS + 2]
        Ii = IA[i]
        for r in range(6):
            U[i, r] = Ii[r, 3] * e0 + Ii[r, 4] * e1 + Ii[r, 5] * e2
        D[i] = e0 * U[i, 3] + e1 * U[i, 4] + e2 * U[i, 5] + extra[6 + iv]
        u[i] = tau[iv] - (e0 * PA[i, 3] + e1 * PA[i, 4] + e2 * PA[i, 5])
        parent = joint[i, J_PARENT]
        Dinv = 1.0 / D[i]
        ud = u[i] * Dinv
        for r in range(6):  # IA^a = IA - U U^T / D
            Ur = U[i, r] * Dinv
            for k in range(6):
                Ii[r, k] -= Ur * U[i, k]
        for r in range(6):  # pA^a = pA + IA^a c + U u / D
            s = PA[i, r] + U[i, r] * ud
            for k in range(6):
                s += Ii[r, k] * Cb[i, k]
            t6[r] = s
        # to the parent: forces by X* = [[R, 0], [p^ R, R]]; inertias by X* IA X*^T
        Ri, p = R[i], P[i]
        f0 = Ri[0, 0] * t6[0] + Ri[0, 1] * t6[1] + Ri[0, 2] * t6[2]
        f1 = Ri[1, 0] * t6[0] + Ri[1, 1] * t6[1] + Ri[1, 2] * t6[2]
        f2 = Ri[2, 0] * t6[0] + Ri[2, 1] * t6[1] + Ri[2, 2] * t6[2]
        PA[parent, 0] += f0
        PA[parent, 1] += f1
        PA[parent, 2] += f2
        for r in range(3):
            PA[parent, 3 + r] += Ri[r, 0] * t6[3] + Ri[r, 1] * t6[4] + Ri[r, 2] * t6[5]
        PA[parent, 3] += p[1] * f2 - p[2] * f1
        PA[parent, 4] += p[2] * f0 - p[0] * f2
        PA[parent, 5] += p[0] * f1 - p[1] * f0
        # T = X* IA (6 x 6): rows 0-2 = R IA[0:3], rows 3-5 = R IA[3:6] + p^ (R IA[0:3])
        for r in range(3):
            for k in range(6):
                T[r, k] = Ri[r, 0] * Ii[0, k] + Ri[r, 1] * Ii[1, k] + Ri[r, 2] * Ii[2, k]
                T[3 + r, k] = Ri[r, 0] * Ii[3, k] + Ri[r, 1] * Ii[4, k] + Ri[r, 2] * Ii[5, k]
        for k in range(6):
            T[3, k] += p[1] * T[2, k] - p[2] * T[1, k]
            T[4, k] += p[2] * T[0, k] - p[0] * T[2, k]
            T[5, k] += p[0] * T[1, k] - p[1] * T[0, k]
        # IA_parent += T X*^T, by columns: X*^T = [[R^T, R^T p^T], [0, R^T]]
        Ip = IA[parent]
        for r in range(6):
            for k in range(3):
                Ip[r, k] += T[r, 0] * Ri[k, 0] + T[r, 1] * Ri[k, 1] + T[r, 2] * Ri[k, 2]
            # columns 3-5: T[:, 0:3] R^T p^T + T[:, 3:6] R^T; (R^T p^T)[j, k] = (p^ R)[k, j]
            g0 = T[r, 0] * Ri[0, 0] + T[r, 1] * Ri[0, 1] + T[r, 2] * Ri[0, 2]  # (T R^T)[r, 0..2]
            g1 = T[r, 0] * Ri[1, 0] + T[r, 1] * Ri[1, 1] + T[r, 2] * Ri[1, 2]
            g2 = T[r, 0] * Ri[2, 0] + T[r, 1] * Ri[2, 1] + T[r, 2] * Ri[2, 2]
            # (T R^T p^T)[r, k] = sum_j g_j (p^)[k, j]
            Ip[r, 3] += p[1] * g2 - p[2] * g1
            Ip[r, 4] += p[2] * g0 - p[0] * g2
            Ip[r, 5] += p[0] * g1 - p[1] * g0
            for k in range(3):
                Ip[r, 3 + k] += T[r, 3] * Ri[k, 0] + T[r, 4] * Ri[k, 1] + T[r, 5] * Ri[k, 2]

    # pass 3: accelerations from the root out, a_universe = -gravity
    A = Cb  # a_i overwrites c_i, used once
    iv0 = joint[0, J_IV]
    for k in range(6):
        t6[k] = -extra[k]
    act_inv_motion(R[0], P[0], t6, g)
    # root: (IA + diag(arm)) qdd = tau_B - pA - IA (g + c), by Cholesky of the 6 x 6
    L = T
    for r in range(6):
        s = tau[iv0 + r] - PA[0, r]
        for k in range(6):
            s -= IA[0, r, k] * (g[k] + Cb[0, k])
        rhs[r] = s
        for k in range(6):
            L[r, k] = IA[0, r, k]
        L[r, r] += extra[6 + iv0 + r]
    for k in range(6):
        s = L[k, k]
        for j in range(k):
            s -= L[k, j] * L[k, j]
        L[k, k] = math.sqrt(s)
        for r in range(k + 1, 6):
            s = L[r, k]
            for j in range(k):
                s -= L[r, j] * L[k, j]
            L[r, k] = s / L[k, k]
    for r in range(6):
        s = rhs[r]
        for j in range(r):
            s -= L[r, j] * rhs[j]
        rhs[r] = s / L[r, r]
    for r in range(5, -1, -1):
        s = rhs[r]
        for j in range(r + 1, 6):
            s -= L[j, r] * rhs[j]
        rhs[r] = s / L[r, r]
    for k in range(6):
        a[iv0 + k] = rhs[k]
        A[0, k] = g[k] + Cb[0, k] + rhs[k]
    for i in range(1, nb):
        iv = joint[i, J_IV]
        act_inv_motion(R[i], P[i], A[joint[i, J_PARENT]], t6)
        for k in range(6):
            A[i, k] += t6[k]
        qdd = (u[i] - (U[i, 0] * A[i, 0] + U[i, 1] * A[i, 1] + U[i, 2] * A[i, 2]
                       + U[i, 3] * A[i, 3] + U[i, 4] * A[i, 4] + U[i, 5] * A[i, 5])) / D[i]
        a[iv] = qdd
        for k in range(3):
            A[i, 3 + k] += body[i, B_AXIS + k] * qdd
