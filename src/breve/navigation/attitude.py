"""The multiplicative extended Kalman filter for bus attitude and gyro bias.

Markley & Crassidis, *Fundamentals of Spacecraft Attitude Determination and Control* (2014),
sec. 6.2.4 (the MEKF with a gyro, Table 6.3), written with rotation matrices. The estimate is
``R_hat`` (world from bus) and ``beta_hat`` [rad/s]; the error state ``dx = [dtheta; dbeta]``
(6,), bus frame, is defined by ``R = R_hat exp([dtheta]x)`` and ``beta = beta_hat + dbeta``.

Propagation over ``dt`` with the gyro's ``omega_meas`` (the rate held over the interval)::

    omega_hat = omega_meas - beta_hat
    R_hat    <- R_hat exp([omega_hat dt]x)
    Phi       = [[exp(-[omega_hat dt]x), -dt I], [0, I]]       (first order in dt in the coupling)
    Q         = [[(sigma_v^2 dt + sigma_u^2 dt^3 / 3) I, -(sigma_u^2 dt^2 / 2) I],
                 [-(sigma_u^2 dt^2 / 2) I,                 (sigma_u^2 dt) I]]
    P        <- Phi P Phi^T + Q

Update with a star tracker's ``R_meas`` (error covariance ``R_st``, bus frame)::

    r  = log(R_hat^T R_meas)            (3,) innovation, H = [I 0]
    S  = H P H^T + R_st,   K = P H^T S^-1
    dx = K r;  R_hat <- R_hat exp([dx[:3]]x);  beta_hat <- beta_hat + dx[3:]
    P <- (I - K H) P (I - K H)^T + K R_st K^T        (Joseph form)

The reset after each update leaves the error's mean at zero (the covariance is not rotated:
its first-order correction is below the noise at these rates).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin


@dataclass
class AttitudeMEKF:
    """Bus attitude and gyro bias (see the module docstring).

    Args:
        R_WB: (3, 3) the initial attitude estimate.
        P: (6, 6) its error covariance [rad^2, rad^2/s^2 blocks].
        angle_random_walk, rate_random_walk: the gyro's ``sigma_v`` [rad/s^0.5] and ``sigma_u``
            [rad/s^1.5] the filter assumes.
        bias: (3,) the initial bias estimate [rad/s].
    """

    R_WB: np.ndarray
    P: np.ndarray
    angle_random_walk: float
    rate_random_walk: float
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        self.R_WB = np.asarray(self.R_WB, dtype=float).copy()
        self.P = np.asarray(self.P, dtype=float).copy()
        self.bias = np.asarray(self.bias, dtype=float).copy()

    @classmethod
    def started(cls, R_WB_true: np.ndarray, sigma_attitude: float, sigma_bias: float, gyro,
                rng: np.random.Generator) -> AttitudeMEKF:
        """A consistent start: the truth displaced by one draw of ``N(0, sigma_attitude^2 I)``
        [rad] (three normals from ``rng``), the bias estimate at zero with ``sigma_bias`` [rad/s],
        the covariance they imply, and the noise of ``gyro`` (the gyro the filter assumes)."""
        R_hat = np.asarray(R_WB_true, dtype=float) @ pin.exp3(sigma_attitude * rng.standard_normal(3))
        return cls(R_hat, np.diag([sigma_attitude ** 2] * 3 + [sigma_bias ** 2] * 3),
                   gyro.angle_random_walk, gyro.rate_random_walk)

    def snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of ``(R_WB, bias, P)`` (what :class:`~breve.navigation.delayed.LateFusion` goes back to)."""
        return self.R_WB.copy(), self.bias.copy(), self.P.copy()

    def restore(self, snapshot: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        self.R_WB, self.bias, self.P = (a.copy() for a in snapshot)

    def propagate(self, omega_meas: np.ndarray, dt: float) -> None:
        """Advance the estimate and its covariance over ``dt`` [s] with the gyro rate held."""
        w = (np.asarray(omega_meas, dtype=float) - self.bias) * dt
        E = pin.exp3(w)
        self.R_WB = self.R_WB @ E
        Phi = np.eye(6)
        Phi[:3, :3] = E.T
        Phi[:3, 3:] = -dt * np.eye(3)
        sv2, su2 = self.angle_random_walk ** 2, self.rate_random_walk ** 2
        Q = np.zeros((6, 6))
        Q[:3, :3] = (sv2 * dt + su2 * dt ** 3 / 3.0) * np.eye(3)
        Q[:3, 3:] = Q[3:, :3] = -(su2 * dt ** 2 / 2.0) * np.eye(3)
        Q[3:, 3:] = su2 * dt * np.eye(3)
        self.P = Phi @ self.P @ Phi.T + Q

    def innovation(self, R_meas: np.ndarray) -> np.ndarray:
        """(3,) ``log(R_hat^T R_meas)``, bus frame [rad]."""
        return pin.log3(self.R_WB.T @ np.asarray(R_meas, dtype=float))

    def update(self, R_meas: np.ndarray, R_st: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Correct with a star tracker's attitude; returns the innovation (3,) and its covariance
        ``S`` (3, 3) (for whiteness and consistency checks)."""
        r = self.innovation(R_meas)
        H = np.zeros((3, 6))
        H[:, :3] = np.eye(3)
        S = H @ self.P @ H.T + R_st
        K = np.linalg.solve(S, H @ self.P).T     # P H^T S^-1 (S and P symmetric)
        dx = K @ r
        self.R_WB = self.R_WB @ pin.exp3(dx[:3])
        self.bias = self.bias + dx[3:]
        A = np.eye(6) - K @ H
        self.P = A @ self.P @ A.T + K @ R_st @ K.T
        return r, S

    def error(self, R_WB_true: np.ndarray, bias_true: np.ndarray) -> np.ndarray:
        """(6,) the true error state ``[log(R_hat^T R); beta - beta_hat]`` (for NEES)."""
        return np.concatenate([pin.log3(self.R_WB.T @ np.asarray(R_WB_true, dtype=float)),
                               np.asarray(bias_true, dtype=float) - self.bias])

    def sigma_deg(self) -> np.ndarray:
        """(3,) the attitude's 1-sigma per bus axis [deg]."""
        return np.degrees(np.sqrt(np.diag(self.P)[:3]))


def nees(error: np.ndarray, P: np.ndarray) -> float:
    """The normalised estimation error squared ``e^T P^-1 e`` (chi-square with len(e) degrees of
    freedom for a consistent filter)."""
    e = np.asarray(error, dtype=float)
    return float(e @ np.linalg.solve(P, e))


def chi2_interval(dof: int, runs: int, p: float = 0.95) -> tuple[float, float]:
    """The two-sided ``p`` interval of the mean of ``runs`` chi-square(``dof``) draws (divided by
    ``runs``: the band an average NEES must lie in; Bar-Shalom, Li and Kirubarajan, *Estimation
    with Applications to Tracking and Navigation*, 2001, sec. 5.4.2)."""
    from scipy.stats import chi2

    a = (1.0 - p) / 2.0
    n = dof * runs
    return float(chi2.ppf(a, n) / runs), float(chi2.ppf(1.0 - a, n) / runs)


def lag1_bound(samples: int, p: float = 0.95) -> float:
    """The ``p`` bound of a white sequence's normalised lag-1 autocorrelation: ``z / sqrt(N)``."""
    from scipy.stats import norm

    return float(norm.ppf(0.5 + p / 2.0) / math.sqrt(samples))
