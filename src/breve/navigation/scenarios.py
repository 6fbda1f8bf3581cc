"""Filter-only scenarios with a known truth: what the consistency checks fly (tests, and a user's
own check of a sensor grade before it flies a mission).

Each run draws everything from ``numpy.random.default_rng(seed)``: the truth's start, the
estimate's initial error (from the filter's own initial covariance: a consistent start), and
every sensor sample.

A sensor with ``latency`` periods delivers each sample that many filter steps after it took it;
the filter fuses it at the time it was taken (:class:`~breve.navigation.delayed.LateFusion`), or,
with ``compensate=False``, as if it were taken on arrival (the mistake a latency check must catch).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from breve.navigation.attitude import AttitudeMEKF, nees
from breve.navigation.delayed import InFlight, LateFusion
from breve.navigation.sensors import DEG_PER_HOUR, Gyro, RelativePosition, StarTracker
from breve.navigation.translation import RelativeKF


@dataclass(frozen=True)
class FilterRun:
    """One run's history, one row per filter step.

    Attributes:
        t: (K,) time [s]; nees: (K,) the normalised estimation error squared;
        error: (K, d) the true error state; sigma: (K, d) the filter's 1-sigma per coordinate;
        innovation: (M, 3) the updates' innovations, each divided by its predicted 1-sigma.
    """

    t: np.ndarray
    nees: np.ndarray
    error: np.ndarray
    sigma: np.ndarray
    innovation: np.ndarray


def _run(rows: list, innovations: list) -> FilterRun:
    t, n, e, s = zip(*rows)
    inn = np.array(innovations) if innovations else np.zeros((0, 3))
    return FilterRun(np.array(t), np.array(n), np.array(e), np.array(s), inn)


def attitude_run(seed: int, gyro: Gyro, tracker: StarTracker, duration: float = 300.0, dt: float = 0.1,
                 tracker_every: int = 10, omega_B: np.ndarray = np.radians([0.2, -0.1, 0.5]),
                 sigma_attitude0: float = math.radians(0.1), sigma_bias0: float = 10.0 * DEG_PER_HOUR,
                 bias_step: tuple[float, np.ndarray] | None = None, filter_gyro: Gyro | None = None,
                 latency: int = 0, compensate: bool = True) -> FilterRun:
    """The MEKF on a bus turning at a constant ``omega_B`` [rad/s]: the gyro every ``dt`` [s], the
    star tracker every ``tracker_every``-th sample (outside its outages).

    Args:
        sigma_attitude0, sigma_bias0: the initial 1-sigma per axis of the attitude [rad] and the
            bias [rad/s]: the truth's bias and the estimate's attitude error are drawn from them.
        bias_step: ``(t, step)``: the true bias jumps by ``step`` (3,) [rad/s] at ``t`` [s]
            (the filter is not told).
        filter_gyro: the gyro noise the filter assumes (default: the true one).
        latency, compensate: the star tracker's latency [filter steps] and whether the filter
            fuses its samples at the time they were taken (module docstring).
    """
    rng = np.random.default_rng(seed)
    gyro = Gyro(gyro.angle_random_walk, gyro.rate_random_walk, sigma_bias0 * rng.standard_normal(3))
    assumed = filter_gyro or gyro
    R = pin.exp3(rng.standard_normal(3))
    f = AttitudeMEKF.started(R, sigma_attitude0, sigma_bias0, assumed, rng)
    omega = np.asarray(omega_B, dtype=float)
    fusion, flight = LateFusion(f, latency if compensate else 0), InFlight(latency)
    rows, innovations = [], []
    step_k = None if bias_step is None else int(round(bias_step[0] / dt))
    for k in range(1, int(round(duration / dt)) + 1):
        t = k * dt
        if k == step_k:
            gyro.bias = gyro.bias + np.asarray(bias_step[1], dtype=float)
        R = R @ pin.exp3(omega * dt)
        fusion.propagate(k, gyro.measure(omega, dt, rng), dt)
        if k % tracker_every == 0:
            R_meas = tracker.measure(R, t, rng)
            if R_meas is not None:
                flight.put(k, R_meas)
        for taken, R_meas in flight.due(k):
            r, S = fusion.update(taken if compensate else k, R_meas, tracker.covariance_B)
            innovations.append(r / np.sqrt(np.diag(S)))
        e = f.error(R, gyro.bias)
        rows.append((t, nees(e, f.P), e, np.sqrt(np.diag(f.P))))
    return _run(rows, innovations)


def relative_run(seed: int, sensor: RelativePosition, duration: float = 300.0, dt: float = 0.1,
                 sensor_every: int = 10, mass: float = 15.68, accel_psd: float = 1e-8,
                 p0_W: np.ndarray = np.array([2.2, 0.0, 0.3]), sigma_p0: float = 0.05,
                 sigma_v0: float = 0.005, filter_sensor: RelativePosition | None = None,
                 latency: int = 0, compensate: bool = True) -> FilterRun:
    """The relative KF on a CoM flown by a known force (a slow circle's centripetal pull about
    the target) plus white acceleration of density ``accel_psd`` [m^2/s^3] (the truth's and the
    filter's), measured every ``sensor_every``-th step.

    Args:
        mass: the system's mass [kg] (the reference robot's 15.68 kg).
        p0_W: the CoM's start relative to the target [m]; sigma_p0, sigma_v0: the initial
            1-sigma per axis of position [m] and velocity [m/s].
        filter_sensor: the sensor noise the filter is told (default: the true one).
        latency, compensate: the sensor's latency [steps] and whether the filter fuses its
            samples at the time they were taken (module docstring).
    """
    told = filter_sensor or sensor
    rng = np.random.default_rng(seed)
    F, B, Q = RelativeKF.transition(dt)
    Q = accel_psd * Q
    Lq = np.linalg.cholesky(Q)
    r0 = float(np.linalg.norm(p0_W[:2]))
    rate = 0.005   # [rad/s]: the circle's angular rate, ~0.01 m/s at the reference orbit's 2.2 m
    x = np.concatenate([p0_W, [0.0, rate * r0, 0.0]])
    f = RelativeKF.started(x, np.array([sigma_p0] * 3 + [sigma_v0] * 3), accel_psd, rng)
    fusion, flight = LateFusion(f, latency if compensate else 0), InFlight(latency)
    rows, innovations = [], []
    for k in range(1, int(round(duration / dt)) + 1):
        p = x[:3]
        force = -mass * rate * rate * np.array([p[0], p[1], 0.0])   # held over the step
        x = F @ x + B @ (force / mass) + Lq @ rng.standard_normal(6)
        fusion.propagate(k, force, mass, dt)
        if k % sensor_every == 0:
            z = sensor.measure(x[:3], rng)
            if z is not None:
                flight.put(k, z)
        for taken, z in flight.due(k):
            r, S = fusion.update(taken if compensate else k, z, told.sigma(float(np.linalg.norm(z))))
            innovations.append(r / np.sqrt(np.diag(S)))
        e = x - f.x
        rows.append((k * dt, nees(e, f.P), e, np.sqrt(np.diag(f.P))))
    return _run(rows, innovations)
