"""Building blocks of the control laws: conditioning ramp, attitude errors, CoM force.

Compiled: the formulas live in :mod:`breve.control._kernel` (their only copy); these names are
the Python entry points.
"""

from __future__ import annotations

import numpy as np

from breve.control import _kernel

#: Gain scale gamma(s_min): ``floor`` at and below ``low``, 1 at and above ``high``, linear
#: between. ``conditioning_ramp(s_min, low, high, floor)``.
conditioning_ramp = _kernel.conditioning_ramp
#: Unit quaternion (epsilon (3,), eta) of a rotation matrix, with eta >= 0 (shortest way).
quaternion_error = _kernel.quaternion_error
#: Angle between two unit vectors [deg]: ``2 atan2(|a - b|, |a + b|)``, accurate near 0 and
#: near 180 deg, where ``acos(a . b)`` loses half the digits.
angle_between_deg = _kernel.angle_between_deg


def skew(w: np.ndarray) -> np.ndarray:
    """(3, 3) matrix of the cross product ``w x .``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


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
    return _kernel.attitude_error(np.ascontiguousarray(R_W_desired.T @ R_W_actual if R_err is None else R_err))


def com_force(mass, p_c, v_c, p_cd, v_cd, a_cd, K, D, F_max) -> tuple[np.ndarray, bool]:
    """CoM law ``f_c = m a_cd - K (p_c - p_cd) - D (v_c - v_cd)``, norm-saturated at ``F_max``.

    Returns:
        (f_c_W (3,) [N], saturated).
    """
    return _kernel.com_force(float(mass), *(np.asarray(a, dtype=float) for a in (p_c, v_c, p_cd, v_cd, a_cd)),
                             float(K), float(D), float(F_max))
