"""Independent oracle: MuJoCo loads the same MJCF; its mass matrix and CoM agree with ours.

MuJoCo's free joint has qpos = [p, quat (w x y z)] and qvel = [v_origin in the *world* frame,
omega in the body frame]; Pinocchio's free flyer has quat (x y z w) and v = [v_B, omega_B] both
in the body frame. So qvel_mj = T v with T = blkdiag(R_WB, I3, I_n), and equal kinetic energy
gives M_pin = T^T M_mj T.
"""

from __future__ import annotations

import mujoco  # test-only dependency, installed by the test extra: a missing one must fail
import numpy as np
import pytest
from conftest import random_states
from tolerance import within

from breve.model import ROBOTS_DIR, load_robot


@pytest.mark.parametrize("name", ["ur3_box", "ur3_7_box"])
def test_mass_matrix_and_com_agree_with_mujoco(name):
    import pinocchio as pin

    path = ROBOTS_DIR / f"{name}.xml"
    robot = load_robot(path, bus_frame="bus", ee_frame="flange", camera_frame="camera")
    mj_model = mujoco.MjModel.from_xml_path(str(path))
    mj_data = mujoco.MjData(mj_model)
    assert mj_model.nq == robot.nq and mj_model.nv == robot.nv
    data = robot.create_data()
    worst_M, worst_com, worst_mass = 0.0, 0.0, 0.0
    for q, _ in random_states(robot, seed=30):
        qpos = np.concatenate([q[:3], [q[6]], q[3:6], q[7:]])  # quaternion to w-first
        mj_data.qpos[:] = qpos
        mujoco.mj_forward(mj_model, mj_data)
        M_mj = np.zeros((mj_model.nv, mj_model.nv))
        mujoco.mj_fullM(mj_model, mj_data, M_mj)
        R_WB = pin.Quaternion(q[3:7]).toRotationMatrix()
        T = np.eye(robot.nv)
        T[:3, :3] = R_WB
        M_pin = pin.crba(robot.model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        worst_M = max(worst_M, np.abs(M_pin - T.T @ M_mj @ T).max() / np.abs(M_pin).max())
        com = pin.centerOfMass(robot.model, data, q)
        worst_com = max(worst_com, np.abs(com - mj_data.subtree_com[0]).max())
    worst_mass = abs(float(mj_model.body_subtreemass[0]) - robot.mass)
    within("MuJoCo vs Pinocchio mass matrix", worst_M, 1e-9, measured=1.5e-15)
    within("MuJoCo vs Pinocchio CoM [m]", worst_com, 1e-9, measured=2.2e-16)
    within("MuJoCo vs Pinocchio mass [kg]", worst_mass, 1e-12, measured=1.8e-15)
