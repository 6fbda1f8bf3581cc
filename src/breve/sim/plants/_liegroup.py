"""The free flyer's Lie-group maps as Numba kernels: ``integrate(q, dq)`` (right multiplication by
``exp6``, Pinocchio's, bit for bit) and ``Jlog6(exp6(xi))`` (its series below 0.5 rad), checked
against Pinocchio in tests/test_aba_kernel.py. Conventions: :mod:`breve.sim.plants._tree`."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from numba import njit

from breve.sim.plants._tree import FREE_FLYER, J_IQ, J_IV, J_KIND

_EPS = float(np.finfo(np.float64).eps)
_TS_PREC3 = math.pow(_EPS, 1.0 / 4.0)  # Pinocchio's TaylorSeriesExpansion::precision<3>()
_SERIES_BELOW = 0.5  # [rad] |omega| below which jlog6_exp6 uses its series (no cancellation)


@njit(cache=True)
def integrate_into(joint, q, dq, out):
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
    integrate_into(joint, q, dq, out)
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
def jlog6_exp6_into(xi, J):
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
    jlog6_exp6_into(xi, J)
    return J
