"""Control laws and the coordinated controller on real UR3 states.

Every numeric bound is ``within(name, residual, bound, measured)``: run with ``RELTOL_SCALE=0`` to
print the residuals. Jacobians are checked against finite differences through ``pin.integrate``
(R2 of docs/reliability.md: forward difference with alpha = 1e-8, relative error <= 1e-4; central
differences are held tighter). The controller's J_x is rebuilt from the module docstring,
``J_x = blkdiag(J_b, I3, J_e R_e^T)``, with the attitude Jacobians of ``attitude_error``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest
from tolerance import within

from breve.control import (
    CoordinatedController,
    angle_between_deg,
    attitude_error,
    com_force,
    conditioning_ramp,
    quaternion_error,
)
from breve.dynamics import circumcentroidal
from breve.guidance import MissionGuidance
from breve.inspection.targets import SphereTarget
from breve.model import load_robot
from breve.sim.initial import initial_state
from breve.spec import MissionSpec
from breve.spec.schema import ConditioningSpec, DerateSpec

R_CAM = 0.275
DT = 0.03


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _rel(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-300))


def _unit(rng, n=None):
    v = rng.standard_normal(3 if n is None else (n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ------------------------------------------------------------------------- conditioning_ramp


@pytest.mark.parametrize("low, high, floor", [(0.01, 0.05, 0.2), (0.0, 1.0, 0.5), (0.3, 0.31, 0.05), (0.01, 0.05, 1.0)])
def test_conditioning_ramp(low, high, floor):
    ramp = lambda s: conditioning_ramp(s, low, high, floor)  # noqa: E731
    # floor at and below low, 1 at and above high (exactly)
    for s in (low, low - 1e-12, low - 1.0, -5.0):
        assert ramp(s) == floor, (s, ramp(s))
    for s in (high, high + 1e-12, high + 1.0, 1e6):
        assert ramp(s) == 1.0, (s, ramp(s))
    # linear between: the value matches the straight line, second differences vanish
    s = np.linspace(low, high, 201)
    g = np.array([ramp(x) for x in s])
    line = floor + (1.0 - floor) * (s - low) / (high - low)
    within(f"ramp vs straight line ({low}, {high}, {floor})", np.abs(g - line).max(), 1e-14, measured=0.0)
    within(f"ramp second differences ({low}, {high}, {floor})", np.abs(np.diff(g, 2)).max(), 1e-13,
           measured=5.6e-15)
    within("ramp midpoint - (floor + 1)/2", abs(ramp(0.5 * (low + high)) - 0.5 * (floor + 1.0)), 1e-14,
           measured=1.1e-16)
    # continuous at both ends
    d = 1e-9 * (high - low)
    jump = max(abs(ramp(low + d) - floor), abs(1.0 - ramp(high - d)))
    within(f"ramp continuity at low/high ({low}, {high}, {floor})", jump, 1e-8, measured=9.5e-10)
    # monotone over a dense grid that also covers the flat parts
    grid = np.linspace(low - 0.5 * (high - low), high + 0.5 * (high - low), 5001)
    vals = np.array([ramp(x) for x in grid])
    assert np.all(np.diff(vals) >= 0.0)
    assert vals.min() == floor and vals.max() == 1.0


# ------------------------------------------------------------------------- quaternion_error


def _rotation_set(seed: int = 0) -> list[np.ndarray]:
    """exp3 of random vectors: uniform angles plus angles at and near 0 and pi, and at the
    trace = 0 branch switch (angle 2 pi / 3)."""
    rng = np.random.default_rng(seed)
    angles = list(rng.uniform(0.0, math.pi, 300))
    angles += [0.0, 1e-300, 1e-14, 1e-9, 1e-5, 1e-3]
    angles += [math.pi, math.pi - 1e-15, math.pi - 1e-12, math.pi - 1e-9, math.pi - 1e-6, math.pi - 1e-3]
    angles += [2 * math.pi / 3 + d for d in (-1e-12, 0.0, 1e-12)]
    Rs = []
    for a in angles:
        for _ in range(3):
            Rs.append(pin.exp3(a * _unit(rng)))
    # axis-aligned half turns (exact matrices: every diagonal branch of the extraction)
    Rs += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]), np.eye(3)]
    return Rs


def _rotation_of(eps: np.ndarray, eta: float) -> np.ndarray:
    """Rotation matrix of the unit quaternion (eta, eps) (Rodrigues, written here)."""
    return (eta * eta - eps @ eps) * np.eye(3) + 2.0 * np.outer(eps, eps) + 2.0 * eta * _hat(eps)


def test_quaternion_error_is_a_unit_quaternion_that_rebuilds_R():
    worst_unit, worst_R = 0.0, 0.0
    for R in _rotation_set():
        eps, eta = quaternion_error(R)
        assert eps.shape == (3,) and np.isfinite(eps).all() and math.isfinite(eta)
        assert eta >= 0.0, eta
        worst_unit = max(worst_unit, abs(eps @ eps + eta * eta - 1.0))
        worst_R = max(worst_R, np.abs(_rotation_of(eps, eta) - R).max())
    within("|q| - 1", worst_unit, 1e-14, measured=4.4e-16)
    within("R(quaternion) - R", worst_R, 1e-14, measured=7.8e-16)


def test_quaternion_error_angle_and_axis():
    """eta = cos(theta/2) and eps = sin(theta/2) axis for R = exp3(theta axis), theta in [0, pi)."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for theta in list(rng.uniform(0.0, math.pi - 1e-3, 200)) + [0.0, 1e-12, 1e-6]:
        axis = _unit(rng)
        eps, eta = quaternion_error(pin.exp3(theta * axis))
        worst = max(worst, abs(eta - math.cos(theta / 2)), np.linalg.norm(eps - math.sin(theta / 2) * axis))
    within("(eps, eta) vs (sin(theta/2) axis, cos(theta/2))", worst, 1e-14, measured=3.3e-16)


# --------------------------------------------------------------------------- attitude_error


def test_attitude_error_jacobian_by_finite_differences():
    """d eps / dt = J omega_rel for R(t) = R0 exp3(omega t) (omega in the actual body frame)."""
    rng = np.random.default_rng(2)
    worst_fwd, worst_cen, worst_eta = 0.0, 0.0, 0.0
    for _ in range(200):
        R_d = pin.exp3(rng.uniform(0, math.pi) * _unit(rng))
        # error angle kept below pi - 0.05 so that eta does not change sign within the FD step
        R0 = R_d @ pin.exp3(rng.uniform(0.0, math.pi - 0.05) * _unit(rng))
        omega = rng.standard_normal(3)
        eps0, eta0, J = attitude_error(R0, R_d)
        assert np.allclose(J, 0.5 * (eta0 * np.eye(3) + _hat(eps0)), rtol=0, atol=1e-15)
        pred = J @ omega
        scale = np.linalg.norm(omega)
        h = 1e-8
        eps_f = attitude_error(R0 @ pin.exp3(h * omega), R_d)[0]
        worst_fwd = max(worst_fwd, np.linalg.norm((eps_f - eps0) / h - pred) / scale)
        h = 1e-5
        (ep, etp, _), (em, etm, _) = (attitude_error(R0 @ pin.exp3(s * omega), R_d) for s in (h, -h))
        worst_cen = max(worst_cen, np.linalg.norm((ep - em) / (2 * h) - pred) / scale)
        worst_eta = max(worst_eta, abs((etp - etm) / (2 * h) + 0.5 * eps0 @ omega) / scale)
    within("d eps/dt vs J omega, forward alpha = 1e-8 (R2)", worst_fwd, 1e-4, measured=5.6e-8)
    within("d eps/dt vs J omega, central h = 1e-5", worst_cen, 1e-9, measured=2.6e-11)
    within("d eta/dt vs -eps . omega / 2, central", worst_eta, 1e-9, measured=1.7e-11)


def test_attitude_error_world_rate_negative_control():
    """Applying omega in the world frame instead of the body frame must break d eps/dt = J omega."""
    rng = np.random.default_rng(3)
    big = 0
    for _ in range(50):
        R_d = pin.exp3(rng.uniform(0, math.pi) * _unit(rng))
        R0 = R_d @ pin.exp3(rng.uniform(0.5, 2.5) * _unit(rng))
        omega = rng.standard_normal(3)
        eps0, _, J = attitude_error(R0, R_d)
        h = 1e-5
        ep = attitude_error(pin.exp3(h * omega) @ R0, R_d)[0]
        em = attitude_error(pin.exp3(-h * omega) @ R0, R_d)[0]
        big += np.linalg.norm((ep - em) / (2 * h) - J @ omega) / np.linalg.norm(omega) > 1e-3
    assert big >= 45, big


# ------------------------------------------------------------------------ angle_between_deg


def test_angle_between_deg():
    rng = np.random.default_rng(4)
    a = _unit(rng)
    b = np.cross(a, _unit(rng))
    b /= np.linalg.norm(b)  # b perpendicular to a
    assert angle_between_deg(a, a.copy()) == 0.0
    within("angle(a, b perpendicular) - 90", abs(angle_between_deg(a, b) - 90.0), 1e-12, measured=1.4e-14)
    e1 = np.array([1.0, 0.0, 0.0])
    assert angle_between_deg(e1, -e1) == 180.0
    worst_small, worst_acos, worst_rand = 0.0, 0.0, 0.0
    for delta in (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2):
        u = np.array([math.cos(delta), math.sin(delta), 0.0])
        exact = math.degrees(delta)
        worst_small = max(worst_small, abs(angle_between_deg(e1, u) - exact))
        worst_acos = max(worst_acos, abs(math.degrees(math.acos(min(e1 @ u, 1.0))) - exact))
    within("small angles vs exact [deg]", worst_small, 1e-9, measured=0.0)
    # negative control: the acos formula the function avoids is far off at 1e-8 rad
    assert worst_acos > 1e-7, worst_acos
    for _ in range(500):
        u, w = _unit(rng), _unit(rng)
        exact = math.degrees(math.atan2(np.linalg.norm(np.cross(u, w)), u @ w))
        worst_rand = max(worst_rand, abs(angle_between_deg(u, w) - exact))
    within("random pairs vs atan2(|a x b|, a . b) [deg]", worst_rand, 1e-11, measured=1.1e-13)


def test_angle_between_deg_near_180():
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(200):
        a = _unit(rng)
        worst = max(worst, abs(angle_between_deg(a, -a) - 180.0))
        # and just short of a half turn: b = exp3(theta axis) a with axis normal to a
        axis = np.cross(a, _unit(rng))
        axis /= np.linalg.norm(axis)
        delta = 1e-7
        b = pin.exp3((math.pi - delta) * axis) @ a
        worst = max(worst, abs(angle_between_deg(a, b) - math.degrees(math.pi - delta)))
    within("angle(a, -a) - 180 and 180 - 1e-7 rad [deg] for unit a", worst, 1e-9, measured=5.7e-14)


# -------------------------------------------------------------------------------- com_force


def test_com_force_law_and_saturation():
    rng = np.random.default_rng(5)
    m, K, D = 40.0, 0.5, 2.0
    worst_law, worst_dir, worst_norm = 0.0, 0.0, 0.0
    n_sat = n_free = 0
    for _ in range(300):
        p_c, p_cd, v_c, v_cd, a_cd = (rng.normal(0, 0.5, 3) for _ in range(5))
        a_cd *= 0.05
        law = m * a_cd - K * (p_c - p_cd) - D * (v_c - v_cd)
        F_max = rng.uniform(0.2, 3.0)
        f, sat = com_force(m, p_c, v_c, p_cd, v_cd, a_cd, K, D, F_max)
        if np.linalg.norm(law) <= F_max:
            n_free += 1
            assert not sat
            worst_law = max(worst_law, _rel(f, law))
        else:
            n_sat += 1
            assert sat
            worst_norm = max(worst_norm, abs(np.linalg.norm(f) - F_max) / F_max)
            worst_dir = max(worst_dir, np.linalg.norm(f / np.linalg.norm(f) - law / np.linalg.norm(law)))
    assert n_sat > 30 and n_free > 30, (n_sat, n_free)
    within("unsaturated f_c - law (relative)", worst_law, 1e-15, measured=0.0)
    within("saturated |f_c| - F_max (relative)", worst_norm, 1e-14, measured=2.8e-16)
    within("saturated direction - law direction", worst_dir, 1e-14, measured=2.5e-16)
    # exactly at F_max: not saturated, value unchanged
    f, sat = com_force(1.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.array([2.0, 0, 0]), K, D, 2.0)
    assert not sat and f[0] == 2.0


# ------------------------------------------------------------------ the coordinated controller


@pytest.fixture(scope="module")
def mission():
    robot = load_robot("ur3_box")
    spec = MissionSpec()
    guidance = MissionGuidance(SphereTarget(1.0), spec.guidance)
    ref0 = guidance.start()
    q0, v0 = initial_state(robot, ref0, R_CAM)
    return robot, spec, ref0, q0, v0


def _perturbed(robot, q0, seed: int, scale: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return pin.integrate(robot.model, q0, scale * rng.standard_normal(robot.nv))


def _zero_rates(ref):
    return dataclasses.replace(ref, omega_bd_D=0.0 * ref.omega_bd_D, nu_e_plus_des=0.0 * ref.nu_e_plus_des,
                               omega_ed_W=0.0 * ref.omega_ed_W)


def _moving_ref(ref, omega_bd_D: np.ndarray, omega_ed_W: np.ndarray, t: float):
    """ref with its bus frame turning at omega_bd_D (desired-bus axes) and its camera frame at
    omega_ed_W (world axes), at time t, with the matching camera twist feed-forward."""
    R_bd = ref.R_W_bd @ pin.exp3(t * omega_bd_D)
    R_ed = pin.exp3(t * omega_ed_W) @ ref.R_W_ed
    nu = np.concatenate([R_CAM * np.cross(omega_ed_W, R_ed[:, 2]), omega_ed_W])
    return dataclasses.replace(ref, R_W_bd=R_bd, omega_bd_D=omega_bd_D.copy(), R_W_ed=R_ed,
                               omega_ed_W=omega_ed_W.copy(), nu_e_plus_des=nu)


def _J_x(dyn, ref) -> np.ndarray:
    """J_x = blkdiag(J_b, I3, J_e R_e^T) of the module docstring, rebuilt here."""
    _, _, J_b = attitude_error(dyn.oMbus.rotation, ref.R_W_bd)
    _, _, J_e = attitude_error(dyn.oMcam.rotation, ref.R_W_ed)
    J = np.zeros((9, 9))
    J[:3, :3] = J_b
    J[3:6, 3:6] = np.eye(3)
    J[6:, 6:] = J_e @ dyn.oMcam.rotation.T
    return J


def _v_des(dyn, ref) -> np.ndarray:
    """[omega_bd in actual bus axes; nu_e+_des], rebuilt here."""
    R_err = ref.R_W_bd.T @ dyn.oMbus.rotation
    return np.concatenate([R_err.T @ ref.omega_bd_D, ref.nu_e_plus_des])


def _D(ctrl_spec, dyn, gamma_bus: float, gamma_cam: float) -> np.ndarray:
    g_b, g_e = ctrl_spec.base.gains, ctrl_spec.ee.gains
    D = np.zeros((9, 9))
    D[:3, :3] = gamma_bus * np.diag(np.broadcast_to(g_b.D, 3))
    D[3:6, 3:6] = gamma_cam * np.diag(np.broadcast_to(g_e.D_pos, 3))
    R_e = dyn.oMcam.rotation
    D[6:, 6:] = gamma_cam * R_e @ np.diag(np.broadcast_to(g_e.D_rot, 3)) @ R_e.T
    return D


def _x_tilde(robot, ctrl, q, ref) -> np.ndarray:
    return ctrl.compute(circumcentroidal(robot, q, np.zeros(robot.nv)), ref, DT).x_tilde


def test_exact_reference_has_zero_error(mission):
    robot, spec, ref0, q0, v0 = mission
    assert not np.any(v0)
    ctrl = CoordinatedController(spec.controller, R_CAM)
    dyn = circumcentroidal(robot, q0, v0)
    out = ctrl.compute(dyn, ref0, DT)
    within("x_tilde at the exact reference", np.abs(out.x_tilde).max(), 1e-12, measured=5.8e-14)
    assert not np.any(out.e), out.e
    within("|f_c| at the exact reference [N]", np.linalg.norm(out.f_c_W), 1e-14, measured=1.9e-18)
    within("|F_breve| at the exact reference", np.linalg.norm(out.F_breve), 1e-11, measured=7.9e-13)
    within("pointing errors at the exact reference [deg]", max(out.z_b_err_deg, out.z_e_err_deg), 1e-9,
           measured=7.2e-12)
    assert not out.f_c_saturated and out.gamma == 1.0


def test_J_x_is_the_jacobian_of_x_tilde(mission):
    """Reference held fixed with zero rates: d x_tilde / dt = J_x v_breve along q (+) t v."""
    robot, spec, ref0, q0, _ = mission
    ref = _zero_rates(ref0)
    ctrl = CoordinatedController(spec.controller, R_CAM)
    worst_fwd, worst_cen, x_size = 0.0, 0.0, 0.0
    for seed in range(6):
        q = _perturbed(robot, q0, seed)
        v = np.random.default_rng(100 + seed).standard_normal(robot.nv)
        dyn = circumcentroidal(robot, q, v)
        pred = _J_x(dyn, ref) @ dyn.v_breve
        x0 = _x_tilde(robot, ctrl, q, ref)
        x_size = max(x_size, np.abs(x0).max())
        a = 1e-8
        fwd = (_x_tilde(robot, ctrl, pin.integrate(robot.model, q, a * v), ref) - x0) / a
        h = 1e-5
        cen = (_x_tilde(robot, ctrl, pin.integrate(robot.model, q, h * v), ref)
               - _x_tilde(robot, ctrl, pin.integrate(robot.model, q, -h * v), ref)) / (2 * h)
        worst_fwd = max(worst_fwd, _rel(fwd, pred))
        worst_cen = max(worst_cen, _rel(cen, pred))
    assert x_size > 1e-2  # the perturbed states are really off the reference
    within("x_tilde FD vs J_x v_breve, forward alpha = 1e-8 (R2)", worst_fwd, 1e-4, measured=5.8e-8)
    within("x_tilde FD vs J_x v_breve, central h = 1e-5", worst_cen, 1e-8, measured=2.2e-10)


def test_x_tilde_rate_with_a_moving_reference_is_J_x_e(mission):
    """With the reference turning (bus and camera), d x_tilde/dt = J_x (v_breve - v_breve_des):
    checks the controller's desired velocity (frames and the camera twist convention)."""
    robot, spec, ref0, q0, _ = mission
    ctrl = CoordinatedController(spec.controller, R_CAM)
    worst, worst_e = 0.0, 0.0
    for seed in range(6):
        rng = np.random.default_rng(200 + seed)
        w_b, w_e = 0.3 * rng.standard_normal(3), 0.3 * rng.standard_normal(3)
        q = _perturbed(robot, q0, seed)
        v = rng.standard_normal(robot.nv)
        dyn = circumcentroidal(robot, q, v)
        ref = _moving_ref(ref0, w_b, w_e, 0.0)
        out = ctrl.compute(dyn, ref, DT)
        worst_e = max(worst_e, _rel(out.e, dyn.v_breve - _v_des(dyn, ref)))
        pred = _J_x(dyn, ref) @ out.e
        h = 1e-5
        xp = _x_tilde(robot, ctrl, pin.integrate(robot.model, q, h * v), _moving_ref(ref0, w_b, w_e, h))
        xm = _x_tilde(robot, ctrl, pin.integrate(robot.model, q, -h * v), _moving_ref(ref0, w_b, w_e, -h))
        worst = max(worst, _rel((xp - xm) / (2 * h), pred))
    within("controller e - (v_breve - v_des rebuilt)", worst_e, 1e-14, measured=0.0)
    within("x_tilde FD (moving reference) vs J_x e, central", worst, 1e-8, measured=1.5e-10)


def test_stiffness_is_passive_and_S_is_its_linearisation(mission):
    """The reduced stiffness force -J_x^T K x_tilde does work -d/dt(x^T K x / 2); at x = 0 its
    rate is -S v_breve with S = J_x^T K J_x (the controller's with_stiffness output)."""
    robot, spec, ref0, q0, _ = mission
    ref = _zero_rates(ref0)
    worst_power, worst_S, worst_lin = 0.0, 0.0, 0.0

    def force_and_energy(q):
        ctrl = CoordinatedController(spec.controller, R_CAM, with_stiffness=True)  # fresh: FF = 0
        out = ctrl.compute(circumcentroidal(robot, q, np.zeros(robot.nv)), ref, DT)
        # at rest with a zero desired velocity, f_explicit is the stiffness force alone
        return out, out.reduced.f_explicit, 0.5 * out.x_tilde @ (out.K_diag * out.x_tilde)

    h = 1e-5
    for seed in range(6):
        q = _perturbed(robot, q0, seed)
        v = np.random.default_rng(300 + seed).standard_normal(robot.nv)
        dyn = circumcentroidal(robot, q, v)
        out, f_s, _ = force_and_energy(q)
        power = f_s @ dyn.v_breve
        _, _, Vp = force_and_energy(pin.integrate(robot.model, q, h * v))
        _, _, Vm = force_and_energy(pin.integrate(robot.model, q, -h * v))
        dV = (Vp - Vm) / (2 * h)
        worst_power = max(worst_power, abs(power + dV) / (np.linalg.norm(f_s) * np.linalg.norm(dyn.v_breve)))
        J = _J_x(dyn, ref)
        worst_S = max(worst_S, _rel(out.reduced.S, J.T @ (out.K_diag[:, None] * J)))
    # S is the derivative of -f_explicit at x_tilde = 0 (the exact reference)
    for seed in range(3):
        v = np.random.default_rng(400 + seed).standard_normal(robot.nv)
        dyn = circumcentroidal(robot, q0, v)
        out0, _, _ = force_and_energy(q0)
        _, fp, _ = force_and_energy(pin.integrate(robot.model, q0, h * v))
        _, fm, _ = force_and_energy(pin.integrate(robot.model, q0, -h * v))
        worst_lin = max(worst_lin, _rel((fp - fm) / (2 * h), -out0.reduced.S @ dyn.v_breve))
    within("stiffness power + dV/dt (relative)", worst_power, 1e-8, measured=2.1e-10)
    within("S - J_x^T K J_x (J_x rebuilt)", worst_S, 1e-14, measured=0.0)
    within("d f_explicit/dt at x = 0 vs -S v_breve (relative)", worst_lin, 1e-8, measured=2.7e-10)
    assert CoordinatedController(spec.controller, R_CAM).compute(dyn, ref, DT).reduced.S is None


def _two_steps(robot, spec_ctrl, q, v, ref0, w_b, w_e):
    """Two consecutive control steps on the same state against a turning reference."""
    ctrl = CoordinatedController(spec_ctrl, R_CAM)
    dyn = circumcentroidal(robot, q, v)
    ref1, ref2 = _moving_ref(ref0, w_b, w_e, 0.0), _moving_ref(ref0, w_b, w_e, DT)
    out1 = ctrl.compute(dyn, ref1, DT)
    out2 = ctrl.compute(dyn, ref2, DT)
    return dyn, ref1, ref2, out1, out2


def test_split_and_commanded_wrench_are_consistent(mission):
    """f_explicit - D e = -C e - D e - J^T K x + coupling + FF and
    F_breve = M a_des + C v_des - D e - J^T K x, every term rebuilt from dyn, ref and the gains;
    and the plant under F_breve has M v_dot = f_explicit - D e."""
    robot, spec, ref0, q0, _ = mission
    worst = {k: 0.0 for k in ("v_des", "D", "D_sym", "split", "F", "plant", "reset")}
    for seed in range(6):
        rng = np.random.default_rng(500 + seed)
        q = _perturbed(robot, q0, seed)
        v = 0.3 * rng.standard_normal(robot.nv)
        w_b, w_e = 0.3 * rng.standard_normal(3), 0.3 * rng.standard_normal(3)
        dyn, ref1, ref2, out1, out = _two_steps(robot, spec.controller, q, v, ref0, w_b, w_e)
        assert out.gamma == 1.0  # s_min_G ~ 0.1, above the default ramp
        v_des1, v_des2 = _v_des(dyn, ref1), _v_des(dyn, ref2)
        worst["v_des"] = max(worst["v_des"], _rel(out.reduced.v_des, v_des2), _rel(out1.reduced.v_des, v_des1))
        D = _D(spec.controller, dyn, 1.0, 1.0)
        worst["D"] = max(worst["D"], _rel(out.reduced.D, D))
        worst["D_sym"] = max(worst["D_sym"], np.abs(out.reduced.D - out.reduced.D.T).max())
        assert np.linalg.eigvalsh(out.reduced.D).min() > 0.0
        assert out.reduced.M is dyn.M_breve or np.array_equal(out.reduced.M, dyn.M_breve)
        np.testing.assert_array_equal(out.reduced.v, dyn.v_breve)

        e = dyn.v_breve - v_des2
        a_des = (v_des2 - v_des1) / DT
        J = _J_x(dyn, ref2)
        Kx = J.T @ (out.K_diag * out.x_tilde)
        C, M = dyn.C_breve, dyn.M_breve
        coupling = -dyn.C_c @ dyn.v_c
        rhs = -C @ e - D @ e - Kx + coupling + M @ a_des
        scale = max(np.linalg.norm(t) for t in (C @ e, D @ e, Kx, M @ a_des))
        worst["split"] = max(worst["split"],
                             np.linalg.norm(out.reduced.f_explicit - out.reduced.D @ out.e - rhs) / scale)
        F = M @ a_des + C @ v_des2 - D @ e - Kx
        worst["F"] = max(worst["F"], np.linalg.norm(out.F_breve - F) / scale)
        # the plant's reduced dynamics (eq. (4) of breve.dynamics) under F_breve
        M_vdot = out.F_breve - C @ dyn.v_breve - dyn.C_c @ dyn.v_c
        worst["plant"] = max(worst["plant"],
                             np.linalg.norm(M_vdot - (out.reduced.f_explicit - out.reduced.D @ out.e)) / scale)
        # the first step (no previous desired velocity) and a reset carry no feed-forward
        ctrl = CoordinatedController(spec.controller, R_CAM)
        ctrl.compute(dyn, ref1, DT)
        ctrl.reset()
        out_r = ctrl.compute(dyn, ref2, DT)
        worst["reset"] = max(worst["reset"], np.linalg.norm(out_r.F_breve - (F - M @ a_des)) / scale,
                             np.linalg.norm(out1.F_breve - (C @ v_des1 - D @ (dyn.v_breve - v_des1)
                                                             - _J_x(dyn, ref1).T @ (out1.K_diag * out1.x_tilde)))
                             / scale)
        assert np.linalg.norm(M @ a_des) > 1e-3 * scale  # the feed-forward term is really there
    within("v_des vs rebuilt [R_err^T omega_bd; nu_e+_des]", worst["v_des"], 1e-14, measured=0.0)
    within("D vs blkdiag(D_b, D_pos, R_e D_rot R_e^T)", worst["D"], 1e-14, measured=0.0)
    within("D - D^T (round-off of R_e D_rot R_e^T)", worst["D_sym"], 1e-16, measured=8.6e-18)
    within("f_explicit - D e vs seed RHS (relative)", worst["split"], 1e-14, measured=1.9e-16)
    within("F_breve vs M a_des + C v_des - D e - J^T K x (relative)", worst["F"], 1e-14, measured=0.0)
    within("plant M v_dot under F_breve vs f_explicit - D e (relative)", worst["plant"], 1e-14, measured=1.8e-16)
    within("no feed-forward on the first step / after reset (relative)", worst["reset"], 1e-14, measured=1.0e-16)


def _spec_with(spec, **update):
    return spec.controller.model_copy(update=update)


def test_modes(mission):
    robot, spec, ref0, q0, _ = mission
    rng = np.random.default_rng(600)
    q = _perturbed(robot, q0, 7)
    v = 0.3 * rng.standard_normal(robot.nv)
    w_b, w_e = 0.3 * rng.standard_normal(3), 0.3 * rng.standard_normal(3)
    K_b = np.broadcast_to(spec.controller.base.gains.K, 3)

    dyn, ref1, _, _, full = _two_steps(robot, spec.controller, q, v, ref0, w_b, w_e)
    assert np.all(full.K_diag > 0.0) and np.any(full.reduced.v_des[3:] != 0.0)

    _, _, ref2, _, base = _two_steps(robot, _spec_with(spec, mode="base"), q, v, ref0, w_b, w_e)
    assert np.all(base.K_diag[3:] == 0.0) and np.array_equal(base.K_diag[:3], K_b)
    assert np.all(base.reduced.v_des[3:] == 0.0)
    within("base mode: bus desired rate kept", _rel(base.reduced.v_des[:3], _v_des(dyn, ref2)[:3]), 1e-14,
           measured=0.0)
    # the stiffness force has no camera part: J_x^T K x with K[3:] = 0
    J = _J_x(dyn, ref2)
    within("base mode: stiffness force is the bus block only",
           _rel(J.T @ (base.K_diag * base.x_tilde), np.concatenate([J[:3, :3].T @ (K_b * base.x_tilde[:3]),
                                                                    np.zeros(6)])), 1e-14, measured=1.3e-16)

    _, _, _, _, com = _two_steps(robot, _spec_with(spec, mode="com"), q, v, ref0, w_b, w_e)
    assert np.all(com.K_diag == 0.0) and np.all(com.reduced.v_des == 0.0)
    # nothing but Coriolis, coupling and damping remains (a_des = 0: v_des stays 0)
    f_expected = -dyn.C_breve @ dyn.v_breve - dyn.C_c @ dyn.v_c
    within("com mode: f_explicit = -C v - C_c v_c", _rel(com.reduced.f_explicit, f_expected), 1e-14, measured=0.0)
    # the CoM law does not depend on the mode
    np.testing.assert_array_equal(com.f_c_W, full.f_c_W)
    np.testing.assert_array_equal(base.f_c_W, full.f_c_W)
    # x_tilde is still reported in every mode
    np.testing.assert_array_equal(com.x_tilde, full.x_tilde)


@pytest.mark.parametrize("derate", [False, True])
def test_conditioning_ramp_scales_the_gains(mission, derate):
    robot, spec, ref0, q0, _ = mission
    q = _perturbed(robot, q0, 8)
    v = 0.3 * np.random.default_rng(700).standard_normal(robot.nv)
    dyn = circumcentroidal(robot, q, v)
    s = dyn.s_min_G
    base = spec.controller.base.model_copy(update={"derate": DerateSpec(gain=derate)})
    g_b, g_e = spec.controller.base.gains, spec.controller.ee.gains
    K_b, D_b = np.broadcast_to(g_b.K, 3), np.broadcast_to(g_b.D, 3)
    K_e = np.concatenate([np.broadcast_to(g_e.K_pos, 3), np.broadcast_to(g_e.K_rot, 3)])
    D_e = np.concatenate([np.broadcast_to(g_e.D_pos, 3), np.broadcast_to(g_e.D_rot, 3)])
    ref = _moving_ref(ref0, np.array([0.1, -0.2, 0.05]), np.array([0.0, 0.1, 0.2]), 0.0)
    cases = [  # (conditioning, expected gamma)
        (ConditioningSpec(low=s - 0.03, high=s + 0.07, floor=0.2), 0.2 + 0.8 * 0.3),
        (ConditioningSpec(low=s + 0.01, high=s + 0.05, floor=0.25), 0.25),
        (ConditioningSpec(low=0.5 * s, high=0.9 * s, floor=0.25), 1.0),
    ]
    worst = 0.0
    for cond, gamma in cases:
        ctrl = CoordinatedController(_spec_with(spec, conditioning=cond, base=base), R_CAM)
        out = ctrl.compute(dyn, ref, DT)
        worst = max(worst, abs(out.gamma - gamma))
        k_bus = gamma if derate else 1.0
        worst = max(worst, _rel(out.K_diag, np.concatenate([k_bus * K_b, gamma * K_e])),
                    _rel(out.D_diag, np.concatenate([k_bus * D_b, gamma * D_e])),
                    _rel(out.reduced.D, _D(spec.controller, dyn, k_bus, gamma)))
        if not derate:
            np.testing.assert_array_equal(out.K_diag[:3], K_b)
            np.testing.assert_array_equal(out.D_diag[:3], D_b)
    within(f"ramped gains vs gamma * gains (derate.gain={derate})", worst, 1e-14, measured=9.3e-20)


def test_camera_integral_accumulates_and_is_clamped():
    """F_breve's camera-position block gains -K_i * clip(sum dt x_pos, +-limit) per step."""
    import pinocchio as pin

    from breve.control import CoordinatedController
    from breve.dynamics import circumcentroidal
    from breve.guidance import MissionGuidance
    from breve.inspection import SphereTarget
    from breve.model import load_robot
    from breve.sim.initial import initial_state
    from breve.spec import MissionSpec, load_spec

    robot = load_robot("ur3_box")
    spec = load_spec(MissionSpec(), ["controller.ee.integral.enabled=true", "controller.ee.integral.K_i=2.0",
                                     "controller.ee.integral.limit=0.001"])
    guidance = MissionGuidance(SphereTarget(1.0), spec.guidance)
    ref = guidance.start()
    q, v = initial_state(robot, ref, 0.275)
    q = pin.integrate(robot.model, q, np.concatenate([np.zeros(6), 0.01 * np.ones(6)]))  # a pose error
    dyn = circumcentroidal(robot, q, v)
    with_i = CoordinatedController(spec.controller, 0.275)
    without = CoordinatedController(load_spec(MissionSpec()).controller, 0.275)
    dt = 0.03
    base = without.compute(dyn, ref, dt).F_breve
    I = np.zeros(3)
    for _ in range(20):
        out = with_i.compute(dyn, ref, dt)
        I = np.clip(I + dt * out.x_tilde[3:6], -0.001, 0.001)
        np.testing.assert_allclose(base[3:6] - out.F_breve[3:6], out.gamma * 2.0 * I, rtol=1e-9, atol=1e-15)
    assert np.any(np.abs(I) == 0.001), "the clamp must bind within 20 steps of a mm-level error"
    with_i.reset()
    np.testing.assert_allclose(with_i.compute(dyn, ref, dt).F_breve[3:6] - base[3:6],
                               -out.gamma * 2.0 * dt * out.x_tilde[3:6], rtol=1e-9, atol=1e-15)
