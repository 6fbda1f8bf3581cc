"""The circumcentroidal map and transformed dynamics, on >= 50 random states of UR3, UR5 and the
7-DoF UR3_7 (n = 7: Gamma with a null-space row).

Residuals are relative to the size of the quantity compared unless said otherwise; each bound
is written next to the value measured when it was set (max over the 50 states, both robots).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_states
from tolerance import within

from breve.dynamics import (
    circumcentroidal,
    generalized_forces,
    joint_acceleration,
    reduced_acceleration,
)


def _rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def _kinematics(robot, q):
    """(p_c_W, p_cam_W, R_W_cam) at q, from plain forward kinematics."""
    model = robot.model
    data = model.createData()
    com = pin.centerOfMass(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    oMc = data.oMf[robot.camera_frame_id]
    return com.copy(), oMc.translation.copy(), oMc.rotation.copy()


def test_M_hat_is_block_diagonal(robot):
    """M_hat = blkdiag(m I3, M_breve): the CoM channel decouples exactly."""
    worst_block, worst_coupling, worst_sym, min_eig = 0.0, 0.0, 0.0, np.inf
    for q, v in random_states(robot, seed=1, s_min_J_floor=1e-3):
        d = circumcentroidal(robot, q, v)
        np.testing.assert_array_equal(d.M, d.M.T)  # Pinocchio's crba fills both triangles
        m = robot.mass
        worst_block = max(worst_block, np.abs(d.M_hat[:3, :3] - m * np.eye(3)).max() / m)
        worst_coupling = max(worst_coupling, np.abs(d.M_hat[:3, 3:]).max() / np.abs(d.M_hat).max())
        Mb_raw = d.Gamma_inv.T @ d.M @ d.Gamma_inv
        worst_sym = max(worst_sym, np.abs(Mb_raw - Mb_raw.T).max() / np.abs(Mb_raw).max())
        min_eig = min(min_eig, np.linalg.eigvalsh(d.M_breve)[0])
    within("CoM block - m I3", worst_block, 1e-12, measured=1.2e-15)
    within("CoM/rest coupling", worst_coupling, 1e-9, measured=1.6e-15)
    within("M_hat asymmetry before symmetrizing", worst_sym, 1e-12, measured=7.7e-16)
    assert min_eig > 0.0, f"M_breve not positive definite: min eigenvalue {min_eig}"


def test_gamma_matches_finite_differences_of_kinematics(robot):
    """Gamma v = [v_c, omega_B, nu_e+] with the velocities differentiated through pin.integrate."""
    h = 1e-6
    worst = 0.0
    for q, v in random_states(robot, seed=2):
        d = circumcentroidal(robot, q, v)
        qp = pin.integrate(robot.model, q, h * v)
        qm = pin.integrate(robot.model, q, -h * v)
        cp, pp, Rp = _kinematics(robot, qp)
        cm, pm, Rm = _kinematics(robot, qm)
        v_c = (cp - cm) / (2 * h)
        v_cam = (pp - pm) / (2 * h)
        omega_cam_W = pin.log3(Rp @ Rm.T) / (2 * h)
        # A redundant arm's null rows are a definition (nu_N = Z^T theta_dot); their basis is
        # checked against the kinematics in test_null_space_basis_is_the_kernel below.
        y_fd = np.concatenate([v_c, v[3:6], v_cam - v_c, omega_cam_W, d.Z.T @ v[6:]])
        worst = max(worst, _rel(d.Gamma @ v, y_fd))
    within("Gamma v vs FD kinematics", worst, 1e-7, measured=3.1e-10)


def test_null_space_basis_is_the_kernel(robot):
    """Z spans the self-motion: moving the arm along z (bus still) leaves the camera's
    CoM-relative pose unchanged to first order (central differences through pin.integrate); z is
    a unit vector, and n - 6 of them (none for a 6-DoF arm)."""
    h = 1e-6
    worst = 0.0
    for q, v in random_states(robot, seed=12, n=20, s_min_J_floor=1e-2):
        d = circumcentroidal(robot, q, v)
        assert d.Z.shape == (robot.n_arm, robot.n_arm - 6)
        for z in d.Z.T:
            assert abs(np.linalg.norm(z) - 1.0) < 1e-14
            dv = np.concatenate([np.zeros(6), z])
            cp, pp, Rp = _kinematics(robot, pin.integrate(robot.model, q, h * dv))
            cm, pm, Rm = _kinematics(robot, pin.integrate(robot.model, q, -h * dv))
            # The bus is held still, so the CoM moves; the camera relative to it must not.
            rel_rate = ((pp - cp) - (pm - cm)) / (2 * h)
            rot_rate = pin.log3(Rp @ Rm.T) / (2 * h)
            worst = max(worst, np.abs(np.concatenate([rel_rate, rot_rate])).max())
    if robot.n_arm > 6:
        within("camera CoM-relative twist along z [m/s, rad/s per rad/s]", worst, 1e-8, measured=3.8e-10)


def test_gamma_dot_matches_finite_differences(robot):
    """Gamma_dot (Pinocchio time variations) equals dGamma/dt along q(t) = q (+) t v."""
    h = 1e-6
    worst = 0.0
    for q, v in random_states(robot, seed=3, s_min_J_floor=1e-3):
        d = circumcentroidal(robot, q, v)
        Gp = circumcentroidal(robot, pin.integrate(robot.model, q, h * v), v).Gamma
        Gm = circumcentroidal(robot, pin.integrate(robot.model, q, -h * v), v).Gamma
        worst = max(worst, _rel(d.Gamma_dot, (Gp - Gm) / (2 * h)))
    within("Gamma_dot vs FD", worst, 1e-7, measured=3.3e-10)


def test_gamma_structure_and_determinant(robot):
    """The camera row is blind to v_B, the bus row selects omega_B, and det Gamma = det J_arm."""
    worst_det, worst_zero, worst_gram = 0.0, 0.0, 0.0
    for q, v in random_states(robot, seed=4):
        d = circumcentroidal(robot, q, v)
        worst_zero = max(worst_zero, np.abs(d.Gamma[6:, :3]).max())
        np.testing.assert_array_equal(d.Gamma[3:6], np.hstack([np.zeros((3, 3)), np.eye(3), np.zeros((3, robot.n_arm))]))
        # The CoM row's v_B block is the bus rotation: det = +1.
        assert abs(np.linalg.det(d.Gamma[:3, :3]) - 1.0) < 1e-12
        # The arm block J_arm is J_e for n = 6, [J_e; Z^T] for n = 7: det = sqrt(det(J_e J_e^T))
        det_arm = np.linalg.det(d.J_arm)
        worst_det = max(worst_det, abs(np.linalg.det(d.Gamma) - det_arm) / abs(det_arm))
        if robot.n_arm > 6:  # the oriented basis: det J_arm > 0, |det J_arm| = sqrt(det J_e J_e^T)
            gram = np.sqrt(np.linalg.det(d.J_e @ d.J_e.T))
            worst_gram = max(worst_gram, abs(det_arm - gram) / gram)
        s = np.linalg.svd(d.Gamma, compute_uv=False)
        assert abs(d.s_min_G - s[-1]) <= 1e-14 * s[0]
    within("camera row v_B block", worst_zero, 1e-14, measured=2.2e-16)
    within("det Gamma vs det J_arm", worst_det, 1e-12, measured=3.6e-15)
    if robot.n_arm > 6:  # det of a 7x7 from an SVD basis vs a 6x6 Gram determinant
        within("det J_arm vs sqrt(det J_e J_e^T)", worst_gram, 1e-11, measured=3.4e-13)


def test_reduced_dynamics_passivity(robot):
    """dM_breve/dt - 2 C_breve is skew-symmetric, dM_breve/dt by central differences along v."""
    h = 1e-6
    worst = 0.0
    for q, v in random_states(robot, seed=5, s_min_J_floor=1e-2):
        d = circumcentroidal(robot, q, v)
        Mp = circumcentroidal(robot, pin.integrate(robot.model, q, h * v), v).M_breve
        Mm = circumcentroidal(robot, pin.integrate(robot.model, q, -h * v), v).M_breve
        dM = (Mp - Mm) / (2 * h)
        S = dM - 2 * d.C_breve
        worst = max(worst, np.abs(S + S.T).max() / np.abs(dM).max())
    within("sym(dM_breve/dt - 2 C_breve) / |dM_breve/dt|", worst, 1e-6, measured=8.3e-9)


def test_com_channel_has_no_coriolis_term(robot):
    """Newton's law for the CoM carries no velocity term: C_hat[:3] = 0, and then C_c = 0 too.

    C_c = 0 is a consequence, not a choice: skew-symmetry of dM_hat/dt - 2 C_hat with a
    constant CoM block and a zero CoM row forces the lower-left block to vanish as well.
    """
    worst_row, worst_cc = 0.0, 0.0
    for q, v in random_states(robot, seed=6, s_min_J_floor=1e-2):
        d = circumcentroidal(robot, q, v)
        scale = np.abs(d.C_hat).max()
        worst_row = max(worst_row, np.abs(d.C_hat[:3]).max() / scale)
        worst_cc = max(worst_cc, np.abs(d.C_c).max() / scale)
    within("C_hat CoM row", worst_row, 1e-12, measured=6.6e-15)
    within("C_c", worst_cc, 1e-12, measured=4.0e-15)


def test_reduced_dynamics_agree_with_aba(robot):
    """Oracle: Gamma^-1 (y_dot - Gamma_dot v) under forces [f_c; F_breve] = ABA(q, v, Gamma^T F)."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for q, v in random_states(robot, seed=7, s_min_J_floor=1e-2):
        d = circumcentroidal(robot, q, v)
        F = rng.standard_normal(robot.nv)
        tau = generalized_forces(d, F[:3], F[3:])
        v_dot = joint_acceleration(d, reduced_acceleration(d, F[:3], F[3:]))
        a_ref = pin.aba(robot.model, robot.model.createData(), q, v, tau)
        worst = max(worst, _rel(v_dot, a_ref))
    within("reduced dynamics vs ABA", worst, 1e-9, measured=3.7e-12)


def test_force_map_is_power_consistent(robot):
    """Gamma^T is the dual of Gamma: y . [f_c; F_breve] = v . tau."""
    rng = np.random.default_rng(8)
    worst = 0.0
    for q, v in random_states(robot, seed=8):
        d = circumcentroidal(robot, q, v)
        F = rng.standard_normal(robot.nv)
        tau = generalized_forces(d, F[:3], F[3:])
        worst = max(worst, abs(d.y @ F - v @ tau) / (np.linalg.norm(d.y) * np.linalg.norm(F)))
    within("power y.F - v.tau", worst, 1e-13, measured=1.6e-16)


def test_jcom_matches_pinocchio_com_jacobian(robot):
    """J_com from the centroidal map equals pin.jacobianCenterOfMass."""
    worst = 0.0
    for q, v in random_states(robot, seed=9, n=20):
        d = circumcentroidal(robot, q, v)
        J = pin.jacobianCenterOfMass(robot.model, robot.model.createData(), q)
        worst = max(worst, _rel(d.J_com, J))
    within("J_com vs jacobianCenterOfMass", worst, 1e-13, measured=3.2e-16)


@pytest.mark.parametrize("reuse_data", [False, True])
def test_pass_is_a_pure_function_of_the_state(ur3, reuse_data):
    """Reusing a Data gives bit-identical terms (no hidden state carried between calls)."""
    (q1, v1), (q2, v2) = random_states(ur3, seed=10, n=2)
    data = ur3.create_data() if reuse_data else None
    first = circumcentroidal(ur3, q1, v1, data)
    circumcentroidal(ur3, q2, v2, data)
    again = circumcentroidal(ur3, q1, v1, data)
    for name in ("Gamma", "Gamma_dot", "M", "C", "M_breve", "C_breve", "C_c", "J_e", "com"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
