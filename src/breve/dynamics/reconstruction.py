"""Velocity reconstruction ``v = Gamma^-1 y``, hierarchical and singularity-robust.

Gamma has the block structure (see :mod:`breve.dynamics.circumcentroidal`)

    [v_c   ]   [R_WB  X    J_c] [v_B      ]
    [omega ] = [0     I    0  ] [omega_B  ]
    [nu_e+ ]   [0     A_e  J_e] [theta_dot]

so the inverse is solved row by row, in priority order:

1. ``omega_B = y[3:6]`` exactly;
2. ``theta_dot`` from the arm row ``J_e theta_dot = nu_e+ - A_e omega_B`` (for a redundant arm
   with the null rows ``Z^T theta_dot = nu_N`` stacked under it: ``J_arm``): an exact solve when
   ``s_min_J`` is above the damping onset, otherwise Tikhonov-damped
   ``(J_e^T J_e + lambda^2 I) theta_dot = J_e^T (nu_e+ - A_e omega_B)``;
3. ``v_B`` from the CoM row, exactly, for whatever ``theta_dot`` step 2 gave:
   ``R_WB v_B = v_c - X omega_B - J_c theta_dot``.

So the CoM and bus-rate rows hold to round-off even at a singularity, and only the camera row
absorbs the damping error (homogeneous damping of all of Gamma would corrupt the CoM channel).
If even the damped solve fails (non-finite input or result), the last good ``theta_dot`` is held
(tier ``HOLD``).

The rows are solved by :func:`breve.dynamics._kernel.reconstruct` (compiled; the only copy, which
the reduced plant's compiled period calls too); the schedule below is this module's.

Damping schedule (Maciejewski-Klein / Chiaverini), on ``s = s_min_J``:

    lambda^2 = lambda_max^2 (1 - (s / onset)^2)   for s < onset,   0 otherwise
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from breve.dynamics import _kernel
from breve.dynamics.circumcentroidal import Circumcentroidal


class ReconstructionTier(enum.IntEnum):
    """Which tier of the reconstruction produced the arm rates (logged as an integer)."""

    EXACT = _kernel.TIER_EXACT
    DAMPED = _kernel.TIER_DAMPED
    HOLD = _kernel.TIER_HOLD


@dataclass(frozen=True)
class DampingSchedule:
    """Tikhonov damping of the arm row as a function of ``s_min_J``.

    Attributes:
        onset: ``s_min_J`` below which damping starts (> 0).
        lambda_max: damping at ``s_min_J = 0`` (>= 0), same units as J_e's singular values.
    """

    onset: float = 0.025
    lambda_max: float = 0.025

    def __post_init__(self) -> None:
        if not (np.isfinite(self.onset) and self.onset > 0):
            raise ValueError(f"DampingSchedule.onset must be a finite number > 0, got {self.onset}")
        if not (np.isfinite(self.lambda_max) and self.lambda_max >= 0):
            raise ValueError(f"DampingSchedule.lambda_max must be a finite number >= 0, got {self.lambda_max}")

    def damping(self, s_min_J: float) -> float:
        """lambda for the given smallest singular value (0 above the onset)."""
        if s_min_J >= self.onset:
            return 0.0
        ratio = s_min_J / self.onset
        return float(self.lambda_max * np.sqrt(max(0.0, 1.0 - ratio * ratio)))


@dataclass(frozen=True)
class Reconstruction:
    """Result of :func:`reconstruct_velocity`.

    Attributes:
        v: (nv,) generalized velocity.
        tier: which tier produced ``theta_dot``.
        damping: lambda used on the arm row (0 for an exact solve).
    """

    v: np.ndarray
    tier: ReconstructionTier
    damping: float


def reconstruct_velocity(
    dyn: Circumcentroidal,
    y: np.ndarray,
    schedule: DampingSchedule = DampingSchedule(),
    theta_dot_last: np.ndarray | None = None,
) -> Reconstruction:
    """Generalized velocity from a circumcentroidal one, CoM row exact.

    Args:
        dyn: terms at the configuration the velocity belongs to.
        y: (nv,) ``[v_c_W; omega_B; nu_e+]``.
        schedule: arm-row damping schedule.
        theta_dot_last: (n,) last good arm rates, held if the damped solve fails
            (zeros when omitted).

    Returns:
        :class:`Reconstruction` with ``v`` (nv,) and the tier used.
    """
    n = dyn.Gamma.shape[0] - 6
    lam = schedule.damping(dyn.s_min_J)
    last = np.zeros(n) if theta_dot_last is None else np.asarray(theta_dot_last, dtype=float)
    v, tier = _kernel.reconstruct(dyn.Gamma, np.asarray(y, dtype=float), lam, last)  # compiled, its only copy
    return Reconstruction(v=v, tier=ReconstructionTier(tier), damping=lam)


def project_momentum(J_com: np.ndarray, v: np.ndarray, v_c_W: np.ndarray) -> np.ndarray:
    """Adjust only the bus linear velocity so that the CoM moves at ``v_c_W``.

    After the configuration update ``q+ = q (+) v dt`` the CoM row of ``Gamma(q+) v`` no longer
    equals the integrated ``v_c`` (an O(dt^2) per-step error that accumulates into a first-order
    drift of the linear momentum). Re-solving the CoM row at ``q+`` for ``v_B``, with ``omega_B``
    and ``theta_dot`` unchanged, restores ``m J_com(q+) v = m v_c`` to round-off and leaves the
    bus and camera rows untouched.

    Args:
        J_com: (3, nv) world-frame CoM Jacobian at the *new* configuration (``dyn.J_com``, or
            ``pin.jacobianCenterOfMass`` when no full pass is at hand).
        v: (nv,) generalized velocity to correct.
        v_c_W: (3,) CoM velocity to impose, world frame [m/s].

    Returns:
        (nv,) corrected velocity (a new array).
    """
    out = np.array(v, dtype=float)
    out[:3] = _kernel.com_row_solve(np.asarray(J_com, dtype=float), np.asarray(v_c_W, dtype=float), out[3:])
    return out
