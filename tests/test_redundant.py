"""Redundant arms (n = 7): the null-space basis along a trajectory, the posture term's task
invariance, and the 7-DoF reference robot flying the reference mission to its gates.

The dynamics of n = 7 (Gamma and Gamma_dot against finite differences, block-diagonality,
passivity, ABA, MuJoCo's mass matrix) run in test_circumcentroidal.py, test_reconstruction.py
and test_mujoco_oracle.py, parametrized over the robots.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_states
from ideal_bus import failed_besides_the_wheels
from tolerance import within

import breve
from breve.control.coordinated import CoordinatedController
from breve.dynamics import circumcentroidal, generalized_forces
from breve.errors import SpecError
from breve.guidance import MissionGuidance
from breve.inspection import load_target
from breve.model import load_robot
from breve.runlog import open_run
from breve.sim.loop import StabilityWarning
from breve.spec import load_spec

SPECS = Path(__file__).resolve().parents[1] / "specs"
ELBOW, WRIST = 3, 5  # ur3_7_box arm indices: elbow and wrist pitch (straight = singular)


@pytest.fixture(scope="module")
def ur3_7():
    return load_robot("ur3_7_box")


def _basis_rotations(robot, path_q: list[np.ndarray], freeze_floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-step angle between consecutive null bases [deg] and s_min_J along a path of states,
    the basis carried from step to step as the mission loop does."""
    held, angles, s_min = None, [], []
    v = np.zeros(robot.nv)
    for q in path_q:
        d = circumcentroidal(robot, q, v, None, held, freeze_floor)
        if held is not None:
            angles.append(np.degrees(np.arccos(np.clip(d.Z[:, 0] @ held[:, 0], -1.0, 1.0))))
            s_min.append(d.s_min_J)
        held = d.Z
    return np.array(angles), np.array(s_min)


def _path(robot, elbow: np.ndarray, wrist: np.ndarray) -> list[np.ndarray]:
    q0 = robot.q_nominal.copy()
    q0[3:7] = [0.0, 0.0, 0.0, 1.0]
    out = []
    for a, b in zip(elbow, wrist):
        q = q0.copy()
        q[7 + ELBOW], q[7 + WRIST] = a, b
        out.append(q)
    return out


def test_basis_is_continuous_through_an_elbow_singularity(ur3_7):
    """Straightening the elbow through 0 (s_min_J -> 0): the oriented kernel's direction would
    flip there (the cofactor vector passes through zero); carried along the path it turns by
    under a degree per step (steps of 1.8 mrad), no freeze needed."""
    s = np.linspace(-1.0, 1.0, 2001)
    angles, s_min = _basis_rotations(ur3_7, _path(ur3_7, 1.8 * s, np.full_like(s, 1.3)), 0.0)
    assert s_min.min() < 1e-3  # the path does pass the singularity
    within("largest basis rotation per step [deg]", angles.max(), 2.0, measured=0.66)


def test_basis_freeze_near_a_double_singularity(ur3_7):
    """Elbow and wrist straight together (a codimension-2 singularity) missed by 1 mrad: the
    kernel swings up to 82 degrees in one step (the seed saw 69 at sigma_6 ~ 1e-3). Frozen below
    s_min_J 0.025 the basis holds still and makes one jump of 13 degrees when it is released."""
    s = np.linspace(-1.0, 1.0, 2000)
    path = _path(ur3_7, s, 0.7 * (s + 0.001))
    free, _ = _basis_rotations(ur3_7, path, 0.0)
    frozen, s_min = _basis_rotations(ur3_7, path, 0.025)
    assert free.max() > 45.0, f"the unfrozen kernel should swing near the singularity: {free.max():.1f} deg"
    jumps = frozen > 1.0
    assert jumps.sum() == 1, f"{jumps.sum()} steps turned the frozen basis by more than 1 degree"
    within("frozen basis: largest rotation per step elsewhere [deg]", frozen[~jumps].max(), 0.5, measured=0.03)
    within("frozen basis: the one jump at release [deg]", frozen[jumps][0], 30.0, measured=13.0)
    assert np.all(frozen[s_min < 0.025] == 0.0)  # held exactly while below the floor


def test_posture_never_disturbs_the_task(ur3_7):
    """The posture term on and off, mapped to joint torques (Gamma^T) and through ABA: the CoM,
    bus and camera accelerations agree to round-off and only the null acceleration changes,
    by the posture's a_N = -K_N x_N - D_N nu_N."""
    spec = load_spec(SPECS / "inspection_ideal.yaml", overrides=["robot.model=ur3_7_box", "controller.gains=spec",
                                                          "controller.arm.null_space.K=3.0",
                                                          "controller.arm.null_space.D=2.5"])
    off = load_spec(SPECS / "inspection_ideal.yaml", overrides=["robot.model=ur3_7_box", "controller.gains=spec",
                                                         "controller.arm.null_space.enable=false"])
    ref = MissionGuidance(load_target(spec.target), spec.guidance).start()
    r_cam = spec.guidance.camera.standoff
    worst_task, worst_null, model = 0.0, 0.0, ur3_7.model
    data = model.createData()
    rng = np.random.default_rng(40)
    for q, v in random_states(ur3_7, seed=41, n=20, s_min_J_floor=0.03):
        d = circumcentroidal(ur3_7, q, v)
        theta_ref = q[7:] + rng.uniform(-0.5, 0.5, 7)
        ydot = []
        for s in (spec, off):
            law = CoordinatedController(s.controller, r_cam, n_null=1)
            law.set_posture(theta_ref)
            out = law.compute(d, ref, s.controller.dt)
            tau = generalized_forces(d, out.f_c_W, out.F_breve)
            v_dot = pin.aba(model, data, q, v, tau)
            ydot.append(d.Gamma @ v_dot + d.Gamma_dot @ v)
        scale = np.abs(ydot[1][:12]).max()
        worst_task = max(worst_task, np.abs(ydot[0][:12] - ydot[1][:12]).max() / scale)
        x_N = d.Z[:, 0] @ (q[7:] - theta_ref)
        a_N = -3.0 * x_N - 2.5 * d.nu_N[0]
        worst_null = max(worst_null, abs((ydot[0][12] - ydot[1][12]) - a_N) / max(abs(a_N), 1e-12))
    within("task acceleration with vs without posture (relative)", worst_task, 1e-9, measured=3.5e-16)
    within("null acceleration change vs a_N (relative)", worst_null, 1e-9, measured=4.2e-13)


def test_posture_pulls_the_self_motion_and_leaves_the_camera(tmp_path, ur3_7):
    """A posture reference off the initial arm: the null coordinate x_N = z^T (theta - theta_ref)
    settles (critically damped at K_N = 1, D_N = 2: (1 + t) e^-t), while the camera holds its
    pose as it does without the pull."""
    base = ["robot.model=ur3_7_box", "simulation.duration=20", "simulation.termination=duration"]
    posture = (ur3_7.q_nominal[7:] + np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0])).tolist()
    pulled = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "pulled",
                       overrides=[*base, f"controller.arm.posture={posture}"])
    free = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "free",
                     overrides=[*base, "controller.arm.null_space.enable=false"])
    r_p, r_f = open_run(pulled.run_dir), open_run(free.run_dir)
    x_N = r_p.signal("x_tilde")[:, 9]
    t = r_p.signal("t")
    assert abs(x_N[0]) > 0.05  # the reference is off the self-motion's start
    within("|x_N(20 s)| / |x_N(0)|", abs(x_N[-1]) / abs(x_N[0]), 1e-2, measured=4.1e-5)
    i5 = int(np.searchsorted(t, 5.0))
    within("|x_N(5 s)| / |x_N(0)| vs (1 + t) e^-t = 0.040", abs(abs(x_N[i5] / x_N[0]) - 6 * np.exp(-5)), 0.02,
           measured=1.6e-3)
    pe_p, pe_f = r_p.signal("pe_err"), r_f.signal("pe_err")
    within("camera position error with the pull, max [m]", pe_p.max(), 2e-3, measured=3.1e-4)
    within("camera error change from the pull, max [m]", np.abs(pe_p - pe_f).max(), 1e-3, measured=2.7e-5)


def test_posture_of_the_wrong_length_names_the_key():
    with pytest.raises(SpecError, match="controller.arm.posture"):
        breve.run(SPECS / "inspection_ideal.yaml", overrides=["robot.model=ur3_7_box", "controller.arm.posture=[0, 0]"])


#: Per 7-DoF robot: measured camera position error max [m], bus pointing max [deg], s_min_J min.
SEVEN_DOF_MISSIONS = {"ur3_7_box": (4.7e-4, 1.14e-2, 0.1133), "xarm7_box": (8.1e-4, 1.16e-2, None)}


@pytest.mark.parametrize("name", sorted(SEVEN_DOF_MISSIONS))
def test_seven_dof_reference_mission_passes_its_gates(tmp_path, name):
    """`breve run specs/inspection_ideal.yaml --set robot.model=ur3_7_box` (and the public xArm7): the
    whole mission (655 s, ~25 s here) on the multibody plant, on the idealised bus the values were
    measured on, gates passed to the last step but the wheels' capacity (tests/ideal_bus.py), the
    null basis never frozen and the self-motion settled. On the bus hardware ur3_7_box passes every
    gate (wheels 0.24 of capacity, bus pointing 0.48 deg)."""
    pe_max, zb_max, s_min = SEVEN_DOF_MISSIONS[name]
    res = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / name, overrides=[f"robot.model={name}"])
    reader = open_run(res.run_dir)
    assert res.status == "complete" and res.outcome.n_steps == 21848
    assert reader.schema["v_breve"].shape == (10,) and reader.schema["q"].shape == (14,)
    assert not failed_besides_the_wheels(res.scorecard), failed_besides_the_wheels(res.scorecard)
    card = res.scorecard
    within("camera position error max, whole log [m]", card.row("camera_position_error_max").value, 0.01,
           measured=pe_max)
    within("bus pointing error max, whole log [deg]", card.row("bus_pointing_error_max").value, 0.1,
           measured=zb_max)
    assert reader.signal("s_min_J").min() > 0.05  # far above the freeze floor 0.025 (ur3_7: 0.1133)
    within("|x_N| max [rad]", np.abs(reader.signal("x_tilde")[:, 9]).max(), 0.01, measured=2.0e-4)


def test_doctor_finds_the_seed_ripple_on_the_seven_dof_robot(tmp_path):
    """The seed's evidence on the 7-DoF robot: the legacy law (explicit damping, bus D = 2, 33 Hz)
    on the true multibody dynamics ripples with period 2 and the doctor names the bus-rate mode
    at dt mu_max 3.86 (the bus inertia is the same as ur3_box's); the reference law does not.
    The 10x10 reduced system's modes carry a null-space share; the report draws every figure."""
    from breve.diagnostics import diagnose
    from breve.diagnostics.report import write_report

    short = ["robot.model=ur3_7_box", "simulation.duration=150", "simulation.termination=duration"]
    with pytest.warns(StabilityWarning):
        legacy = breve.run(SPECS / "legacy_truth.yaml", out=tmp_path / "legacy", overrides=short)
    d = diagnose(legacy.run_dir)
    assert d.verdict == "sampled-data instability", d.reason
    within("dt mu_max of the bus-rate mode", abs(d.theory.dt_mu_max - 3.86) / 3.86, 1e-3, measured=3.0e-4)
    assert d.mode["fastest"]["name"] == "bus rate" and len(d.mode["fastest"]["shares"]) == 4
    imex = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "imex", overrides=short)
    assert diagnose(imex.run_dir).verdict == "no ripple"
    paths = write_report(imex.run_dir, embed=False)
    assert paths.html.exists() and len(paths.figures) >= 6
