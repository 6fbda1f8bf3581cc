"""The mission's start inside the arm's joint ranges (breve.sim.initial.initial_state).

The Unitree Z1's first inverse-kinematics solution put three joints outside their ranges (one by
1.8 rad), so the plant's joint stops acted from the first step. A start now counts only inside the
ranges: another branch is searched for, and when none exists the error names the joints.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from breve.dynamics import circumcentroidal
from breve.errors import SpecError
from breve.guidance import MissionGuidance
from breve.inspection import load_target
from breve.model import load_robot
from breve.sim.initial import camera_pose_error, initial_state
from breve.spec import load_spec
from conftest import SPECS


@pytest.fixture(scope="module")
def start():
    spec = load_spec(SPECS / "inspection.yaml")
    robot = load_robot("ur3_box")
    ref = MissionGuidance(load_target(spec.target), spec.guidance).start()
    q0, _ = initial_state(robot, ref, spec.guidance.camera.standoff)
    return spec, robot, ref, q0


def test_a_range_that_excludes_the_first_solution_gets_another_branch_inside_it(start):
    spec, robot, ref, q0 = start
    elbow = 2
    theta = q0[7 + elbow]
    lower, upper = robot.lower_limit.copy(), robot.upper_limit.copy()
    # the elbow may only bend the other way
    lower[elbow], upper[elbow] = (-np.pi, -0.05) if theta > 0 else (0.05, np.pi)
    narrowed = dataclasses.replace(robot, lower_limit=lower, upper_limit=upper)
    q, _ = initial_state(narrowed, ref, spec.guidance.camera.standoff)
    assert lower[elbow] <= q[7 + elbow] <= upper[elbow] and np.sign(q[7 + elbow]) != np.sign(theta)
    assert np.all((q[7:] >= lower) & (q[7:] <= upper))
    dyn = circumcentroidal(narrowed, q, np.zeros(robot.nv))
    assert np.linalg.norm(camera_pose_error(dyn, ref.R_W_ed, spec.guidance.camera.standoff)) < 1e-9
    assert np.linalg.norm(dyn.com - ref.p_cd_W) < 1e-12


def test_no_solution_inside_the_ranges_is_refused_naming_the_joint(start):
    spec, robot, ref, q0 = start
    wrist = 4
    lower, upper = robot.lower_limit.copy(), robot.upper_limit.copy()
    # a sliver of range the camera pose cannot be reached from
    lower[wrist], upper[wrist] = q0[7 + wrist] + 1.0, q0[7 + wrist] + 1.01
    narrowed = dataclasses.replace(robot, lower_limit=lower, upper_limit=upper)
    with pytest.raises(SpecError) as err:
        initial_state(narrowed, ref, spec.guidance.camera.standoff)
    msg = str(err.value)
    name = robot.arm_joint_names[wrist]
    assert err.value.key == "guidance.camera.standoff" and name in msg
    assert f"[{lower[wrist]:.3f}, {upper[wrist]:.3f}]" in msg and "robot.initial_arm" in msg
