"""The guidance arithmetic of one control step, compiled (Numba, cached on disk).

The only copy of the helix evaluation (eqs. (1)-(2) of :mod:`breve.guidance.helix`), the SO(3)
interpolation of the frame fields (:mod:`breve.guidance.frames`), the speed profile lookup and
the progress law and reference of :mod:`breve.guidance.mission` (see their docstrings for the
mathematics). The Python classes keep the tables and the state and call these functions; the
compiled mission step calls them directly. ``func.py_func`` runs the same source in the
interpreter (the fallback a test compares against).

Tables are the classes' own arrays: ``s_tab`` (N,) arc lengths [m], ``u_tab``/``du_tab`` (N,) the
helix parameter and du/ds, ``v_tab`` (N,) the speed profile [m/s], ``R_tab`` (N, 3, 3) a field's
rotations, ``w_tab`` (N-1, 3) its per-segment rotation vectors, ``ds_tab`` (N-1,) segment lengths.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from breve._put import put

#: Pinocchio's exp3 switches to its Taylor expansion below this angle (its
#: ``TaylorSeriesExpansion<double>::precision<3>()``, eps^(1/4)).
_EPS = float(np.finfo(np.float64).eps)
_TAYLOR = _EPS ** 0.25


@njit(cache=True)
def exp3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` (3,) [rad]: Rodrigues' formula, with
    Pinocchio's Taylor branch for small angles (the formula ``pin.exp3`` evaluates)."""
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2] + _EPS * _EPS
    t = math.sqrt(t2)
    ct = math.cos(t)
    if t > _TAYLOR:
        a2 = (1.0 - ct) / t2
        a1 = math.sin(t) / t
    else:
        a2 = 0.5 - t2 / 24.0
        a1 = 1.0 - t2 / 6.0
        ct = 1.0 - t2 / 2.0
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = a2 * w[i] * w[j]
        R[i, i] += ct
    R[0, 1] -= a1 * w[2]
    R[1, 0] += a1 * w[2]
    R[0, 2] += a1 * w[1]
    R[2, 0] -= a1 * w[1]
    R[1, 2] -= a1 * w[0]
    R[2, 1] += a1 * w[0]
    return R


@njit(cache=True)
def segment(s_tab: np.ndarray, s: float) -> int:
    """Index i of the table segment [s_i, s_(i+1)] holding ``s``, clamped to [0, N - 2]."""
    lo, hi = 0, s_tab.shape[0]
    while lo < hi:  # np.searchsorted(s_tab, s, side="right")
        mid = (lo + hi) // 2
        if s < s_tab[mid]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    return 0 if i < 0 else min(i, s_tab.shape[0] - 2)


@njit(cache=True)
def helix_local(u: float, revolutions: float) -> np.ndarray:
    """(3, 3) the columns ``p``, ``p_u``, ``p_uu`` of eq. (1) of the helix at parameter ``u``, in
    the untilted frame at unit radius (``theta = pi u``, ``phi = 2 pi N u``): the only copy of the
    helix's derivatives."""
    th, ph = math.pi * u, 2.0 * math.pi * revolutions * u
    a, b = math.pi, 2.0 * math.pi * revolutions
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    ab2 = a * a + b * b
    local = np.empty((3, 3))
    local[0, 0], local[0, 1], local[0, 2] = st * cp, a * ct * cp - b * st * sp, -ab2 * st * cp - 2 * a * b * ct * sp
    local[1, 0], local[1, 1], local[1, 2] = st * sp, a * ct * sp + b * st * cp, -ab2 * st * sp + 2 * a * b * ct * cp
    local[2, 0], local[2, 1], local[2, 2] = ct, -a * st, -a * a * ct
    return local


@njit(cache=True)
def helix_curvature(u_tab: np.ndarray, revolutions: float, radius: float) -> np.ndarray:
    """(N,) the curvature ``|p_ss|`` [1/m] of the helix at each parameter of ``u_tab`` (the tilt
    does not change it): the normal part of ``p_uu`` over ``|p_u|^2``, from :func:`helix_local`."""
    out = np.empty(u_tab.shape[0])
    for i in range(u_tab.shape[0]):
        local = helix_local(u_tab[i], revolutions)
        pu0, pu1, pu2 = local[0, 1], local[1, 1], local[2, 1]
        pa0, pa1, pa2 = local[0, 2], local[1, 2], local[2, 2]
        speed2 = pu0 * pu0 + pu1 * pu1 + pu2 * pu2
        speed = math.sqrt(speed2)
        t0, t1, t2 = pu0 / speed, pu1 / speed, pu2 / speed
        along = t0 * pa0 + t1 * pa1 + t2 * pa2
        n0, n1, n2 = pa0 - along * t0, pa1 - along * t1, pa2 - along * t2
        out[i] = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2) / speed2 / radius   # the radius scales p_u, p_uu
    return out


@njit(cache=True)
def helix_point(s: float, s_tab: np.ndarray, u_tab: np.ndarray, du_tab: np.ndarray, R_scaled: np.ndarray,
                revolutions: float, length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p_W, t_W, p_ss_W) at arc length ``s`` (clamped to the path), eqs. (1)-(2) of the helix:
    u by cubic Hermite on the table with its exact node slopes, then the analytic derivatives.

    Args:
        R_scaled: (3, 3) ``radius * R_tilt``; revolutions: N.
    """
    s = min(max(s, 0.0), length)
    i = segment(s_tab, s)
    s0, s1 = s_tab[i], s_tab[i + 1]
    h = s1 - s0
    x = (s - s0) / h
    x2, x3 = x * x, x * x * x
    u = ((2 * x3 - 3 * x2 + 1) * u_tab[i] + (x3 - 2 * x2 + x) * h * du_tab[i]
         + (-2 * x3 + 3 * x2) * u_tab[i + 1] + (x3 - x2) * h * du_tab[i + 1])
    # Columns p, p_u, p_uu in the untilted frame; one product maps all three.
    local = helix_local(u, revolutions)
    # Products through BLAS (np.dot), as NumPy's ``@`` computes them: the same bits.
    W = np.dot(R_scaled, local)
    p = W[:, 0].copy()
    p_u = W[:, 1].copy()
    p_uu = W[:, 2].copy()
    speed = math.sqrt(np.dot(p_u, p_u))
    t = p_u / speed
    p_ss = (p_uu - np.dot(t, p_uu) * t) / (speed * speed)
    return p, t, p_ss


@njit(cache=True)
def field_at(s: float, i: int, s_tab: np.ndarray, R_tab: np.ndarray, w_tab: np.ndarray,
             ds_tab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_W_frame (3, 3), rate per unit arc length in the frame (3,) [rad/m]) of a frame field
    at ``s`` in segment ``i``: the geodesic ``R_i exp(alpha w_i)``."""
    alpha = min(max((s - s_tab[i]) / ds_tab[i], 0.0), 1.0)
    return np.dot(R_tab[i], exp3(alpha * w_tab[i])), w_tab[i] / ds_tab[i]


@njit(cache=True)
def speed(s: float, s_tab: np.ndarray, v_tab: np.ndarray) -> tuple[float, float]:
    """(v(s) [m/s], dv/ds [1/s]) of the speed profile (linear between table nodes)."""
    i = segment(s_tab, s)
    s0, s1, v0, v1 = s_tab[i], s_tab[i + 1], v_tab[i], v_tab[i + 1]
    slope = (v1 - v0) / (s1 - s0)
    return v0 + slope * (min(max(s, s0), s1) - s0), slope


@njit(cache=True)
def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def camera_reference(r_cam: float, p: np.ndarray, R_ed: np.ndarray, omega_ed_W: np.ndarray):
    """The camera's reference position ``p_ed`` (3,) [m] and twist relative to the CoM ``nu_e+``
    (6,) [m/s; rad/s] of the camera frame ``R_ed`` (3, 3) turning at ``omega_ed_W`` (3,) [rad/s],
    ``r_cam`` [m] out from the CoM reference ``p`` along the frame's axis: ``p_ed = p + r z``,
    ``nu_e+ = [r omega x z; omega]``. The one copy (the inward aim here, the scan aim's swung frame
    in :mod:`breve.guidance.mission`)."""
    z_ed = R_ed[:, 2].copy()
    p_ed = p + r_cam * z_ed
    nu = np.empty(6)
    put(nu[:3], r_cam * cross3(omega_ed_W, z_ed))
    put(nu[3:], omega_ed_W)
    return p_ed, nu


@njit(cache=True)
def _reference_at_point(s, s_dot, s_ddot, r_cam, p, t, p_ss, s_tab, bus_R, bus_w, ds_tab):
    """The reference at arc length ``s`` whose helix point ``(p, t, p_ss)`` is known. The camera
    frame is the bus frame (the inward aim, :mod:`breve.guidance.mission`): one field evaluation."""
    i = segment(s_tab, s)  # the field shares the helix's arc-length table
    R_bd, w_b = field_at(s, i, s_tab, bus_R, bus_w, ds_tab)
    R_ed = R_bd.copy()
    omega_ed_W = np.dot(R_ed, w_b * s_dot)
    p_ed, nu = camera_reference(r_cam, p, R_ed, omega_ed_W)
    return (i, p, s_dot * t, s_ddot * t + s_dot * s_dot * p_ss, R_bd, w_b * s_dot, R_ed, omega_ed_W, p_ed, nu)


@njit(cache=True)
def reference(s: float, s_dot: float, s_ddot: float, r_cam: float, s_tab, u_tab, du_tab, R_scaled,
              revolutions: float, length: float, bus_R, bus_w, ds_tab):
    """The reference at arc length ``s`` moving at ``s_dot``, ``s_ddot`` (see
    :meth:`breve.guidance.mission.MissionGuidance.reference_at`).

    Returns:
        ``(i, p_cd, v_cd, a_cd, R_bd, omega_bd_D, R_ed, omega_ed_W, p_ed, nu)``: the table
        segment and the (3,) / (3, 3) / (6,) terms of :class:`~breve.guidance.mission.Reference`.
    """
    p, t, p_ss = helix_point(s, s_tab, u_tab, du_tab, R_scaled, revolutions, length)
    return _reference_at_point(s, s_dot, s_ddot, r_cam, p, t, p_ss, s_tab, bus_R, bus_w, ds_tab)


@njit(cache=True)
def smoothstep(x: float) -> tuple[float, float]:
    """(3 x^2 - 2 x^3, its derivative) with x clamped to [0, 1]."""
    if x <= 0.0:
        return 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)


@njit(cache=True)
def _progress_at_point(t, p_c_W, s_d, p, tW, ramp_time, lookahead, length, s_tab, v_tab):
    """(s_dot, s_ddot) of the progress law at ``s_d``, whose helix point and tangent are known."""
    ramp, dramp = smoothstep(t / ramp_time) if ramp_time > 0 else (1.0, 0.0)
    lag = np.dot(p - p_c_W, tW)
    factor = min(max(1.0 - max(lag, 0.0) / lookahead, 0.0), 1.0)
    v, dv_ds = speed(s_d, s_tab, v_tab)
    if s_d >= length:
        return 0.0, 0.0
    gain = ramp * factor
    s_ddot = dv_ds * v * gain * gain + (v * dramp / ramp_time * factor if ramp_time > 0 else 0.0)
    return v * gain, s_ddot


@njit(cache=True)
def update(t: float, p_c_W: np.ndarray, s_d: float, ramp_time: float, lookahead: float, r_cam: float,
           s_tab, u_tab, du_tab, R_scaled, revolutions: float, length: float, v_tab, bus_R, bus_w, ds_tab):
    """One step of the guidance: the progress law at ``s_d`` and the reference there, from one
    helix evaluation. Returns ``(s_dot, s_ddot, reference)`` (``reference`` as :func:`reference`)."""
    p, tW, p_ss = helix_point(s_d, s_tab, u_tab, du_tab, R_scaled, revolutions, length)
    s_dot, s_ddot = _progress_at_point(t, p_c_W, s_d, p, tW, ramp_time, lookahead, length, s_tab, v_tab)
    ref = _reference_at_point(s_d, s_dot, s_ddot, r_cam, p, tW, p_ss, s_tab, bus_R, bus_w, ds_tab)
    return s_dot, s_ddot, ref
