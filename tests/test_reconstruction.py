"""Velocity reconstruction v = Gamma^-1 y: exact away from singularity, bounded at one."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_states
from tolerance import within

from breve.dynamics import (
    DampingSchedule,
    ReconstructionTier,
    circumcentroidal,
    reconstruct_velocity,
)


def test_round_trip_away_from_singularity(robot):
    schedule = DampingSchedule()
    worst = 0.0
    for q, v in random_states(robot, seed=11, s_min_J_floor=2 * schedule.onset):
        d = circumcentroidal(robot, q, v)
        rec = reconstruct_velocity(d, d.Gamma @ v, schedule)
        assert rec.tier is ReconstructionTier.EXACT and rec.damping == 0.0
        worst = max(worst, np.linalg.norm(rec.v - v) / np.linalg.norm(v))
    within("Gamma^-1 (Gamma v) - v", worst, 1e-12, measured=2.9e-15)


#: Index of the elbow joint: straight (angle 0) it is a singularity of J_e for both the UR
#: family (theta_3) and the S-R-S arm (theta_4, shoulder and wrist centres aligned).
ELBOW = {"ur3_box": 2, "ur5_box": 2, "ur3_7_box": 3}


def _singular_ur_state(robot):
    """Elbow straight: the elbow singularity, s_min(J_e) = 0."""
    if robot.name not in ELBOW:  # the xArm7's elbow offset keeps it regular there
        pytest.skip(f"no exact singular pose written down for {robot.name}")
    q = robot.q_nominal.copy()
    q[7 + ELBOW[robot.name]] = 0.0
    return q


def test_exact_singularity_gives_bounded_finite_velocity(robot):
    schedule = DampingSchedule(onset=0.025, lambda_max=0.025)
    q = _singular_ur_state(robot)
    rng = np.random.default_rng(12)
    d = circumcentroidal(robot, q, np.zeros(robot.nv))
    within("s_min_J at the elbow singularity", d.s_min_J, 1e-12, measured=3.6e-17)
    worst_com = 0.0
    for _ in range(20):
        y = rng.standard_normal(robot.nv)
        rec = reconstruct_velocity(d, y, schedule)
        assert rec.tier is ReconstructionTier.DAMPED
        assert rec.damping == pytest.approx(schedule.lambda_max, rel=1e-9)
        assert np.all(np.isfinite(rec.v))
        # Tikhonov bound: |(J^T J + l^2 I)^-1 J^T b| <= |b| / (2 l).
        b = y[6:] - d.A_arm @ y[3:6]
        assert np.linalg.norm(rec.v[6:]) <= np.linalg.norm(b) / (2 * rec.damping) * (1 + 1e-12)
        # Hierarchy: the CoM and bus-rate rows stay exact even here.
        y_back = d.Gamma @ rec.v
        worst_com = max(worst_com, np.linalg.norm(y_back[:3] - y[:3]) / np.linalg.norm(y[:3]))
        np.testing.assert_array_equal(rec.v[3:6], y[3:6])
    within("CoM row at singularity", worst_com, 1e-12, measured=2.4e-16)


def test_hold_last_tier_on_non_finite_input(ur3):
    d = circumcentroidal(ur3, ur3.q_nominal, np.zeros(ur3.nv))
    y = np.ones(ur3.nv)
    y[8] = np.nan
    last = np.arange(ur3.n_arm, dtype=float)
    rec = reconstruct_velocity(d, y, theta_dot_last=last)
    assert rec.tier is ReconstructionTier.HOLD
    np.testing.assert_array_equal(rec.v[6:], last)


def test_damping_schedule_shape():
    s = DampingSchedule(onset=0.05, lambda_max=0.02)
    assert s.damping(0.05) == 0.0 and s.damping(1.0) == 0.0
    assert s.damping(0.0) == pytest.approx(0.02)
    grid = np.linspace(0.0, 0.05, 101)
    lam = np.array([s.damping(x) for x in grid])
    assert np.all(np.diff(lam) <= 0.0), "damping must not grow with s_min_J"
    assert lam[-2] < 0.003, "damping must go continuously to 0 at the onset"
    with pytest.raises(ValueError, match="onset"):
        DampingSchedule(onset=0.0)
    with pytest.raises(ValueError, match="lambda_max"):
        DampingSchedule(lambda_max=float("nan"))
