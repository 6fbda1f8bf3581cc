"""Arms as their descriptions ship: joints locked by name (``robot.lock_joints``).

example-robot-data's Panda carries two finger joints (n = 9) and the Unitree Z1 its gripper jaw
(n = 7, the jaw counted as an arm joint). Locked, their bodies stay welded to their parents: the
robot's mass, centre of mass and composite spatial inertia are the full description's at the
locked values, checked against the description loaded by Pinocchio itself.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from breve.dynamics import circumcentroidal
from breve.errors import ModelError
from breve.model import load_robot, robot_from_spec
from breve.model.loader import _example_robot_data_dir
from breve.spec import dump_spec, load_spec
from conftest import SPECS
from tolerance import within

ERD = _example_robot_data_dir()
pytestmark = pytest.mark.skipif(ERD is None, reason="example-robot-data is not installed")
FINGERS = {"panda_finger_joint1": 0.02, "panda_finger_joint2": None}


def _panda():
    return ERD / "panda_description" / "urdf" / "panda.urdf"


def _z1():
    return ERD / "z1_description" / "urdf" / "z1.urdf"


def test_an_arm_with_a_gripper_is_refused_with_the_key_that_locks_it():
    with pytest.raises(ModelError) as err:
        load_robot(_panda())
    msg = str(err.value)
    assert "n = 9 joints" in msg and "panda_finger_joint1" in msg and "robot.lock_joints" in msg


def test_locked_fingers_keep_the_robot_mass_com_and_inertia():
    robot = load_robot(_panda(), lock_joints=FINGERS)
    assert robot.n_arm == 7 and robot.arm_joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    # the description as Pinocchio loads it, free-flying, at the same arm angles and the locked values
    full = pin.buildModelFromUrdf(str(_panda()), pin.JointModelFreeFlyer())
    theta = np.array([0.1, -0.4, 0.2, -1.9, 0.3, 1.5, 0.7])
    q_full = pin.neutral(full)
    for i, name in enumerate(robot.arm_joint_names):
        q_full[full.joints[full.getJointId(name)].idx_q] = theta[i]
    q_full[full.joints[full.getJointId("panda_finger_joint1")].idx_q] = 0.02
    q = robot.q_nominal.copy()
    q[7:] = theta
    q[:7] = q_full[:7]
    within("total mass, locked vs full [kg]", abs(robot.mass - sum(Y.mass for Y in full.inertias)), 1e-12, 0.0)
    c_full = pin.centerOfMass(full, full.createData(), q_full)
    c = pin.centerOfMass(robot.model, robot.create_data(), q)
    within("CoM, locked vs full [m]", np.abs(c - c_full).max(), 1e-12, 0.0)
    # the composite spatial inertia of the whole robot about the free-flyer (mass matrix's base block)
    M_full = pin.crba(full, full.createData(), q_full)[:6, :6]
    M = pin.crba(robot.model, robot.create_data(), q)[:6, :6]
    within("base block of M, locked vs full (relative)", np.abs(M - M_full).max() / np.abs(M_full).max(), 1e-12,
           6.4e-18)


def test_the_z1_jaw_locked_leaves_a_six_joint_arm():
    with pytest.raises(ModelError):
        load_robot(_z1(), lock_joints={"jointgripper": 0.0})  # names are exact: the message lists them
    robot = load_robot(_z1(), lock_joints={"jointGripper": None})
    assert robot.n_arm == 6 and "jointGripper" not in robot.arm_joint_names


def test_the_spec_key_loads_through_every_command_and_stays_out_of_a_spec_that_does_not_use_it():
    spec = load_spec({}, [f"robot.model={_panda()}", "robot.lock_joints={panda_finger_joint1: 0.02, "
                                                     "panda_finger_joint2: null}"])
    assert spec.robot.lock_joints == FINGERS
    assert robot_from_spec(spec.robot).n_arm == 7
    assert "lock_joints" in dump_spec(spec) and "lock_joints" not in dump_spec(load_spec({}))


def test_breve_robot_takes_the_key(capsys):
    from breve.cli import main

    assert main(["robot", str(_panda()), "--set", "robot.lock_joints={panda_finger_joint1: 0, "
                 "panda_finger_joint2: 0}", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["nv"] == 6 + 7 and [j["name"] for j in out["joints"]] == [f"panda_joint{i}" for i in range(1, 8)]


def _kinova():
    return ERD / "kinova_description" / "robots" / "kinova.urdf"


def test_continuous_joints_load_as_revolute_joints_without_a_range():
    """Kinova's Jaco (j2s6s200): joints 1, 4 and 6 are URDF continuous joints, which Pinocchio
    models with two coordinates (cos, sin). They load as one-angle revolute joints with an
    infinite range (URDF ignores a continuous joint's lower/upper); the kinematics is Pinocchio's
    own continuous model's, at the same angles, to round-off."""
    robot = load_robot(_kinova())
    assert robot.n_arm == 6
    continuous = [0, 3, 5]
    assert np.all(np.isinf(robot.lower_limit[continuous])) and np.all(np.isinf(robot.upper_limit[continuous]))
    assert np.all(np.isfinite(robot.lower_limit[[1, 2, 4]]))
    ref = pin.buildModelFromUrdf(str(_kinova()), pin.JointModelFreeFlyer())
    theta = np.array([2.9, 1.9, 2.4, -2.2, 1.1, 3.6])  # 3.6 rad: past pi on a continuous joint
    q = robot.q_nominal.copy()
    q[7:] = theta
    q_ref = pin.neutral(ref)
    for i, name in enumerate(robot.arm_joint_names):
        j = ref.joints[ref.getJointId(name)]
        if j.nq == 2:
            q_ref[j.idx_q:j.idx_q + 2] = np.cos(theta[i]), np.sin(theta[i])
        else:
            q_ref[j.idx_q] = theta[i]
    data, data_ref = robot.create_data(), ref.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    pin.framesForwardKinematics(ref, data_ref, q_ref)
    fid = ref.getFrameId(robot.ee_frame)
    within("end-effector pose, revolute vs Pinocchio's continuous model",
           np.abs(data.oMf[robot.ee_frame_id].homogeneous - data_ref.oMf[fid].homogeneous).max(), 1e-12, 0.0)


def test_a_bus_from_the_spec_carries_a_bare_arm():
    """``robot.bus``: the Z1 (jaw locked) on a 12 kg, 0.25 m box, arm on its +x face: the bus
    adds exactly its mass and its box inertia about its centre, the bus frame is the box's
    centre; a shipped robot that carries its own bus refuses a second one."""
    bare = load_robot(_z1(), lock_joints={"jointGripper": None})
    spec = load_spec({}, [f"robot.model={_z1()}", "robot.lock_joints={jointGripper: null}",
                          "robot.bus={mass: 12.0, size: [0.25, 0.25, 0.25], mount: side}"])
    robot = robot_from_spec(spec.robot)
    within("mass with the bus - without - 12 kg", abs(robot.mass - bare.mass - 12.0), 1e-12, 0.0)
    assert robot.bus_frame == "bus" and robot.n_arm == 6
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, robot.q_nominal)
    assert np.allclose(data.oMf[robot.bus_frame_id].translation, 0.0, atol=1e-15)
    again = load_spec(__import__("yaml").safe_load(dump_spec(spec)))  # the dump round-trips the bus
    assert again.robot.bus == spec.robot.bus and again.robot.bus.mount == "side"
    assert load_spec({}).robot.bus is None and "mount" not in dump_spec(load_spec({}))
    with pytest.raises(ModelError, match="carries its bus"):
        robot_from_spec(load_spec({}, ["robot.bus={mass: 12.0, size: [0.25, 0.25, 0.25]}"]).robot)


#: The Unitree Z1 (jaw locked, camera along the gripper's x) on the top face of a 20 kg, 0.3 m bus.
Z1_ON_TOP = ["robot.lock_joints={jointGripper: null}", "robot.camera_axis=+x", "guidance.camera.standoff=0.55"]


def test_an_arm_mounted_off_centre_starts_inside_its_ranges_where_the_centre_has_no_start():
    """``robot.bus.mount_offset``: at the top face's centre the Z1's camera would sit on its own
    first joint's axis, and the pose it must take (0.55 m from the CoM along the pointing axis)
    needs joint4 at -2.43 rad, past its 1.52 rad stop: refused, naming the joint. Mounted 0.14 m
    off centre it starts inside every range, well conditioned (s_min_J 0.0776). An offset off the
    face is refused by the spec, naming the key."""
    from breve.errors import SpecError
    from breve.guidance import MissionGuidance
    from breve.inspection import load_target
    from breve.sim.initial import initial_state

    def start(offset):
        spec = load_spec(SPECS / "inspection.yaml", [f"robot.model={_z1()}", *Z1_ON_TOP,
                         "robot.bus={mass: 20.0, size: [0.3, 0.3, 0.3], mount: top, mount_offset: " + offset + "}"])
        robot = robot_from_spec(spec.robot)
        ref = MissionGuidance(load_target(spec.target), spec.guidance).start()
        return robot, initial_state(robot, ref, spec.guidance.camera.standoff)[0]

    with pytest.raises(SpecError, match="joint4 at -2.43"):
        start("[0, 0, 0]")
    robot, q = start("[0.14, 0, 0]")
    assert np.all((q[7:] >= robot.lower_limit) & (q[7:] <= robot.upper_limit))
    s_min_J = circumcentroidal(robot, q, np.zeros(robot.nv)).s_min_J
    within("Z1 off centre: s_min_J at the start - 0.0776", abs(s_min_J - 0.0776), 1e-3, 3.0e-6)
    with pytest.raises(SpecError, match=r"robot.bus.*must lie on the top face"):
        load_spec({}, ["robot.bus={mass: 20.0, size: [0.3, 0.3, 0.3], mount: top, mount_offset: [0.2, 0, 0]}"])


@pytest.mark.parametrize("axis, column, sign", [("+x", 0, 1.0), ("-x", 0, -1.0), ("+y", 1, 1.0), ("-y", 1, -1.0),
                                                ("-z", 2, -1.0)])
def test_the_camera_looks_along_the_axis_the_spec_names(axis, column, sign):
    """``robot.camera_axis``: the camera frame becomes ``<frame>_optical`` at the same point, its +z
    the named axis of the frame (a gripper that points along its x, as the Z1's)."""
    plain = load_robot(_z1(), lock_joints={"jointGripper": None})
    turned = load_robot(_z1(), lock_joints={"jointGripper": None}, camera_axis=axis)
    assert turned.camera_frame == f"{plain.camera_frame}_optical"
    q = plain.q_nominal.copy()
    q[7:] = [0.3, 1.1, -0.8, 0.4, -0.2, 0.9]
    a, b = plain.create_data(), turned.create_data()
    pin.framesForwardKinematics(plain.model, a, q)
    pin.framesForwardKinematics(turned.model, b, q)
    M, N = a.oMf[plain.camera_frame_id], b.oMf[turned.camera_frame_id]
    within(f"{axis}: optical z - the frame's axis", np.abs(N.rotation[:, 2] - sign * M.rotation[:, column]).max(),
           1e-15, 0.0)
    assert np.array_equal(N.translation, M.translation) and abs(np.linalg.det(N.rotation) - 1.0) < 1e-15


def test_the_z1_on_its_own_base_is_refused_at_its_singular_start(capsys):
    """example-robot-data's Z1 as it ships (its base link the bus, jaw locked, camera along the
    gripper's x): every pose 0.3 m from the CoM along the pointing axis puts the camera on its
    first joint's axis, s_min_J 1.17e-4 (it flew to divergence at step 4849 at the shipped gains
    and at 5337 at the automatic ones); check and run refuse it before the run, exit 2, naming the
    standoff and the mount."""
    from breve.cli import EXIT_BAD_INPUT, main

    code = main(["check", str(SPECS / "inspection.yaml"), "-q", "--set", f"robot.model={_z1()}",
                 "--set", "robot.lock_joints={jointGripper: null}", "--set", "robot.camera_axis=+x",
                 "--set", "guidance.camera.standoff=0.3"])
    err = " ".join(capsys.readouterr().err.split())
    assert code == EXIT_BAD_INPUT, err
    assert "[guidance.camera.standoff]: the arm starts at a singularity: s_min_J = 0.000117" in err, err
    assert "robot.bus.mount_offset" in err
