"""Spatial algebra on preallocated rows for the compiled ABA (:mod:`breve.sim.plants._aba`):
quaternion and joint rotations, the inverse action on a motion, a body's spatial inertia.
Conventions: :mod:`breve.sim.plants._tree`."""

from __future__ import annotations

from numba import njit

from breve.sim.plants._tree import B_COM, B_ICOM, B_MASS, RX, RY, RZ


@njit(cache=True)
def quat_matrix(x, y, z, w, R):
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
def joint_rotation(kind, axis, c, s, R):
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
def act_inv_motion(R, p, m, out):
    """``out = liMi^-1 m``: a parent-frame motion in the child frame, ``[R^T (v - p x w); R^T w]``."""
    wx, wy, wz = m[3], m[4], m[5]
    ux = m[0] - (p[1] * wz - p[2] * wy)
    uy = m[1] - (p[2] * wx - p[0] * wz)
    uz = m[2] - (p[0] * wy - p[1] * wx)
    for r in range(3):
        out[r] = R[0, r] * ux + R[1, r] * uy + R[2, r] * uz
        out[3 + r] = R[0, r] * wx + R[1, r] * wy + R[2, r] * wz


@njit(cache=True)
def inertia_matrix(b, I6):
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
