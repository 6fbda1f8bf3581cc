"""A Kalman filter for the system CoM relative to the target, with the commanded thrust as input.

The state ``x = [p; v]`` (6,), world frame [m, m/s], of the system CoM relative to the target
(which breve holds at the world origin, in free space: no orbital dynamics between the two
over an inspection). Over ``dt`` with the commanded force ``f_W`` [N] on the system of mass
``m`` held (the thrusters' zero-order hold) and an unmodelled acceleration of white spectral
density ``q_a`` [m^2/s^3] per axis (allocation residual, pulse modulation, plume, drag)::

    x <- F x + B f_W / m,   F = [[I, dt I], [0, I]],   B = [dt^2/2 I; dt I]
    P <- F P F^T + q_a [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]]

Update with a relative position ``z`` of noise ``sigma`` per axis (``H = [I 0]``)::

    S = H P H^T + sigma^2 I,  K = P H^T S^-1,  x <- x + K (z - p),  P <- (I - K H) P (I - K H)^T + K R K^T

(Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking and Navigation*,
2001, sec. 6.2: the continuous white-noise acceleration model.)
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


@dataclass
class RelativeKF:
    """Relative position and velocity of the CoM (see the module docstring).

    Args:
        x: (6,) the initial estimate ``[p; v]``.
        P: (6, 6) its covariance.
        accel_psd: ``q_a`` [m^2/s^3], the unmodelled acceleration's spectral density per axis.
    """

    x: np.ndarray
    P: np.ndarray
    accel_psd: float

    def __post_init__(self):
        self.x = np.asarray(self.x, dtype=float).copy()
        self.P = np.asarray(self.P, dtype=float).copy()

    @classmethod
    def started(cls, x_true: np.ndarray, sigma: np.ndarray, accel_psd: float, rng: np.random.Generator) -> RelativeKF:
        """A consistent start: the truth (6,) displaced by one draw of ``N(0, diag(sigma^2))``
        (six normals from ``rng``), with that covariance."""
        sigma = np.asarray(sigma, dtype=float)
        return cls(np.asarray(x_true, dtype=float) + sigma * rng.standard_normal(6), np.diag(sigma ** 2), accel_psd)

    @staticmethod
    def transition(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(F, B, Q / q_a)`` over ``dt`` (module docstring); read-only, made once per ``dt``
        (``np.block`` costs ~50 us: a third of a mission's navigation when made every period)."""
        return _transition(float(dt))

    def snapshot(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of ``(x, P)`` (what :class:`~breve.navigation.delayed.LateFusion` goes back to)."""
        return self.x.copy(), self.P.copy()

    def restore(self, snapshot: tuple[np.ndarray, np.ndarray]) -> None:
        self.x, self.P = (a.copy() for a in snapshot)

    def propagate(self, force_W: np.ndarray, mass: float, dt: float) -> None:
        """Advance over ``dt`` [s] under the commanded force [N] on mass [kg]."""
        F, B, Q = self.transition(dt)
        self.x = F @ self.x + B @ (np.asarray(force_W, dtype=float) / mass)
        self.P = F @ self.P @ F.T + self.accel_psd * Q

    def update(self, z: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
        """Correct with a measured position (3,) of 1-sigma ``sigma`` [m] per axis; returns the
        innovation (3,) and its covariance (3, 3)."""
        H = np.hstack([np.eye(3), np.zeros((3, 3))])
        R = sigma * sigma * np.eye(3)
        r = np.asarray(z, dtype=float) - self.x[:3]
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T
        self.x = self.x + K @ r
        A = np.eye(6) - K @ H
        self.P = A @ self.P @ A.T + K @ R @ K.T
        return r, S


@functools.lru_cache(maxsize=8)
def _transition(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    I = np.eye(3)
    F = np.block([[I, dt * I], [np.zeros((3, 3)), I]])
    B = np.vstack([0.5 * dt * dt * I, dt * I])
    Q = np.block([[dt ** 3 / 3.0 * I, dt ** 2 / 2.0 * I], [dt ** 2 / 2.0 * I, dt * I]])
    for a in (F, B, Q):
        a.flags.writeable = False
    return F, B, Q
