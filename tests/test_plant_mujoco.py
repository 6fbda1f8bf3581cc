"""The MuJoCo backend of the multibody plant (``plant.backend: mujoco``) against Pinocchio's.

Bounds were set with mujoco 4.0.1 (``within(..., measured=...)``). MuJoCo before 4 (3.2.7 to
3.5.0 were run) integrates the free joint's attitude to second order only in its RK4, so the
one-period bounds have a looser branch for it, with the value measured on 3.5.0.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import mujoco  # test-only dependency, installed by the test extra: a missing one must fail
import numpy as np
import pinocchio as pin
import pytest
from conftest import SPECS, random_states
from tolerance import within

import breve
from breve.control.digital import ActuatorCommand
from breve.errors import DivergenceError, SpecError
from breve.hardware.allocation import BusCommand
from breve.hardware.layout import bus_hardware
from breve.hardware.plant import BusPlant
from breve.model import ROBOTS_DIR, load_robot
from breve.runlog import open_run
from breve.sim.loop import Divergence
from breve.sim.plants import make_plant
from breve.sim.plants.multibody import PinocchioPlant
from breve.sim.plants.mujoco_backend import MujocoPlant
from breve.spec import load_spec

MUJOCO_4 = int(mujoco.__version__.split(".")[0]) >= 4
DT = 0.03  # the inspection mission's control period
H = 0.015  # its default plant step (two per period)


@pytest.fixture(scope="module")
def ur3():
    return load_robot("ur3_box")  # built from ur3_box.urdf: the plant finds ur3_box.xml beside it


@pytest.fixture(scope="module")
def mj_rk4(ur3):
    return MujocoPlant(ur3, H, "rk4")


def _moving_state(robot, omega=(0.5, -0.8, 1.0)):
    """Bus turned, translating and tumbling; arm moving; every actuator commanded."""
    q = robot.q_nominal.copy()
    q[:3] = [0.2, -0.1, 0.3]
    quat = np.array([0.2, 0.1, -0.3, 0.9])
    q[3:7] = quat / np.linalg.norm(quat)
    v = np.zeros(robot.nv)
    v[:3] = [0.1, 0.0, 0.05]
    v[3:6] = omega
    v[6:] = 0.3 * np.cos(np.arange(robot.n_arm))
    tau = np.zeros(robot.nv)
    tau[:3] = [1.5, -0.7, 0.4]
    tau[3:6] = [0.02, -0.03, 0.01]
    tau[6:] = 0.2 * np.sin(1.0 + np.arange(robot.n_arm))
    return q, v, tau


def _state_error(robot, a, b) -> tuple[float, float]:
    """max |q_a (-) q_b| on the group and max |v_a - v_b|."""
    return float(np.abs(pin.difference(robot.model, a.q, b.q)).max()), float(np.abs(a.v - b.v).max())


# -- 1. conventions ---------------------------------------------------------------------------


def test_acceleration_and_camera_match_pinocchio(ur3, mj_rk4):
    """MuJoCo's qacc, mapped to Pinocchio's convention, is ABA; its camera site is the camera frame."""
    data = ur3.create_data()
    rng = np.random.default_rng(41)
    site = mujoco.mj_name2id(mj_rk4.model, mujoco.mjtObj.mjOBJ_SITE, ur3.camera_frame)
    worst_a = worst_cam = 0.0
    for q, v in random_states(ur3, seed=41, n=20):
        tau = rng.standard_normal(ur3.nv)
        a_pin = pin.aba(ur3.model, data, q, v, tau)
        a_mj = mj_rk4.acceleration(q, v, tau)  # mj_forward at (q, v) under ctrl = tau
        worst_a = max(worst_a, np.abs(a_mj - a_pin).max() / np.abs(a_pin).max())
        pin.framesForwardKinematics(ur3.model, data, q)
        p_cam = data.oMf[ur3.camera_frame_id].translation
        worst_cam = max(worst_cam, np.abs(mj_rk4.data.site_xpos[site] - p_cam).max())
    within("MuJoCo qacc vs pin.aba (relative)", worst_a, 1e-10, measured=1.4e-13)
    within("MuJoCo camera site vs Pinocchio camera frame [m]", worst_cam, 1e-12, measured=0.0)


def test_actuators_do_not_clip(mj_rk4):
    m = mj_rk4.model
    assert m.nu == 12 and not m.actuator_ctrllimited.any() and not m.actuator_forcelimited.any()
    assert not m.jnt_actfrclimited.any()  # the file's actuatorfrcrange would clip the joint drives
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert not m.opt.gravity.any()


# -- 2. one control period --------------------------------------------------------------------


def test_one_period_agrees_with_pinocchio(ur3, mj_rk4):
    q, v, tau = _moving_state(ur3)
    mj = mj_rk4.run(q, v, tau, DT)
    pn = PinocchioPlant(ur3, H, "rk4").run(q, v, tau, DT)
    assert mj.substeps == pn.substeps == 2 and mj.limit_stopped == 0
    dq, dv = _state_error(ur3, mj, pn)
    if MUJOCO_4:
        within("one period, MuJoCo rk4 vs Pinocchio rk4: q", dq, 1e-8, measured=1.3e-10)
        within("one period, MuJoCo rk4 vs Pinocchio rk4: v [m/s, rad/s]", dv, 1e-8, measured=2.2e-10)
    else:
        within("one period, MuJoCo 3 rk4 vs Pinocchio rk4: q", dq, 5e-5, measured=5.4e-6)
        within("one period, MuJoCo 3 rk4 vs Pinocchio rk4: v [m/s, rad/s]", dv, 1e-5, measured=5.5e-7)


def test_thrust_stays_in_the_bus_frame(ur3, mj_rk4):
    """A tumbling bus under a constant bus-frame thrust: MuJoCo follows Pinocchio; the same force
    held constant in the world frame (raw qfrc_applied) does not."""
    q, v, _ = _moving_state(ur3, omega=(1.5, -2.0, 2.5))
    v[6:] = 0.0
    tau = np.zeros(ur3.nv)
    tau[:3] = [2.0, -1.0, 1.5]
    T = 0.3
    mj = mj_rk4.run(q, v, tau, T)
    pn = PinocchioPlant(ur3, H, "rk4").run(q, v, tau, T)
    dq, dv = _state_error(ur3, mj, pn)

    # Negative control: the force frozen in the world frame at the start.
    m, d = mj_rk4.model, mujoco.MjData(mj_rk4.model)
    R0 = pin.Quaternion(q[3:7]).toRotationMatrix()
    d.qpos[:] = np.concatenate([q[:3], [q[6]], q[3:6], q[7:]])
    d.qvel[:] = np.concatenate([R0 @ v[:3], v[3:]])
    d.qfrc_applied[:3] = R0 @ tau[:3]
    mujoco.mj_step(m, d, nstep=int(round(T / H)))
    R1 = np.zeros(9)
    mujoco.mju_quat2Mat(R1, d.qpos[3:7])
    v_world_held = np.concatenate([R1.reshape(3, 3).T @ d.qvel[:3], d.qvel[3:]])
    miss = float(np.abs(v_world_held - pn.v).max())

    if MUJOCO_4:
        within("bus-frame thrust, tumbling bus, 0.3 s: q", dq, 2e-7, measured=1.3e-8)
        within("bus-frame thrust, tumbling bus, 0.3 s: v", dv, 2e-7, measured=1.7e-8)
    else:
        within("bus-frame thrust (MuJoCo 3), tumbling bus, 0.3 s: q", dq, 5e-4, measured=6.1e-5)
        within("bus-frame thrust (MuJoCo 3), tumbling bus, 0.3 s: v", dv, 1e-4, measured=8.2e-6)
    # measured 7.2e-2 (m/s): the test tells a bus-fixed thrust from a world-fixed one
    assert miss > 1e-2, f"a world-held force should miss by far more than the bounds, missed {miss:.1e}"


# -- 3. a smooth mission ------------------------------------------------------------------------

MISSION = ["simulation.duration=10", "simulation.termination=duration", "inspection.enabled=false",
           "metrics.window_start=0"]


def _on_both_backends(tmp_path, spec: str):
    """The 10 s ``MISSION`` of ``spec`` flown on each backend: their run readers (Pinocchio, MuJoCo)."""
    runs = {}
    for backend in ("pinocchio", "mujoco"):
        result = breve.run(SPECS / spec, out=tmp_path / backend, overrides=[*MISSION, f"plant.backend={backend}"])
        assert result.status == "complete"
        runs[backend] = open_run(tmp_path / backend)
    return runs["pinocchio"], runs["mujoco"]


def test_backends_agree_over_a_mission(tmp_path):
    pn, mj = _on_both_backends(tmp_path, "inspection_ideal.yaml")
    assert mj.manifest["plant"]["backend"] == "mujoco"
    assert mj.manifest["plant"]["integrator"] == "rk4"  # the default when plant.integrator is null
    assert mj.n_steps == pn.n_steps == int(round(10 / DT))
    d_pe = np.abs(mj.signal("pe_err") - pn.signal("pe_err")).max()
    d_v = np.abs(mj.signal("v") - pn.signal("v")).max()
    d_q = np.abs(mj.signal("q") - pn.signal("q")).max()
    # camera position error: 3.3e-11 m on mujoco 3.5
    within("10 s mission, camera position error, MuJoCo vs Pinocchio [m]", d_pe, 1e-9, measured=2.0e-11)
    if MUJOCO_4:
        within("10 s mission, v, MuJoCo vs Pinocchio", d_v, 1e-10, measured=9.6e-13)
        within("10 s mission, q, MuJoCo vs Pinocchio", d_q, 1e-9, measured=2.3e-11)
    else:
        within("10 s mission, v, MuJoCo 3 vs Pinocchio", d_v, 1e-8, measured=6.2e-10)
        within("10 s mission, q, MuJoCo 3 vs Pinocchio", d_q, 2e-8, measured=1.2e-9)


# -- 4. divergence ------------------------------------------------------------------------------


def test_bad_state_raises_instead_of_a_silent_reset(ur3, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs warnings to ./MUJOCO_LOG.TXT: the plant must not
    plant = MujocoPlant(ur3, H, "rk4")
    q, v, tau = _moving_state(ur3)
    huge = tau.copy()
    huge[8] = 1e9  # elbow: a command MuJoCo takes, an acceleration past its 1e10
    with pytest.raises(DivergenceError, match="auto-reset") as exc:
        plant.run(q, v, huge, DT)
    assert "mjWARN_BADQACC" in str(exc.value) and "t = 0.0000 s" in str(exc.value)
    assert exc.value.info.field == "mujoco"
    huge[8] = 1e12  # a command past 1e10: MuJoCo would zero it and carry on
    with pytest.raises(DivergenceError, match="mjWARN_BADCTRL"):
        plant.run(q, v, huge, DT)
    nan_v = v.copy()
    nan_v[4] = np.nan
    with pytest.raises(DivergenceError, match="mjWARN_BADQVEL"):
        plant.run(q, nan_v, tau, DT)
    step = plant.run(q, v, tau, DT)  # still usable, and not reset to qpos0
    assert np.isfinite(step.q).all() and abs(step.q[0] - q[0]) < 0.01
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_divergence_ends_the_run_as_diverged(tmp_path, monkeypatch):
    run = MujocoPlant.run

    def blow_up_at_step_5(self, q, v, tau, duration):
        self.calls = getattr(self, "calls", 0) + 1
        if self.calls > 5:
            tau = np.full_like(tau, np.nan)
        return run(self, q, v, tau, duration)

    monkeypatch.setattr(MujocoPlant, "run", blow_up_at_step_5)
    result = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "run",
                       overrides=[*MISSION, "simulation.duration=1", "plant.backend=mujoco"])
    assert result.status == "diverged"
    reader = open_run(tmp_path / "run")
    assert reader.status == "diverged"
    assert reader.error["field"] == "mujoco" and reader.error["step"] == 5
    if "detail" in {f.name for f in dataclasses.fields(Divergence)}:
        assert "auto-reset" in reader.error["message"] and "mjWARN_BADCTRL" in reader.error["message"]
    assert reader.n_steps == 5  # steps 0-4 logged; nothing non-finite reached the log


# -- 5. joint position limits -------------------------------------------------------------------


def test_joint_limits_hold_on_both_backends(tmp_path):
    """Elbow range narrowed to [-0.2, 0.3] rad and driven outward by 1 N m from rest for 3 s."""
    text = (ROBOTS_DIR / "ur3_box.xml").read_text()
    old = '<joint name="elbow_joint" type="hinge" axis="0 0 1" range="-6.283185307179586 6.283185307179586"'
    assert old in text
    path = tmp_path / "ur3_narrow_elbow.xml"
    path.write_text(text.replace(old, '<joint name="elbow_joint" type="hinge" axis="0 0 1" range="-0.2 0.3"'))
    robot = load_robot(path)
    i = robot.arm_joint_names.index("elbow_joint")
    assert robot.upper_limit[i] == 0.3
    tau = np.zeros(robot.nv)
    tau[6 + i] = 1.0
    result = {}
    for plant in (PinocchioPlant(robot, H, "rk4"), MujocoPlant(robot, H, "rk4")):
        q, v = robot.q_nominal.copy(), np.zeros(robot.nv)
        worst, stops = -math.inf, 0
        for _ in range(100):
            step = plant.run(q, v, tau, DT)
            q, v = step.q, step.v
            worst = max(worst, q[7 + i] - robot.upper_limit[i])
            stops += step.limit_stopped
            assert q[7 + i] >= robot.lower_limit[i]
        result[plant.backend] = worst, q[7 + i] - robot.upper_limit[i], stops
    worst, final, stops = result["pinocchio"]
    within("Pinocchio hard stop: elbow past its range [rad]", max(worst, 0.0), 1e-12, measured=0.0)
    assert stops > 0  # measured 195 (stop events per plant step)
    worst, final, stops = result["mujoco"]
    # MuJoCo's soft limit (solref 0.02 s, raised to 2 h = 0.03 s at this step): overshoot on impact,
    # then a steady penetration under the held torque.
    within("MuJoCo soft limit: elbow overshoot past its range [rad]", worst, 0.12, measured=8.5e-2)
    within("MuJoCo soft limit: elbow steady penetration after 3 s [rad]", final, 6e-3, measured=3.7e-3)
    assert stops > 0  # measured 98 (periods ending past the range)


# -- 6. the bus hardware: rotor bodies, motors, pulses -------------------------------------------


@pytest.fixture(scope="module")
def hw():
    return bus_hardware(load_spec(SPECS / "inspection.yaml").bus)   # the reference thrusters and wheels


def _hardware_held(nv, on_time, motor, tau_arm):
    """What the digital controller holds on the bus hardware: on-times, motor torques, arm torques."""
    tau = np.zeros(nv)
    tau[6:] = tau_arm
    off = np.zeros(3, dtype=bool)
    z6 = np.zeros(6)
    bus = BusCommand(on_time, motor, np.zeros(3), np.zeros(3), z6, z6, 0.0, 0.0)
    return SimpleNamespace(held=ActuatorCommand(tau, tau.copy(), np.zeros(nv - 3), off, off,
                                                np.zeros(nv - 6, dtype=bool), np.zeros(nv - 6, dtype=bool), bus))


def test_the_rotors_are_bodies_on_hinges_with_their_motors(ur3, hw):
    """Three rotor hinges and three motors on top of the robot's joints and actuators; the bus body
    gives up exactly the rotors' mass and transverse inertia, so the robot's mass and CoM are the
    same (the construction's acceleration check against the gyrostat's ABA passed too)."""
    plant = MujocoPlant(ur3, H, "rk4", hardware=hw)
    m = plant.model
    assert (m.nq, m.nv, m.nu) == (ur3.nq + 3, ur3.nv + 3, ur3.nv + 3)
    rotors = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"breve_rotor_{j}") for j in range(3)]
    assert all(m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in rotors)
    within("rotor hinge axes vs the wheels' [-]", np.abs(np.array([m.jnt_axis[j] for j in rotors]).T - hw.axis_B).max(),
           1e-12, measured=0.0)
    plain = MujocoPlant(ur3, H, "rk4").model
    within("total mass with rotors vs without [kg]", abs(m.body_subtreemass[1] - plain.body_subtreemass[1]), 1e-12,
           measured=0.0)


def test_backends_agree_with_wheels_and_pulses_over_10_s(ur3, hw):
    """The same 333 periods of random centred pulses (12 thrusters, 30 % firing), wheel motor torques
    over their whole range and an arm held by a PD to its pose, on a tumbling bus with spinning
    wheels: Pinocchio's gyrostat (wheel momentum as a state) against MuJoCo's rotor bodies."""
    rng = np.random.default_rng(3)
    n = int(round(10 / DT))
    on = np.where(rng.random((n, 12)) < 0.3, rng.uniform(0.0, DT, (n, 12)), 0.0)
    motor = rng.uniform(-1.0, 1.0, (n, 3)) * hw.max_torque
    runs = {}
    for plant in (PinocchioPlant(ur3, H, "rk4"), MujocoPlant(ur3, H, "rk4", hardware=hw)):
        plant.bus = BusPlant(hw, hw.capacity / 4)
        q, v = ur3.q_nominal.copy(), np.zeros(ur3.nv)
        v[3:6] = [0.1, -0.05, 0.08]
        v[6:] = 0.02
        substeps = 0
        for k in range(n):
            tau_arm = -0.05 * (q[7:] - ur3.q_nominal[7:]) - 0.005 * v[6:]   # stable at dt on the wrist
            rec = plant.advance(q, v, None, _hardware_held(ur3.nv, on[k], motor[k], tau_arm), DT)
            q, v = rec.q, rec.v
            substeps += rec.substeps
        runs[plant.backend] = q, v, rec.wheels, substeps
    (q_p, v_p, h_p, n_p), (q_m, v_m, h_m, n_m) = runs["pinocchio"], runs["mujoco"]
    assert n_p == n_m > 2 * n   # every pulse edge a step boundary on both
    within("10 s of pulses and wheels, MuJoCo vs Pinocchio: q", np.abs(pin.difference(ur3.model, q_p, q_m)).max(),
           1e-9, measured=6.0e-12)
    within("10 s of pulses and wheels, MuJoCo vs Pinocchio: v", np.abs(v_p - v_m).max(), 1e-9, measured=8.4e-13)
    within("10 s of pulses and wheels, MuJoCo vs Pinocchio: wheel momenta [N m s]", np.abs(h_p - h_m).max(),
           1e-12, measured=3.6e-17)
    assert np.abs(h_p - hw.capacity / 4).max() > 1e-4   # the motors moved the wheels (measured 1.9e-3)


@pytest.mark.parametrize("backend", ["pinocchio", "mujoco"])
def test_a_wheel_at_its_speed_limit_gives_no_more_torque_that_way(ur3, hw, backend):
    """Wheel 0 at +6000 rpm (its limit) on a bus at rest: a positive motor torque is withheld (its
    speed stays), a negative one slows it; wheel 1, inside its range, takes its torque."""
    plant = PinocchioPlant(ur3, H, "rk4") if backend == "pinocchio" else MujocoPlant(ur3, H, "rk4", hardware=hw)
    h0 = np.array([hw.capacity[0], 0.0, 0.0])
    for sign in (1.0, -1.0):
        plant.bus = BusPlant(hw, h0)
        motor = np.array([sign, 1.0, 0.0]) * hw.max_torque
        rec = plant.advance(ur3.q_nominal.copy(), np.zeros(ur3.nv), None,
                            _hardware_held(ur3.nv, np.zeros(12), motor, np.zeros(ur3.n_arm)), DT)
        gained = rec.wheels - h0
        if sign > 0:
            within(f"{backend}: wheel at +limit pushed outward, momentum gained [N m s]", abs(gained[0]), 1e-15,
                   measured=0.0)
        else:
            within(f"{backend}: wheel at +limit slowed by -m_max over dt [N m s]",
                   abs(gained[0] + hw.max_torque[0] * DT), 1e-15, measured=1.7e-18)
        within(f"{backend}: wheel in range takes m_max dt [N m s]", abs(gained[1] - hw.max_torque[1] * DT), 1e-15,
               measured=1.7e-18)


def test_hardware_mission_agrees_on_both_backends(tmp_path):
    """The reference mission on its bus hardware for 10 s, closed loop: allocation, modulation and
    momentum dumping decide on each backend's own state, and the pulses stay the same."""
    pn, mj = _on_both_backends(tmp_path, "inspection.yaml")
    assert mj.manifest["plant"]["backend"] == "mujoco" and mj.n_steps == pn.n_steps
    assert pn.signal("thruster_on_time").max() > 0.0   # the thrusters fired
    for name, bound, measured in (("pe_err", 1e-10, 1.6e-13), ("wheel_momentum", 1e-11, 3.2e-14),
                                  ("thruster_on_time", 1e-9, 1.5e-12)):
        d = np.abs(mj.signal(name) - pn.signal(name)).max()
        within(f"10 s hardware mission, {name}, MuJoCo vs Pinocchio", d, bound, measured=measured)


# -- 7. robots without an MJCF, mujoco missing ----------------------------------------------------


def test_robot_without_mjcf_is_a_spec_error(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(SpecError, match="needs an MJCF") as exc:
        breve.run(SPECS / "inspection_ideal.yaml", out=out,
                  overrides=[*MISSION, "robot.model=ur5_box", "plant.backend=mujoco"])
    assert exc.value.key == "plant.backend"
    assert "plant.backend: pinocchio" in str(exc.value)
    assert not out.exists()


def test_missing_mujoco_is_a_spec_error(ur3, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "mujoco", None)  # import mujoco -> ImportError
    with pytest.raises(SpecError, match=r"breve\[mujoco\]") as exc:
        MujocoPlant(ur3, H, "rk4")
    assert exc.value.key == "plant.backend"


def test_make_plant_mujoco_default_integrator(ur3):
    from breve.spec import load_spec

    spec = load_spec(SPECS / "inspection_ideal.yaml", ["plant.backend=mujoco"])  # no wheel state on MuJoCo yet
    plant = make_plant(spec, ur3, None)
    assert (plant.name, plant.backend, plant.integrator_name, plant.h) == ("multibody", "mujoco", "rk4", H)
    with pytest.raises(ValueError, match="integrator"):
        MujocoPlant(ur3, H, "rk5")


def test_mjcf_source_is_used_directly(tmp_path):
    robot = load_robot(ROBOTS_DIR / "ur3_box.xml", bus_frame="bus", ee_frame="flange", camera_frame="camera")
    plant = MujocoPlant(robot, H, "euler")
    assert plant.path == Path(ROBOTS_DIR / "ur3_box.xml")


def test_an_mjcf_that_is_not_the_robot_is_refused(tmp_path):
    """The sibling MJCF of a URDF robot is checked against it (here: wrist_3 0.1 kg heavier)."""
    import shutil

    shutil.copy(ROBOTS_DIR / "ur3_box.urdf", tmp_path / "ur3_box.urdf")
    text = (ROBOTS_DIR / "ur3_box.xml").read_text()
    old = '<inertial pos="0 0 0.0619" mass="0.35"'
    assert old in text
    (tmp_path / "ur3_box.xml").write_text(text.replace(old, '<inertial pos="0 0 0.0619" mass="0.45"'))
    robot = load_robot(tmp_path / "ur3_box.urdf")
    with pytest.raises(SpecError, match="is not the robot") as exc:
        MujocoPlant(robot, H, "rk4")
    assert exc.value.key == "plant.backend"
