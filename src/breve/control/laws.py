"""Building blocks of the control laws: conditioning ramp, attitude errors, CoM force."""

from __future__ import annotations

import math

import numpy as np


def conditioning_ramp(s_min: float, low: float, high: float, floor: float) -> float:
    """Gain scale gamma(s_min): ``floor`` at and below ``low``, 1 at and above ``high``, linear between."""
    if s_min <= low:
        return floor
    if s_min >= high:
        return 1.0
    return floor + (1.0 - floor) * (s_min - low) / (high - low)


def skew(w: np.ndarray) -> np.ndarray:
    """(3, 3) matrix of the cross product ``w x .``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def quaternion_error(R_err: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit quaternion (epsilon (3,), eta) of a rotation matrix, with eta >= 0 (shortest way)."""
    tr = R_err[0, 0] + R_err[1, 1] + R_err[2, 2]
    if tr > 0.0:
        w = 0.5 * math.sqrt(1.0 + tr)
        eps = np.array([R_err[2, 1] - R_err[1, 2], R_err[0, 2] - R_err[2, 0], R_err[1, 0] - R_err[0, 1]]) / (4.0 * w)
        return eps, w
    # Near a half turn: take the largest diagonal term for a stable extraction.
    i = int(np.argmax(np.diag(R_err)))
    j, k = (i + 1) % 3, (i + 2) % 3
    r = math.sqrt(max(1.0 + R_err[i, i] - R_err[j, j] - R_err[k, k], 0.0))
    eps = np.zeros(3)
    eps[i] = 0.5 * r
    s = 0.5 / r
    w = (R_err[k, j] - R_err[j, k]) * s
    eps[j] = (R_err[j, i] + R_err[i, j]) * s
    eps[k] = (R_err[k, i] + R_err[i, k]) * s
    if w < 0.0:
        eps, w = -eps, -w
    return eps, w


def attitude_error(R_W_actual: np.ndarray, R_W_desired: np.ndarray,
                   R_err: np.ndarray | None = None) -> tuple[np.ndarray, float, np.ndarray]:
    """Quaternion-error vector of an attitude and its rate Jacobian.

    With ``R_err = R_desired^T R_actual = (eta, eps)`` and the relative rate ``omega_rel`` in the
    *actual* body frame, ``d eps / dt = J omega_rel``, ``J = 0.5 (eta I + [eps]x)``.

    Args:
        R_err: ``R_desired^T R_actual`` if the caller already has it.

    Returns:
        (eps (3,), eta, J (3, 3)).
    """
    eps, eta = quaternion_error(R_W_desired.T @ R_W_actual if R_err is None else R_err)
    h, (x, y, z) = 0.5 * eta, 0.5 * eps
    J = np.array([[h, -z, y], [z, h, -x], [-y, x, h]])  # 0.5 (eta I + [eps]x), built in one go
    return eps, eta, J


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two unit vectors [deg]: ``2 atan2(|a - b|, |a + b|)``, accurate near 0 and
    near 180 deg, where ``acos(a . b)`` loses half the digits."""
    d, s = a - b, a + b
    return math.degrees(2.0 * math.atan2(math.sqrt(float(d @ d)), math.sqrt(float(s @ s))))


def com_force(mass, p_c, v_c, p_cd, v_cd, a_cd, K, D, F_max) -> tuple[np.ndarray, bool]:
    """CoM law ``f_c = m a_cd - K (p_c - p_cd) - D (v_c - v_cd)``, norm-saturated at ``F_max``.

    Returns:
        (f_c_W (3,) [N], saturated).
    """
    f = mass * a_cd - K * (p_c - p_cd) - D * (v_c - v_cd)
    n = math.sqrt(float(f @ f))
    if n > F_max:
        return f * (F_max / n), True
    return f, False
