"""The multibody plant's step compiled whole: ABA, the free flyer's Lie-group maps, RK4, a run.

Pinocchio's articulated-body algorithm, ``integrate`` and ``Jlog6(exp6(.))`` rewritten as Numba
kernels on a flattened kinematic tree, so that a plant step (four ABA evaluations, three stage
points and the final point on the group) is one compiled call instead of some twenty Python to
C++ calls (see :mod:`breve.sim.plants.multibody` for the scheme this reproduces).

Conventions (Pinocchio's, kept so that states pass between the two unchanged):

* ``q = [r_BN_N (3), quat_BN (x, y, z, w), theta (n_arm)]``: the free flyer's position in the world
  and its unit quaternion, then the revolute joint angles [rad].
* ``v = [v_B_B (3), omega_BN_B (3), theta_dot (n_arm)]``: the base twist in the *body* frame
  (linear first), then the joint rates.
* Spatial motions are ``[linear; angular]`` and forces ``[force; moment]``; a joint's placement
  ``liMi = (R, p)`` maps child-frame coordinates to the parent's, ``x_parent = R x_child + p``.
* ``integrate(q, dq)`` is right multiplication on the free flyer, ``M(q) exp6(dq[:6])``.

The tree (:func:`tree_of`) is three contiguous arrays, passed to every kernel as its first three
arguments (``aba(*tree, q, v, tau)``): a few arrays rather than one per field keeps Numba's
per-argument dispatch cost down (~0.1 us each).

Supported joints: one ``JointModelFreeFlyer`` at the root, then 1-dof revolute joints
(``RX``, ``RY``, ``RZ``, ``RevoluteUnaligned``); anything else is refused by :func:`tree_of`.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numba import njit

# joint kind codes (column J_KIND of Tree.joint)
FREE_FLYER, RX, RY, RZ, REVOLUTE = 0, 1, 2, 3, 4
_KIND_OF = {"JointModelFreeFlyer": FREE_FLYER, "JointModelRX": RX, "JointModelRY": RY,
            "JointModelRZ": RZ, "JointModelRevoluteUnaligned": REVOLUTE}

# columns of Tree.joint (int64, one row per body)
J_PARENT, J_KIND, J_IQ, J_IV = 0, 1, 2, 3
# columns of Tree.body (float64, one row per body)
B_AXIS = 0      # (3) revolute axis in the joint frame
B_ROT = 3       # (9) joint placement rotation, row-major, parent_from_joint
B_POS = 12      # (3) joint placement translation [m], in the parent frame
B_MASS = 15     # (1) body mass [kg]
B_COM = 16      # (3) centre of mass in the joint frame [m]
B_ICOM = 19     # (9) rotational inertia about the CoM, joint-frame axes, row-major [kg m^2]
B_WIDTH = 28
# Tree.extra (float64): gravity [linear; angular] (6) [m/s^2], then the armature (nv) [kg m^2]

_EPS = float(np.finfo(np.float64).eps)
_TS_PREC3 = math.pow(_EPS, 1.0 / 4.0)  # Pinocchio's TaylorSeriesExpansion::precision<3>()
_SERIES_BELOW = 0.5  # [rad] |omega| below which jlog6_exp6 uses its series (no cancellation)


class Tree(NamedTuple):
    """A kinematic tree flattened for the kernels (build with :func:`tree_of`).

    Bodies are numbered ``0 .. nb-1`` in Pinocchio's joint order without the universe
    (body ``i`` is Pinocchio's joint ``i + 1``); body 0 is the free-flying root.

    Attributes:
        joint: (nb, 4) int64: parent body (-1 for the root), kind code, idx_q, idx_v.
        body: (nb, 28) float64: axis, placement rotation and translation, mass, CoM lever,
            rotational inertia about the CoM (column offsets ``B_*`` of this module).
        extra: (6 + nv,) float64: ``model.gravity`` as ``[linear; angular]``, then the armature.
    """

    joint: np.ndarray
    body: np.ndarray
    extra: np.ndarray


def tree_of(model: pin.Model) -> Tree:
    """The :class:`Tree` of a Pinocchio model: free flyer at the root, revolute joints after.

    Raises:
        ValueError: a joint other than a root free flyer and 1-dof revolute joints
            (RX, RY, RZ, RevoluteUnaligned), with what to do about it.
    """
    nb = model.njoints - 1
    joint = np.empty((nb, 4), dtype=np.int64)
    body = np.zeros((nb, B_WIDTH))
    for i in range(nb):
        jm = model.joints[i + 1]
        name = jm.shortname()
        kind = _KIND_OF.get(name)
        if kind is None:
            raise ValueError(f"breve's compiled ABA handles a root free flyer and revolute joints "
                             f"(RX, RY, RZ, RevoluteUnaligned); joint {i + 1} "
                             f"({model.names[i + 1]!r}) is {name}: use the Pinocchio plant path")
        parent = model.parents[i + 1] - 1
        if (kind == FREE_FLYER) != (i == 0) or (i == 0 and parent != -1):
            raise ValueError("breve's compiled ABA needs the free flyer as joint 1, attached to the "
                             f"universe, and only there (joint {i + 1} is {name})")
        if kind != FREE_FLYER and parent >= i:
            raise ValueError("joints must be ordered parents first (Pinocchio's order)")
        joint[i] = (parent, kind, jm.idx_q, jm.idx_v)
        if kind == RX:
            body[i, B_AXIS:B_AXIS + 3] = (1.0, 0.0, 0.0)
        elif kind == RY:
            body[i, B_AXIS:B_AXIS + 3] = (0.0, 1.0, 0.0)
        elif kind == RZ:
            body[i, B_AXIS:B_AXIS + 3] = (0.0, 0.0, 1.0)
        elif kind == REVOLUTE:
            body[i, B_AXIS:B_AXIS + 3] = jm.extract().axis
        placement = model.jointPlacements[i + 1]
        body[i, B_ROT:B_ROT + 9] = placement.rotation.reshape(9)
        body[i, B_POS:B_POS + 3] = placement.translation
        inertia = model.inertias[i + 1]
        body[i, B_MASS] = inertia.mass
        body[i, B_COM:B_COM + 3] = inertia.lever
        body[i, B_ICOM:B_ICOM + 9] = np.asarray(inertia.inertia).reshape(9)
    extra = np.concatenate([np.asarray(model.gravity.vector, dtype=float),
                            np.asarray(model.armature, dtype=float)])
    return Tree(np.ascontiguousarray(joint), np.ascontiguousarray(body), np.ascontiguousarray(extra))


# -- spatial algebra on preallocated rows ---------------------------------------------------------


@njit(cache=True)
def _quat_matrix(x, y, z, w, R):
    """Eigen's ``Quaternion::toRotationMatrix`` (no normalisation, as Pinocchio's free flyer)."""
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    R[0, 0] = 1.0 - (tyy + tzz)
    R[0, 1] = txy - twz
    R[0, 2] = txz + twy
    R[1, 0] = txy + twz
    R[1, 1] = 1.0 - (txx + tzz)
    R[1, 2] = tyz - twx
    R[2, 0] = txz - twy
    R[2, 1] = tyz + twx
    R[2, 2] = 1.0 - (txx + tyy)


@njit(cache=True)
def _joint_rotation(kind, axis, c, s, R):
    """The revolute joint's rotation by the angle of cosine ``c``, sine ``s`` (Pinocchio's)."""
    if kind == RX:
        R[0, 0], R[0, 1], R[0, 2] = 1.0, 0.0, 0.0
        R[1, 0], R[1, 1], R[1, 2] = 0.0, c, -s
        R[2, 0], R[2, 1], R[2, 2] = 0.0, s, c
    elif kind == RY:
        R[0, 0], R[0, 1], R[0, 2] = c, 0.0, s
        R[1, 0], R[1, 1], R[1, 2] = 0.0, 1.0, 0.0
        R[2, 0], R[2, 1], R[2, 2] = -s, 0.0, c
    elif kind == RZ:
        R[0, 0], R[0, 1], R[0, 2] = c, -s, 0.0
        R[1, 0], R[1, 1], R[1, 2] = s, c, 0.0
        R[2, 0], R[2, 1], R[2, 2] = 0.0, 0.0, 1.0
    else:  # pinocchio::toRotationMatrix(axis, cos, sin)
        ax, ay, az = axis[0], axis[1], axis[2]
        sx, sy, sz = s * ax, s * ay, s * az
        cx, cy, cz = (1.0 - c) * ax, (1.0 - c) * ay, (1.0 - c) * az
        t = cx * ay
        R[0, 1], R[1, 0] = t - sz, t + sz
        t = cx * az
        R[0, 2], R[2, 0] = t + sy, t - sy
        t = cy * az
        R[1, 2], R[2, 1] = t - sx, t + sx
        R[0, 0], R[1, 1], R[2, 2] = cx * ax + c, cy * ay + c, cz * az + c


@njit(cache=True)
def _act_inv_motion(R, p, m, out):
    """``out = liMi^-1 m``: a parent-frame motion in the child frame, ``[R^T (v - p x w); R^T w]``."""
    wx, wy, wz = m[3], m[4], m[5]
    ux = m[0] - (p[1] * wz - p[2] * wy)
    uy = m[1] - (p[2] * wx - p[0] * wz)
    uz = m[2] - (p[0] * wy - p[1] * wx)
    for r in range(3):
        out[r] = R[0, r] * ux + R[1, r] * uy + R[2, r] * uz
        out[3 + r] = R[0, r] * wx + R[1, r] * wy + R[2, r] * wz


@njit(cache=True)
def _inertia_matrix(b, I6):
    """The (6, 6) spatial inertia ``[[m 1, -m c^], [m c^, I_c - m c^ c^]]`` of body row ``b``."""
    m = b[B_MASS]
    c = (b[B_COM], b[B_COM + 1], b[B_COM + 2])
    c2 = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
    for r in range(3):
        for k in range(3):
            I6[r, k] = m if r == k else 0.0
            # c^ c^ = c c^T - |c|^2 1
            I6[3 + r, 3 + k] = b[B_ICOM + 3 * r + k] - m * (c[r] * c[k] - (c2 if r == k else 0.0))
    # m c^ (lower left) and its transpose, -m c^ (upper right)
    I6[3, 0], I6[3, 1], I6[3, 2] = 0.0, -m * c[2], m * c[1]
    I6[4, 0], I6[4, 1], I6[4, 2] = m * c[2], 0.0, -m * c[0]
    I6[5, 0], I6[5, 1], I6[5, 2] = -m * c[1], m * c[0], 0.0
    for r in range(3):
        for k in range(3):
            I6[r, 3 + k] = I6[3 + k, r]


# -- ABA --------------------------------------------------------------------------------------------


@njit(cache=True)
def _workspace(nb):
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
    _aba_into(joint, body, extra, q, v, tau, _workspace(joint.shape[0]), a)
    return a


@njit(cache=True)
def _aba_into(joint, body, extra, q, v, tau, ws, a):
    """:func:`aba` into ``a`` (nv,), with the work arrays ``ws`` of :func:`_workspace`."""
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
            _quat_matrix(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6], Rj)
            pj0, pj1, pj2 = q[iq], q[iq + 1], q[iq + 2]
            for k in range(6):
                vJ[k] = v[iv + k]
        else:
            theta = q[iq]
            _joint_rotation(kind, b[B_AXIS:B_AXIS + 3], math.cos(theta), math.sin(theta), Rj)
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
            _act_inv_motion(R[i], P[i], V[parent], t6)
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
        _inertia_matrix(b, IA[i])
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
    _act_inv_motion(R[0], P[0], t6, g)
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
        _act_inv_motion(R[i], P[i], A[joint[i, J_PARENT]], t6)
        for k in range(6):
            A[i, k] += t6[k]
        qdd = (u[i] - (U[i, 0] * A[i, 0] + U[i, 1] * A[i, 1] + U[i, 2] * A[i, 2]
                       + U[i, 3] * A[i, 3] + U[i, 4] * A[i, 4] + U[i, 5] * A[i, 5])) / D[i]
        a[iv] = qdd
        for k in range(3):
            A[i, 3 + k] += body[i, B_AXIS + k] * qdd


# -- the free flyer's Lie-group maps ----------------------------------------------------------------


@njit(cache=True)
def _integrate_into(joint, q, dq, out):
    """``out = q (+) dq`` (see :func:`integrate`)."""
    for i in range(joint.shape[0]):
        iq, iv = joint[i, J_IQ], joint[i, J_IV]
        if joint[i, J_KIND] != FREE_FLYER:
            out[iq] = q[iq] + dq[iv]
            continue
        # pinocchio::quaternion::exp6 (explog-quaternion.hxx), operation for operation
        vx, vy, vz = dq[iv], dq[iv + 1], dq[iv + 2]
        wx, wy, wz = dq[iv + 3], dq[iv + 4], dq[iv + 5]
        n2 = wx * wx + wy * wy + wz * wz
        t2 = n2 + _EPS * _EPS
        t = math.sqrt(t2)
        st, ct = math.sin(t), math.cos(t)
        inv_t2 = 1.0 / t2
        if t < _TS_PREC3:
            alpha_wxv = 0.5 - t2 / 24.0
            alpha_w2 = 1.0 / 6.0 - t2 / 120.0
        else:
            alpha_wxv = (1.0 - ct) * inv_t2
            alpha_w2 = (t - st) * inv_t2 / t
        cx, cy, cz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx  # w x v
        ex, ey, ez = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx  # w x (w x v)
        px = vx + alpha_wxv * cx + alpha_w2 * ex
        py = vy + alpha_wxv * cy + alpha_w2 * ey
        pz = vz + alpha_wxv * cz + alpha_w2 * ez
        # exp3: the angle-axis quaternion, or its Taylor expansion for a tiny rotation
        te = math.sqrt(n2 + _EPS * _EPS)
        if n2 > _TS_PREC3:
            sh = math.sin(0.5 * te)
            ew = math.cos(0.5 * te)
            ex_, ey_, ez_ = sh * (wx / te), sh * (wy / te), sh * (wz / te)
        else:
            t2_2 = n2 / 4.0
            sv = 0.5 * (1.0 - t2_2 / 6.0 + t2_2 * t2_2 / 120.0)
            ex_, ey_, ez_ = sv * wx, sv * wy, sv * wz
            ew = 1.0 - t2_2 / 2.0 + t2_2 * t2_2 / 24.0
        x, y, z, w = q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]
        # position: quat * p + r (Eigen's _transformVector: p + w uv + qv x uv, uv = 2 qv x p)
        ux, uy, uz = y * pz - z * py, z * px - x * pz, x * py - y * px
        ux, uy, uz = ux + ux, uy + uy, uz + uz
        out[iq] = px + w * ux + (y * uz - z * uy) + q[iq]
        out[iq + 1] = py + w * uy + (z * ux - x * uz) + q[iq + 1]
        out[iq + 2] = pz + w * uz + (x * uy - y * ux) + q[iq + 2]
        # rotation: quat * exp3, kept in the hemisphere of quat, first-order renormalised
        rw = w * ew - x * ex_ - y * ey_ - z * ez_
        rx = w * ex_ + x * ew + y * ez_ - z * ey_
        ry = w * ey_ + y * ew + z * ex_ - x * ez_
        rz = w * ez_ + z * ew + x * ey_ - y * ex_
        if rx * x + ry * y + rz * z + rw * w < 0.0:
            rx, ry, rz, rw = -rx, -ry, -rz, -rw
        alpha = (3.0 - (rx * rx + ry * ry + rz * rz + rw * rw)) / 2.0
        out[iq + 3] = rx * alpha
        out[iq + 4] = ry * alpha
        out[iq + 5] = rz * alpha
        out[iq + 6] = rw * alpha


@njit(cache=True)
def integrate(joint, q, dq):
    """(nq,) ``q (+) dq``, Pinocchio's ``integrate``: ``M(q) exp6(dq[:6])`` on the free flyer
    (``pinocchio::quaternion::exp6``, its Taylor branches and its first-order quaternion
    renormalisation ``q *= (3 - |q|^2) / 2`` included), ``theta + dq`` on the revolute joints.

    Args:
        joint: ``Tree.joint``. q: (nq,) configuration. dq: (nv,) tangent displacement.
    """
    out = np.empty_like(q)
    _integrate_into(joint, q, dq, out)
    return out


def _series(coeffs):
    return np.array([float(c) for c in coeffs])


# Taylor coefficients (in t^2, lowest first) of the functions of t = |omega| in jlog6_exp6:
# alpha(t) = 1/t^2 - sin t / (2 t (1 - cos t)) = sum_n |B_2n| / (2n)! t^(2n-2)  (n >= 1),
# (1/t) d alpha/dt, and (t - sin t) / t^3 = sum_k (-1)^k / (2k+3)! t^(2k). At t < 0.5 the terms
# fall by (t / 2 pi)^2 < 6.4e-3 (by t^2/20 for the last), so 9 terms are exact to rounding.
_B2N = [Fraction(1, 6), Fraction(1, 30), Fraction(1, 42), Fraction(1, 30), Fraction(5, 66),
        Fraction(691, 2730), Fraction(7, 6), Fraction(3617, 510), Fraction(43867, 798),
        Fraction(174611, 330)]
_ALPHA = _series([b / math.factorial(2 * n) for n, b in enumerate(_B2N[:9], start=1)])
_DALPHA = _series([(2 * n - 2) * b / math.factorial(2 * n) for n, b in enumerate(_B2N, start=1)][1:])
_SINC3 = _series([Fraction((-1) ** k, math.factorial(2 * k + 3)) for k in range(9)])


@njit(cache=True)
def _horner(c, x):
    s = c[c.shape[0] - 1]
    for k in range(c.shape[0] - 2, -1, -1):
        s = s * x + c[k]
    return s


@njit(cache=True)
def _jlog6_exp6_into(xi, J):
    """``J = Jlog6(exp6(xi))`` (6, 6) in place (see :func:`jlog6_exp6`)."""
    vx, vy, vz, wx, wy, wz = xi[0], xi[1], xi[2], xi[3], xi[4], xi[5]
    t2 = wx * wx + wy * wy + wz * wz
    t = math.sqrt(t2)
    if t < _SERIES_BELOW:
        alpha = _horner(_ALPHA, t2)
        dalpha = _horner(_DALPHA, t2)
        a2 = _horner(_SINC3, t2)
        diag = 1.0 - t2 * alpha
        h = 0.5 * t
        s = math.sin(h) / h if t > 1e-4 else 1.0 - h * h / 6.0 + h * h * h * h / 120.0
        a1 = 0.5 * s * s
    else:
        st, ct = math.sin(t), math.cos(t)
        inv_2_2ct = 1.0 / (2.0 * (1.0 - ct))
        alpha = 1.0 / t2 - st / t * inv_2_2ct
        dalpha = -2.0 / (t2 * t2) + (1.0 + st / t) / t2 * inv_2_2ct
        a2 = (t - st) / (t2 * t)
        diag = 0.5 * t * st / (1.0 - ct)
        a1 = (1.0 - ct) / t2
    # p: the translation of exp6(xi) = v + a1 w x v + a2 w x (w x v)
    cx, cy, cz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx
    px = vx + a1 * cx + a2 * (wy * cz - wz * cy)
    py = vy + a1 * cy + a2 * (wz * cx - wx * cz)
    pz = vz + a1 * cz + a2 * (wx * cy - wy * cx)
    w = (wx, wy, wz)
    pv = (px, py, pz)
    # A = Jlog3 = alpha w w^T + diag 1 + (w/2)^
    for r in range(3):
        for k in range(3):
            J[r, k] = alpha * w[r] * w[k]
        J[r, r] += diag
    _add_half_skew(J, wx, wy, wz)
    # C = v3 w^T + beta w p^T + (w.p) beta 1 + (p/2)^, with beta = alpha; B = C A
    wTp = wx * px + wy * py + wz * pz
    c1 = dalpha * wTp
    c2 = t2 * dalpha + 2.0 * alpha
    # C is built in the (still zero) lower-left block, then B = C A goes to the upper right
    C = J[3:, :3]
    for r in range(3):
        v3 = c1 * w[r] - c2 * pv[r]
        for k in range(3):
            C[r, k] = v3 * w[k] + alpha * w[r] * pv[k]
        C[r, r] += wTp * alpha
    _add_half_skew(C, px, py, pz)
    for r in range(3):
        for k in range(3):
            J[r, 3 + k] = C[r, 0] * J[0, k] + C[r, 1] * J[1, k] + C[r, 2] * J[2, k]
    for r in range(3):
        for k in range(3):
            J[3 + r, 3 + k] = J[r, k]
            J[3 + r, k] = 0.0


@njit(cache=True)
def _add_half_skew(M, x, y, z):
    """``M[:3, :3] += (u / 2)^`` for ``u = (x, y, z)`` (the cross-product matrix, in place)."""
    M[0, 1] -= 0.5 * z
    M[0, 2] += 0.5 * y
    M[1, 0] += 0.5 * z
    M[1, 2] -= 0.5 * x
    M[2, 0] -= 0.5 * y
    M[2, 1] += 0.5 * x


@njit(cache=True)
def jlog6_exp6(xi):
    """(6, 6) ``Jlog6(exp6(xi))``: the inverse of the right Jacobian of SE(3)'s exponential,
    ``dexp^-1_xi``, for the twist ``xi = [v; omega]`` with ``|omega| < pi``.

    Pinocchio's formulas (``Jlog6_impl`` in ``pinocchio/spatial/log.hxx``) evaluated at the twist
    itself rather than at ``log6`` of the matrix, and through their Taylor series for
    ``|omega| < 0.5``: Pinocchio's closed forms cancel (``beta_dot_over_theta`` loses
    ``eps / t^4``) between its Taylor threshold ``eps^(1/4) = 1.2e-4`` and ~1e-2, where its own
    result carries ~``eps |p| / t^2`` of rounding that this one does not (the tests measure it).
    """
    J = np.empty((6, 6))
    _jlog6_exp6_into(xi, J)
    return J


# -- RK4 and a run ----------------------------------------------------------------------------------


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
    _aba_into(joint, body, extra, q, zero, zero, ws, bias)  # M^-1 (-g): zero without gravity
    for c in range(r):
        unit[cols[c]] = 1.0
        _aba_into(joint, body, extra, q, zero, unit, ws, col)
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
    lam = np.linalg.solve(G, rhs)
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
    _aba_into(joint, body, extra, q, v, tau, ws, a)
    if on_stop:
        _resting_into(joint, body, extra, q, v, tau, lower, upper, ws, a)


@njit(cache=True)
def acceleration(joint, body, extra, q, v, tau, on_stop, lower, upper):
    """(nv,) :func:`aba` with the resting stop torques when ``on_stop`` (see
    :func:`_resting_into`; ``lower``, ``upper`` (n_arm,) the arm's limits [rad])."""
    a = np.empty_like(v)
    _acceleration_into(joint, body, extra, q, v, tau, on_stop, lower, upper, _workspace(joint.shape[0]), a)
    return a


@njit(cache=True)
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
    """
    return rk4_gyro_step(joint, body, extra, q0, v0, tau, h, on_stop, lower, upper, _NO_WHEELS, False)


_NO_WHEELS = np.zeros((2, 3))


@njit(cache=True)
def rk4_gyro_step(joint, body, extra, q0, v0, tau, h, on_stop, lower, upper, Hw, gyro):
    """:func:`rk4_step` on a gyrostat: the bus carries wheels of absolute momentum ``Hw[0] +
    t Hw[1]`` (bus axes, [N m s]; ``t`` into the step) whose gyroscopic torque ``-omega x H_w``
    acts on the bus at every stage (:func:`_gyro_tau`); ``gyro`` False is :func:`rk4_step`."""
    q = np.empty_like(q0)
    v = np.empty_like(v0)
    _rk4_into(joint, body, extra, q0, v0, tau, h, on_stop, lower, upper, _workspace(joint.shape[0]),
              np.empty((10, v0.shape[0])), np.empty((6, 6)), np.empty_like(q0), q, v, Hw, gyro)
    return q, v


@njit(cache=True)
def _gyro_tau(tau, v, Hw, c, gyro, out):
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
    wheels, :func:`_gyro_tau`, ``tau_s`` its work array)."""
    for r in range(v0.shape[0]):
        xi[r] = ch * k[r]
        vs[r] = v0[r] + ch * a[r]
    _integrate_into(joint, q0, xi, qs)
    _acceleration_into(joint, body, extra, qs, vs, _gyro_tau(tau, vs, Hw, ch, gyro, tau_s), on_stop, lower, upper,
                       ws, a_out)
    _jlog6_exp6_into(xi, J)
    _rate_into(J, vs, k_out)


@njit(cache=True)
def _rk4_into(joint, body, extra, q0, v0, tau, h, on_stop, lower, upper, ws, S, J, qs, q, v, Hw, gyro):
    """:func:`rk4_step` into ``q``, ``v``, with the work arrays ``ws`` (:func:`_workspace`),
    ``S`` (10, nv), ``J`` (6, 6) and ``qs`` (nq,); on a gyrostat (``gyro``) with the wheels'
    momentum ``Hw`` (2, 3) (:func:`_gyro_tau`)."""
    a1, a2, a3, a4, k2, k3, k4, xi, vs, tau_s = S[0], S[1], S[2], S[3], S[4], S[5], S[6], S[7], S[8], S[9]
    _acceleration_into(joint, body, extra, q0, v0, _gyro_tau(tau, v0, Hw, 0.0, gyro, tau_s), on_stop, lower, upper,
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
    _integrate_into(joint, q0, xi, q)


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
    if not joint_gap(q[7:], lower, upper) < 0.0:  # on a stop (or NaN): the caller's business
        return q, v, 0
    ws, S, J, qs = _workspace(joint.shape[0]), np.empty((10, v.shape[0])), np.empty((6, 6)), np.empty_like(q)
    q_next, v_next = np.empty_like(q), np.empty_like(v)
    Hk = Hw.copy()
    for k in range(n):
        _rk4_into(joint, body, extra, q, v, tau, h, False, lower, upper, ws, S, J, qs, q_next, v_next, Hk, gyro)
        if joint_gap(q_next[7:], lower, upper) > 0.0:
            return q, v, k
        q, q_next = q_next, q
        v, v_next = v_next, v
        for r in range(3):   # the wheels' momentum at the next step's start
            Hk[0, r] = Hw[0, r] + (k + 1) * h * Hw[1, r]
    return q, v, n
