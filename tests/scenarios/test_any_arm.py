"""Any arm a user brings, at ``controller.gains: auto``, on the reference mission (the README's
acceptance table under "Gains for the robot and the rate").

The robots breve ships and three of example-robot-data's arms as they ship, each on a 20 kg,
0.3 m bus: the Panda with its fingers locked, the Unitree Z1 with its jaw locked (camera along
its gripper's x, mounted 0.14 m off the centre of the top face, where its camera would sit on its
first joint's axis), the Kinova Jaco (fingers fixed in its description, camera at its end
effector frame, top face). The arms that reach farther start the camera farther from the CoM
and the path is raised by as much, so the camera flies the reference mission's distance to the
surface. Before: the closed-loop period map at the start, the same on every robot, because the
shaped gains make the loop robot-independent (the CoM channel's zero-order hold at its asked
rate, whatever the mass). After: every default gate passes, the camera within 0.3 mm.
"""

from __future__ import annotations

import numpy as np
import pytest

import breve
from breve.diagnostics.period_map import start_period_map
from breve.inspection import load_target
from breve.model import robot_from_spec
from breve.model.loader import _example_robot_data_dir
from breve.sim.loop import prepare
from breve.spec import load_spec

from conftest import SPECS
from ideal_bus import failed_besides_the_wheels
from tolerance import within

ERD = _example_robot_data_dir()
BUS = "{mass: 20.0, size: [0.3, 0.3, 0.3]"
#: name -> overrides of specs/inspection_ideal.yaml (the idealised bus the values were measured on).
ROBOTS = {
    "ur3_box": ["robot.model=ur3_box"],
    "ur3_7_box": ["robot.model=ur3_7_box"],
    "ur5_box": ["robot.model=ur5_box"],
    "ur10_box": ["robot.model=ur10_box"],
    "xarm7_box": ["robot.model=xarm7_box"],
    "panda": [f"robot.model={ERD / 'panda_description/urdf/panda.urdf'}",
              "robot.lock_joints={panda_finger_joint1: null, panda_finger_joint2: null}", f"robot.bus={BUS}}}"],
    "z1": [f"robot.model={ERD / 'z1_description/urdf/z1.urdf'}", "robot.lock_joints={jointGripper: null}",
           "robot.camera_axis=+x", f"robot.bus={BUS}, mount: top, mount_offset: [0.14, 0, 0]}}",
           "guidance.camera.standoff=0.55", "guidance.orbit.clearance=1.3"],
    "kinova": [f"robot.model={ERD / 'kinova_description/robots/kinova.urdf'}",
               "robot.camera_frame=j2s6s200_end_effector", "robot.ee_frame=j2s6s200_end_effector",
               f"robot.bus={BUS}, mount: top}}", "guidance.camera.standoff=0.4", "guidance.orbit.clearance=1.125"],
}
#: Total mass [kg] as loaded (README).
MASS = {"ur3_box": 15.68, "ur3_7_box": 15.68, "ur5_box": 40.99, "ur10_box": 72.70, "xarm7_box": 31.32,
        "panda": 37.45, "z1": 25.22, "kinova": 24.84}
#: (camera position max [mm], keep-out min [m]) measured at the automatic gains (README).
MEASURED = {"ur3_box": (0.295, 0.689), "ur3_7_box": (0.295, 0.689), "ur5_box": (0.295, 0.669),
            "ur10_box": (0.295, 0.654), "xarm7_box": (0.295, 0.687), "panda": (0.295, 0.590),
            "z1": (0.294, 0.657), "kinova": (0.294, 0.689)}


def _spec(name):
    return load_spec(SPECS / "inspection_ideal.yaml", ROBOTS[name] + ["controller.gains=auto"])


def _com_zoh(rates, dt: float) -> float:
    """The CoM channel's zero-order hold at ``D = m mu``, ``K = m omega^2``: mass-free."""
    mu, w2 = rates.delivered["com"], rates.stiffness("com")
    A = np.array([[1 - dt * dt * w2 / 2, dt - dt * dt * mu / 2], [-dt * w2, 1 - dt * mu]])
    return float(np.abs(np.linalg.eigvals(A)).max())


@pytest.mark.parametrize("name", ROBOTS)
def test_at_the_automatic_gains_every_arm_starts_with_the_same_loop(name):
    """Fast: no flight. The start's largest multiplier is the CoM channel's zero-order hold at
    0.5 1/s, 0.992945 on every robot (residuals 6.6e-10 to 1.1e-9 across the eight: the thrust is held
    in the bus frame, which turns during the period)."""
    spec = _spec(name).model_copy(update={"inspection": _spec(name).inspection.model_copy(update={"enabled": False})})
    robot = robot_from_spec(spec.robot)
    setup = prepare(spec, robot, load_target(spec.target))
    start = start_period_map(spec, setup, robot)
    assert start.task(0) == "CoM" and not start.outside_limits
    within(f"{name}: mass [kg] - the table's", abs(robot.mass - MASS[name]), 0.005, 3.9e-3)  # the table's rounding
    within(f"{name}: start radius - the CoM's zero-order hold",
           abs(start.radius - _com_zoh(setup.controller.law.rates, spec.controller.dt)), 1e-8, 1.1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_every_arm_flies_the_reference_mission_at_the_automatic_gains(name, tmp_path):
    """About 15 s each."""
    spec = _spec(name)
    res = breve.run(spec, out=tmp_path / name)
    assert res.status == "complete" and not failed_besides_the_wheels(res.scorecard), res.scorecard.render()
    cam_mm, keep_out = MEASURED[name]
    card = res.scorecard
    within(f"{name}: camera position max [mm]", abs(1000 * card.row("camera_position_error_max").value - cam_mm),
           0.005, 1e-3)  # the table's rounding
    within(f"{name}: keep-out min [m]", abs(card.row("keep_out_min").value - keep_out), 0.005, 5e-4)
