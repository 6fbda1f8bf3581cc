"""Sensor models for navigation: gyro, star tracker, joint encoders, relative position.

Each sensor draws its noise from the generator it is given (the run's own
``numpy.random.Generator``; nothing global), and carries only its own state (the gyro's bias).
The numbers of the presets are datasheet-class figures, cited at each.

Frames: ``R_WB`` (3, 3) maps bus-frame vectors to the world frame; rates are bus-frame [rad/s];
positions are the system CoM relative to the target, world frame [m].

Gyro (Markley & Crassidis, *Fundamentals of Spacecraft Attitude Determination and Control*,
2014, sec. 4.7 and eq. 6.95-6.96, the discrete form of Farrenkopf's model): the rate
``omega_meas = omega + beta + eta_v`` with a bias ``beta`` that walks, ``beta_dot = eta_u``;
sampled every ``dt``::

    beta_{k+1} = beta_k + sigma_u sqrt(dt) N_u
    omega_{k+1} = omega_true + (beta_{k+1} + beta_k) / 2 + sqrt(sigma_v^2 / dt + sigma_u^2 dt / 12) N_v

``sigma_v`` [rad/s^0.5] is the angle random walk, ``sigma_u`` [rad/s^1.5] the rate random walk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

#: 1 arcsecond [rad].
ARCSEC = math.pi / (180.0 * 3600.0)
#: 1 degree per square-root hour [rad / s^0.5].
DEG_PER_RT_HOUR = math.radians(1.0) / 60.0
#: 1 degree per hour [rad/s].
DEG_PER_HOUR = math.radians(1.0) / 3600.0


@dataclass
class Gyro:
    """A three-axis rate gyro with angle random walk and a random-walk bias.

    Args:
        angle_random_walk: ``sigma_v`` [rad/s^0.5].
        rate_random_walk: ``sigma_u`` [rad/s^1.5].
        bias: (3,) the bias at the start [rad/s].
    """

    angle_random_walk: float
    rate_random_walk: float
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        self.bias = np.asarray(self.bias, dtype=float).copy()

    def measure(self, omega_B: np.ndarray, dt: float, rng: np.random.Generator) -> np.ndarray:
        """(3,) the rate [rad/s] sampled ``dt`` [s] after the last one (the module's equations);
        advances the bias."""
        su, sv = self.rate_random_walk, self.angle_random_walk
        before = self.bias
        self.bias = before + su * math.sqrt(dt) * rng.standard_normal(3)
        sigma = math.sqrt(sv * sv / dt + su * su * dt / 12.0)
        return np.asarray(omega_B, dtype=float) + 0.5 * (self.bias + before) + sigma * rng.standard_normal(3)


#: A tactical-grade MEMS gyro: Honeywell HG4930's datasheet figures, angle random walk
#: 0.04 deg/sqrt(h) and bias instability 0.25 deg/h. The rate random walk is not on the datasheet:
#: sigma_u = 0.25 deg/h / sqrt(1000 s) makes the bias wander by its instability over ~1000 s.
def hg4930() -> Gyro:
    return Gyro(angle_random_walk=0.04 * DEG_PER_RT_HOUR,
                rate_random_walk=0.25 * DEG_PER_HOUR / math.sqrt(1000.0))


@dataclass
class StarTracker:
    """A star tracker: the bus attitude with small rotation noise about its boresight and across it.

    Args:
        cross_boresight: 1-sigma noise about each axis across the boresight [rad].
        about_boresight: 1-sigma noise about the boresight [rad].
        boresight_B: (3,) the boresight in the bus frame (unit); the noise axes are the sensor's.
        outages: ``(start, end)`` windows [s] without a measurement (Sun or Earth in the field).
    """

    cross_boresight: float
    about_boresight: float
    boresight_B: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    outages: tuple[tuple[float, float], ...] = ()

    def __post_init__(self):
        z = np.asarray(self.boresight_B, dtype=float)
        z = z / np.linalg.norm(z)
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        #: sensor axes (columns: across, across, boresight) in the bus frame
        self.R_BS = np.column_stack([x, np.cross(z, x), z])
        self.boresight_B = z

    @property
    def covariance_B(self) -> np.ndarray:
        """(3, 3) the measurement's rotation-error covariance in the bus frame [rad^2]."""
        s = np.diag([self.cross_boresight ** 2, self.cross_boresight ** 2, self.about_boresight ** 2])
        return self.R_BS @ s @ self.R_BS.T

    def available(self, t: float) -> bool:
        return not any(a <= t < b for a, b in self.outages)

    def measure(self, R_WB: np.ndarray, t: float, rng: np.random.Generator) -> np.ndarray | None:
        """The measured ``R_WB`` (3, 3), ``R_WB exp([e]x)`` with ``e`` (bus frame) of
        :attr:`covariance_B`; None in an outage (nothing drawn)."""
        if not self.available(t):
            return None
        e_S = rng.standard_normal(3) * np.array([self.cross_boresight, self.cross_boresight, self.about_boresight])
        return np.asarray(R_WB, dtype=float) @ pin.exp3(self.R_BS @ e_S)


#: A CubeSat-class star tracker: Blue Canyon Technologies' NST datasheet, 6 arcsec (1 sigma) across
#: the boresight and 40 arcsec about it.
def bct_nst(outages: tuple[tuple[float, float], ...] = ()) -> StarTracker:
    return StarTracker(6.0 * ARCSEC, 40.0 * ARCSEC, outages=outages)


@dataclass
class JointEncoders:
    """Absolute joint encoders: each angle rounded to the encoder's resolution.

    Args:
        resolution: (n,) or scalar, one count [rad].
    """

    resolution: float | np.ndarray

    def measure(self, q_arm: np.ndarray) -> np.ndarray:
        """(n,) the angles as read [rad] (deterministic: quantisation, nothing drawn)."""
        r = np.broadcast_to(np.asarray(self.resolution, dtype=float), np.shape(q_arm))
        return np.round(np.asarray(q_arm, dtype=float) / r) * r

    def variance(self, n: int) -> np.ndarray:
        """(n,) the quantisation's variance, ``resolution^2 / 12`` [rad^2]."""
        return np.broadcast_to(np.asarray(self.resolution, dtype=float) ** 2 / 12.0, (n,)).copy()


#: 18-bit absolute encoders on each joint (2 pi / 2^18 = 2.4e-5 rad a count).
def encoders_18bit() -> JointEncoders:
    return JointEncoders(2.0 * math.pi / 2 ** 18)


@dataclass
class RelativePosition:
    """A relative navigation sensor (a lidar's or a camera's pose solution): the CoM's position
    relative to the target, with noise growing with range and random dropouts.

    Args:
        sigma_0: 1-sigma noise per axis at zero range [m].
        sigma_per_m: added 1-sigma noise per metre of range [m/m].
        dropout: probability that a sample is missing (drawn each sample).
    """

    sigma_0: float
    sigma_per_m: float
    dropout: float = 0.0

    def sigma(self, range_m: float) -> float:
        return self.sigma_0 + self.sigma_per_m * range_m

    def measure(self, p_W: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """(3,) the position as measured [m], or None for a dropout. Draws one uniform for the
        dropout, then three normals when it is not one."""
        if self.dropout > 0.0 and rng.random() < self.dropout:
            return None
        p = np.asarray(p_W, dtype=float)
        return p + self.sigma(float(np.linalg.norm(p))) * rng.standard_normal(3)


#: A close-range lidar pose solution: 1 cm plus 0.1 % of range (1 sigma), 2 % of samples lost.
def close_range_lidar() -> RelativePosition:
    return RelativePosition(0.01, 1e-3, 0.02)
