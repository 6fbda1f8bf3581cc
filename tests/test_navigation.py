"""Navigation filters are honest (breve.navigation): on truth they did not make, their errors lie
inside the covariance they report.

Consistency is tested as Bar-Shalom, Li and Kirubarajan test it (*Estimation with Applications to
Tracking and Navigation*, sec. 5.4): over N Monte Carlo runs the average NEES at a time lies in
the two-sided 95 % chi-square band of dimension d and N runs, at about 95 % of the times checked
(the times of one run are correlated, so the fraction is the statistic, not each time); the
normalised innovations' lag-1 autocorrelation lies within its white-noise bound in about 95 % of
the sequences. Each check has a filter that is told the wrong noise, which must fail it.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from breve.navigation import Gyro, JointEncoders, RelativePosition, StarTracker, chi2_interval, lag1_bound
from breve.navigation.scenarios import attitude_run, relative_run
from breve.navigation.sensors import ARCSEC, bct_nst, close_range_lidar, hg4930

#: The checked times: every 10 s (100 samples of 0.1 s).
EVERY = 100


def _in_band(runs, dof: int) -> tuple[float, float, tuple[float, float]]:
    """(fraction of the checked times whose average NEES is in the 95 % band, the grand mean, the band)."""
    band = chi2_interval(dof, len(runs))
    A = np.mean([r.nees for r in runs], axis=0)
    at = A[EVERY - 1::EVERY]
    return float(np.mean((at >= band[0]) & (at <= band[1]))), float(A.mean()), band


def _lag1_outside(runs) -> float:
    """The fraction of (run, axis) innovation sequences whose lag-1 autocorrelation is outside
    its 95 % white-noise bound."""
    out = []
    for r in runs:
        x = r.innovation
        bound = lag1_bound(len(x))
        out += [abs(np.corrcoef(x[:-1, i], x[1:, i])[0, 1]) > bound for i in range(3)]
    return float(np.mean(out))


def test_the_sensors_draw_what_their_datasheets_give():
    """The presets' noise, measured on 20000 samples: the star tracker's per sensor axis, the
    gyro's angle random walk from the integrated rate of a still bus, the lidar's at range."""
    rng = np.random.default_rng(0)
    st = bct_nst()
    errs = np.array([st.R_BS.T @ pin.log3(st.measure(np.eye(3), 0.0, rng)) for _ in range(20000)])
    np.testing.assert_allclose(errs.std(axis=0) / ARCSEC, [6.0, 6.0, 40.0], rtol=0.03)   # measured 0.3-0.9 %
    gyro = Gyro(hg4930().angle_random_walk, 0.0)
    dt, n = 0.1, 200
    walks = np.array([sum(gyro.measure(np.zeros(3), dt, rng)[0] * dt for _ in range(n)) for _ in range(2000)])
    # the integrated angle's spread is ARW sqrt(T): 0.04 deg/sqrt(h) over 20 s
    np.testing.assert_allclose(walks.std(), gyro.angle_random_walk * math.sqrt(n * dt), rtol=0.05)   # measured 1.2 %
    lidar = RelativePosition(0.01, 1e-3, dropout=0.1)
    got = [lidar.measure(np.array([3.0, 0.0, 0.0]), rng) for _ in range(20000)]
    kept = np.array([g for g in got if g is not None])
    assert abs(1.0 - len(kept) / len(got) - 0.1) < 0.01   # measured 0.3 % off
    np.testing.assert_allclose((kept - [3.0, 0.0, 0.0]).std(axis=0), 0.013, rtol=0.03)
    enc = JointEncoders(2 * math.pi / 2 ** 18)
    q = rng.uniform(-3, 3, 20000)
    assert np.abs(enc.measure(q) - q).max() <= 0.5 * enc.resolution + 1e-15
    np.testing.assert_allclose(np.var(enc.measure(q) - q), enc.variance(1)[0], rtol=0.05)


def test_the_attitude_filter_converges_on_a_still_bus_within_its_covariance():
    """A still bus from 0.1 deg and 10 deg/h of initial uncertainty: after 300 s the attitude
    sigma is under a twentieth of its start (measured 1/104 across the boresight, 1/36 about it)
    and the final error's NEES is under chi-square(6)'s 99.9 % quantile (22.5), in each of 5 runs."""
    from scipy.stats import chi2

    for seed in range(5):
        run = attitude_run(seed, hg4930(), bct_nst(), duration=300.0, omega_B=np.zeros(3))
        assert np.all(run.sigma[-1, :3] < run.sigma[0, :3] / 20)
        assert run.nees[-1] < chi2.ppf(0.999, 6)   # measured 5.7-7.8


def test_the_attitude_filter_is_consistent_over_100_runs():
    """100 runs of 200 s, the bus turning at 0.56 deg/s, the gyro at 10 Hz and the star tracker at
    1 Hz: the average NEES (6 dof) in its 95 % band at 90 % of the 20 checked times (grand mean
    6.27, band 5.34-6.70), the innovations white in 94 % of the sequences; a filter told a gyro
    ten times quieter than the real one is outside the band at every time."""
    runs = [attitude_run(seed, hg4930(), bct_nst(), duration=200.0) for seed in range(100)]
    fraction, mean, band = _in_band(runs, 6)
    assert fraction >= 0.85 and band[0] <= mean <= band[1]
    assert _lag1_outside(runs) <= 0.10   # measured 0.057
    quiet = hg4930()
    told = Gyro(quiet.angle_random_walk / 10, quiet.rate_random_walk / 10)
    wrong = [attitude_run(seed, hg4930(), bct_nst(), duration=200.0, filter_gyro=told) for seed in range(20)]
    assert _in_band(wrong, 6)[0] == 0.0   # measured: average NEES ~290


def test_the_relative_filter_is_consistent_over_50_runs():
    """50 runs of 300 s on a slow circle, lidar at 1 Hz with 2 % dropouts: the average NEES
    (6 dof) in its band at 93 % of the checked times (grand mean 5.79), innovations white in 92 %
    of the sequences; told a lidar 3x better than it is, the filter is outside at every time
    (average NEES 30)."""
    runs = [relative_run(seed, close_range_lidar()) for seed in range(50)]
    fraction, mean, band = _in_band(runs, 6)
    assert fraction >= 0.85 and band[0] <= mean <= band[1]
    assert _lag1_outside(runs) <= 0.12   # measured 0.08
    lidar = close_range_lidar()
    optimistic = RelativePosition(lidar.sigma_0 / 3, lidar.sigma_per_m / 3, lidar.dropout)
    wrong = [relative_run(seed, lidar, filter_sensor=optimistic) for seed in range(20)]
    assert _in_band(wrong, 6)[0] == 0.0


def test_a_late_sample_fused_at_its_time_gives_the_on_time_estimate():
    """A star tracker 0.2 s late (2 gyro steps) and a lidar 0.5 s late (5 steps): fused at the
    time each sample was taken (LateFusion), the estimate is, bit for bit, the estimate of the
    same samples on time at every step no sample is in flight, and so are the innovations (the
    replay runs the on-time filter's own operations). Fused as if taken on arrival, both filters
    are inconsistent over 20 runs (measured: average NEES 3076 for the attitude, outside the band
    at every checked time, the bus turning 0.11 deg in 0.2 s against 6 arcsec of noise; 9.3 for
    the relative filter, the CoM moving 5 mm in 0.5 s, in the band at 1 of 30 times)."""
    for seed in range(3):
        on_time = attitude_run(seed, hg4930(), bct_nst(), duration=60.0)
        late = attitude_run(seed, hg4930(), bct_nst(), duration=60.0, latency=2)
        settled = np.arange(1, len(late.t) + 1) % 10 >= 2       # a sample taken at k % 10 == 0 lands at + 2
        np.testing.assert_array_equal(late.error[settled], on_time.error[settled])
        np.testing.assert_array_equal(late.sigma[settled], on_time.sigma[settled])
        np.testing.assert_array_equal(late.innovation, on_time.innovation[:-1])   # the last lands after the end
        assert np.any(late.error[~settled] != on_time.error[~settled])   # in flight: the estimate without it
        on_time = relative_run(seed, close_range_lidar(), duration=60.0)
        late = relative_run(seed, close_range_lidar(), duration=60.0, latency=5)
        settled = np.arange(1, len(late.t) + 1) % 10 >= 5
        np.testing.assert_array_equal(late.error[settled], on_time.error[settled])
        np.testing.assert_array_equal(late.innovation, on_time.innovation[:len(late.innovation)])
    naive = [attitude_run(seed, hg4930(), bct_nst(), duration=200.0, latency=2, compensate=False) for seed in range(20)]
    assert _in_band(naive, 6)[0] == 0.0
    naive = [relative_run(seed, close_range_lidar(), latency=5, compensate=False) for seed in range(20)]
    fraction, mean, band = _in_band(naive, 6)
    assert fraction <= 0.1 and mean > band[1]   # measured: 1 of 30 times in the band, grand mean 9.3 (band 4.6-7.6)


def test_a_sample_older_than_the_kept_history_is_refused():
    """LateFusion keeps ``horizon`` periods: a sample older than that cannot be fused at its
    time, and is refused rather than fused at the wrong one."""
    from breve.navigation.delayed import LateFusion
    from breve.navigation.translation import RelativeKF

    fusion = LateFusion(RelativeKF(np.zeros(6), np.eye(6), 1e-8), horizon=3)
    for k in range(1, 11):
        fusion.propagate(k, np.zeros(3), 10.0, 0.1)
    fusion.update(7, np.zeros(3), 0.01)     # 3 periods late: kept
    with pytest.raises(ValueError, match="older than the 3 periods kept"):
        fusion.update(5, np.zeros(3), 0.01)


def test_a_gyro_bias_step_is_tracked():
    """A 5 deg/h bias step on one axis at 100 s, unannounced: right after it the error is many
    sigma (the filter is surprised: measured 22), and the estimate is back within 20 % of the step
    by 450 s (the bias's time constant at the rate random walk HG4930's instability implies)."""
    step = np.radians([5.0 / 3600.0, 0.0, 0.0])
    run = attitude_run(0, hg4930(), bct_nst(), duration=600.0, bias_step=(100.0, step))
    k = int(np.flatnonzero(run.t >= 100.0)[0])
    assert abs(run.error[k + 1, 3]) > 5.0 * run.sigma[k + 1, 3]
    back = run.t[k:][np.abs(run.error[k:, 3]) < 0.2 * step[0]]
    assert back.size and back[0] <= 500.0   # measured 450 s


def test_a_star_tracker_outage_grows_the_covariance_and_the_error_stays_inside_it():
    """A 60 s outage: the attitude sigma grows (measured 5.8x across the boresight, 2.8x about
    it) and 99 % of the errors stay inside 3 sigma through it, over 50 runs."""
    tracker = StarTracker(6.0 * ARCSEC, 40.0 * ARCSEC, outages=((100.0, 160.0),))
    runs = [attitude_run(seed, hg4930(), tracker, duration=200.0) for seed in range(50)]
    t = runs[0].t
    inside = (t > 100.0) & (t < 160.0)
    first, last = np.flatnonzero(inside)[[0, -1]]
    growth = runs[0].sigma[last, :3] / runs[0].sigma[first - 1, :3]
    assert np.all(growth > 2.0)
    e = np.abs(np.array([r.error[inside, :3] for r in runs]))
    s = np.array([r.sigma[inside, :3] for r in runs])
    assert np.mean(e < 3.0 * s) >= 0.99   # measured 0.995 (a Gaussian: 0.997)
