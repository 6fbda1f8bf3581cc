"""Shared fixtures: the robots under test and seeded random states."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from breve.dynamics import circumcentroidal
from breve.model import load_robot

ROBOT_NAMES = ("ur3_box", "ur5_box")
N_STATES = 50


@pytest.fixture(scope="session", params=ROBOT_NAMES)
def robot(request):
    return load_robot(request.param)


@pytest.fixture(scope="session")
def ur3():
    return load_robot("ur3_box")


def random_state(robot, rng: np.random.Generator, s_min_J_floor: float = 0.0, v_scale: float = 1.0):
    """A random (q, v): bus anywhere within 1 m, any attitude, joints within +-pi.

    With ``s_min_J_floor`` > 0, configurations closer to an arm singularity are redrawn.
    """
    model = robot.model
    while True:
        q = np.empty(model.nq)
        q[:3] = rng.uniform(-1.0, 1.0, 3)
        quat = rng.standard_normal(4)
        q[3:7] = quat / np.linalg.norm(quat)
        q[7:] = rng.uniform(-np.pi, np.pi, robot.n_arm)
        v = v_scale * rng.standard_normal(model.nv)
        if s_min_J_floor <= 0.0 or circumcentroidal(robot, q, v).s_min_J >= s_min_J_floor:
            return q, v


def random_states(robot, seed: int, n: int = N_STATES, **kw):
    rng = np.random.default_rng(seed)
    return [random_state(robot, rng, **kw) for _ in range(n)]


__all__ = ["random_state", "random_states", "pin"]
