"""The shipped reference robot: generated files, published parameters, URDF == MJCF."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_states
from tolerance import within

from breve.model import ROBOTS_DIR, load_robot
from breve.model import reference_robot as ref


def test_shipped_files_are_the_generator_output(tmp_path):
    written = ref.write_reference_robot(tmp_path)
    for path in written:
        shipped = ROBOTS_DIR / path.name
        assert shipped.read_bytes() == path.read_bytes(), (
            f"{shipped.name} differs from the generator; run `make robot-files` and commit"
        )


def test_mass_properties(ur3):
    within("total mass 15.68 kg", abs(ur3.mass - 15.68), 1e-12, measured=1.8e-15)
    model = ur3.model
    masses = [model.inertias[j].mass for j in range(2, model.njoints)]
    np.testing.assert_allclose(masses, [2.0, 3.42, 1.26, 0.8, 0.8, 0.35], rtol=0, atol=1e-15)
    bus = model.inertias[1]
    assert bus.mass == pytest.approx(7.05, abs=1e-15)
    np.testing.assert_allclose(np.diag(bus.inertia), [7.05 * 0.115**2 / 6] * 3, rtol=1e-14)
    assert abs(bus.inertia[0, 0] - 0.0155) < 1e-4  # the seed-matching compact bus
    np.testing.assert_array_equal(model.gravity.linear, np.zeros(3))


def test_limits_are_the_datasheet(ur3):
    np.testing.assert_array_equal(ur3.effort_limit, [56, 56, 28, 12, 12, 12])
    np.testing.assert_allclose(ur3.velocity_limit, [math.pi] * 3 + [2 * math.pi] * 3, rtol=1e-15)
    np.testing.assert_allclose(ur3.upper_limit, [2 * math.pi] * 6, rtol=1e-15)
    np.testing.assert_allclose(ur3.lower_limit, [-2 * math.pi] * 6, rtol=1e-15)


def _dh_flange_in_arm_base(theta: np.ndarray, dh=ref.UR3_DH) -> np.ndarray:
    """Independent forward kinematics: the product of standard DH transforms (4, 4)."""
    T = np.eye(4)
    for (d, a, alpha), th in zip(dh, theta):
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(alpha), math.sin(alpha)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
    return T


def _mount() -> np.ndarray:
    """Arm base in the bus frame: centre of the +x face, arm z along bus +x (4, 4)."""
    T = np.eye(4)
    T[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]  # Ry(pi/2)
    T[:3, 3] = [ref.BUS_SIDE / 2, 0.0, 0.0]
    return T


def test_flange_pose_matches_published_dh(ur3):
    rng = np.random.default_rng(20)
    data = ur3.create_data()
    worst = 0.0
    mount = _mount()
    for _ in range(50):
        q = pin.neutral(ur3.model)
        q[7:] = rng.uniform(-np.pi, np.pi, 6)
        pin.framesForwardKinematics(ur3.model, data, q)
        worst = max(worst, np.abs(data.oMf[ur3.ee_frame_id].homogeneous - mount @ _dh_flange_in_arm_base(q[7:])).max())
        np.testing.assert_array_equal(data.oMf[ur3.camera_frame_id].homogeneous, data.oMf[ur3.ee_frame_id].homogeneous)
    within("flange pose vs DH product [m]", worst, 1e-14, measured=5.0e-16)


def test_link_coms_match_published_dh_table(ur3):
    """Each link's CoM, mapped back to its DH frame, is UR's published value."""
    data = ur3.create_data()
    q = pin.neutral(ur3.model)
    q[7:] = [0.3, -1.1, 0.7, 0.2, -0.5, 0.9]
    pin.forwardKinematics(ur3.model, data, q)
    worst = 0.0
    mount = _mount()
    for i in range(6):
        com_W = data.oMi[2 + i].act(ur3.model.inertias[2 + i].lever)
        T_dh = mount @ _dh_flange_in_arm_base(q[7 : 8 + i])
        com_dh = np.linalg.solve(T_dh, np.append(com_W, 1.0))[:3]
        worst = max(worst, np.abs(com_dh - ref.UR3_LINK_COM_DH[i]).max())
    within("link CoM in DH frame [m]", worst, 1e-14, measured=1.0e-16)


def test_urdf_and_mjcf_describe_the_same_robot(ur3):
    mj = load_robot(ROBOTS_DIR / "ur3_box.xml", bus_frame="bus", ee_frame="flange", camera_frame="camera")
    assert mj.model.nq == ur3.model.nq and mj.model.nv == ur3.model.nv
    assert mj.mass == pytest.approx(ur3.mass, abs=1e-12)
    np.testing.assert_array_equal(mj.effort_limit, ur3.effort_limit)
    d_u, d_m = ur3.create_data(), mj.create_data()
    worst_M, worst_pose = 0.0, 0.0
    for q, _ in random_states(ur3, seed=21):
        M_u = pin.crba(ur3.model, d_u, q)
        M_m = pin.crba(mj.model, d_m, q)
        worst_M = max(worst_M, np.abs(np.triu(M_u) - np.triu(M_m)).max() / np.abs(M_u).max())
        pin.framesForwardKinematics(ur3.model, d_u, q)
        pin.framesForwardKinematics(mj.model, d_m, q)
        worst_pose = max(
            worst_pose,
            np.abs(d_u.oMf[ur3.camera_frame_id].homogeneous - d_m.oMf[mj.camera_frame_id].homogeneous).max(),
        )
    within("URDF vs MJCF mass matrix", worst_M, 1e-13, measured=4.2e-17)
    within("URDF vs MJCF camera pose", worst_pose, 1e-14, measured=2.2e-16)


# --- the 7-DoF S-R-S variant ur3_7_box -------------------------------------------------------


@pytest.fixture(scope="module")
def ur3_7():
    return load_robot("ur3_7_box")


def test_ur3_7_shares_the_ur3_masses_and_limits(ur3_7):
    assert (ur3_7.nq, ur3_7.nv, ur3_7.n_arm) == (14, 13, 7)
    within("total mass 15.68 kg", abs(ur3_7.mass - 15.68), 1e-12, measured=1.8e-15)
    masses = [ur3_7.model.inertias[j].mass for j in range(2, ur3_7.model.njoints)]
    # The UR3's six link masses, the 2.0 kg shoulder split into two housings.
    assert sorted(masses) == sorted([1.0, 1.0, 3.42, 1.26, 0.8, 0.8, 0.35])
    np.testing.assert_array_equal(ur3_7.effort_limit, [56, 56, 56, 28, 12, 12, 12])
    np.testing.assert_allclose(ur3_7.velocity_limit, [math.pi] * 4 + [2 * math.pi] * 3, rtol=1e-15)


def test_ur3_7_is_spherical_revolute_spherical(ur3_7):
    """Flange pose = mount x product of the S-R-S DH transforms; the shoulder's three axes meet
    in one point and so do the wrist's (the S-R-S layout)."""
    rng = np.random.default_rng(22)
    data = ur3_7.create_data()
    worst, worst_meet = 0.0, 0.0
    for _ in range(50):
        q = pin.neutral(ur3_7.model)
        q[7:] = rng.uniform(-np.pi, np.pi, 7)
        pin.framesForwardKinematics(ur3_7.model, data, q)
        T = _mount() @ _dh_flange_in_arm_base(q[7:], ref.UR3_7_DH)
        worst = max(worst, np.abs(data.oMf[ur3_7.ee_frame_id].homogeneous - T).max())
        # Joint k's axis: the z axis of its body frame (oMi[1 + k]), through the frame origin.
        o = [data.oMi[1 + k].translation for k in range(1, 8)]
        z = [data.oMi[1 + k].rotation[:, 2] for k in range(1, 8)]

        def off_axis(point, k):  # distance from ``point`` to joint k's axis (k 1-based)
            r = point - o[k - 1]
            return np.linalg.norm(r - (r @ z[k - 1]) * z[k - 1])

        # Shoulder: axes 1, 2, 3 through one point (joint 2's origin); wrist: 5, 6, 7 (joint 6's).
        worst_meet = max(worst_meet, off_axis(o[1], 1), off_axis(o[1], 3), off_axis(o[5], 5), off_axis(o[5], 7))
    within("flange pose vs S-R-S DH product [m]", worst, 1e-14, measured=6.9e-16)
    within("shoulder / wrist axes meet in one point [m]", worst_meet, 1e-14, measured=9.5e-17)


def test_ur3_7_urdf_and_mjcf_describe_the_same_robot(ur3_7):
    mj = load_robot(ROBOTS_DIR / "ur3_7_box.xml")
    d_u, d_m = ur3_7.create_data(), mj.create_data()
    worst = 0.0
    for q, _ in random_states(ur3_7, seed=23):
        M_u, M_m = pin.crba(ur3_7.model, d_u, q), pin.crba(mj.model, d_m, q)
        worst = max(worst, np.abs(M_u - M_m).max() / np.abs(M_u).max())
    within("URDF vs MJCF mass matrix (7-DoF)", worst, 1e-13, measured=0.0)
    np.testing.assert_array_equal(mj.velocity_limit, ur3_7.velocity_limit)
