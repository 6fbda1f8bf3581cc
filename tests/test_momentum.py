"""Momentum under the reduced dynamics (R3 of docs/reliability.md), asserted at every step.

Two integrations of the free system (zero applied forces), momentum always measured by
Pinocchio's centroidal momentum (an independent computation):

* the reduced path: semi-implicit Euler in circumcentroidal coordinates (y+ = y + dt y_dot,
  v+ = Gamma^-1 (y+ - dt Gamma_dot v), q+ = q (+) v+ dt) with the CoM row re-imposed at q+
  (``project_momentum``):
  linear momentum constant to round-off at *any* step, the nominal 0.03 s included; without
  the projection the drift is first order in dt (negative control);
* an RK4 reference on (q, v) with the reduced acceleration mapped back through Gamma: both
  linear and angular momentum drift only at the integrator's truncation level.

A constant CoM force must change m v_c by exactly f_c t; a bus torque must leave m v_c alone
but change the angular momentum (negative control of the angular bound).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from conftest import random_state
from tolerance import within

from breve.dynamics import (
    circumcentroidal,
    gamma_rate_corrected,
    joint_acceleration,
    project_momentum,
    reconstruct_velocity,
    reduced_acceleration,
)


def _reduced_euler(robot, q, v, f_c, F_breve, dt, n_steps, project=True):
    """Yield (q, v) after each semi-implicit Euler step in circumcentroidal coordinates."""
    model, data = robot.model, robot.create_data()
    for _ in range(n_steps):
        d = circumcentroidal(robot, q, v, data)
        y_new = d.y + dt * reduced_acceleration(d, f_c, F_breve)
        v = reconstruct_velocity(d, gamma_rate_corrected(d, y_new, dt)).v
        q = pin.integrate(model, q, dt * v)
        if project:
            v = project_momentum(circumcentroidal(robot, q, v, data).J_com, v, y_new[:3])
        yield q, v


def _rk4(robot, q, v, f_c, F_breve, dt, n_steps):
    """Yield (q, v) after each RK4 step of the reduced dynamics under constant forces."""
    model, data = robot.model, robot.create_data()

    def accel(q, v):
        d = circumcentroidal(robot, q, v, data)
        return joint_acceleration(d, reduced_acceleration(d, f_c, F_breve))

    for _ in range(n_steps):
        k1v, k1a = v, accel(q, v)
        q2, v2 = pin.integrate(model, q, 0.5 * dt * k1v), v + 0.5 * dt * k1a
        k2v, k2a = v2, accel(q2, v2)
        q3, v3 = pin.integrate(model, q, 0.5 * dt * k2v), v + 0.5 * dt * k2a
        k3v, k3a = v3, accel(q3, v3)
        q4, v4 = pin.integrate(model, q, dt * k3v), v + dt * k3a
        k4v, k4a = v4, accel(q4, v4)
        q = pin.integrate(model, q, dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))
        v = v + dt / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        yield q, v


def _momentum(robot, q, v):
    """(p_W (3,), L_c_W (3,)): linear momentum and angular momentum about the CoM, world axes."""
    h = pin.computeCentroidalMomentum(robot.model, robot.create_data(), q, v)
    return h.linear.copy(), h.angular.copy()


def _start(robot, seed):
    rng = np.random.default_rng(seed)
    return random_state(robot, rng, s_min_J_floor=0.05, v_scale=0.3)


def _max_linear_drift(robot, q, v, dt, n, project, f_c=np.zeros(3)):
    p0, _ = _momentum(robot, q, v)
    worst = 0.0
    for k, (qk, vk) in enumerate(_reduced_euler(robot, q, v, f_c, np.zeros(robot.nv - 3), dt, n, project), start=1):
        p, _ = _momentum(robot, qk, vk)
        worst = max(worst, np.linalg.norm(p - (p0 + f_c * k * dt)) / np.linalg.norm(p0))
    return worst


def test_reduced_path_conserves_linear_momentum_to_round_off(ur3):
    q, v = _start(ur3, seed=43)
    within("linear momentum, dt 1e-3, every step", _max_linear_drift(ur3, q, v, 1e-3, 300, True), 1e-13, measured=2.0e-15)
    within("linear momentum, dt 0.03, every step", _max_linear_drift(ur3, q, v, 0.03, 100, True), 1e-13, measured=2.5e-15)
    f_c = np.array([0.3, -0.2, 0.5])  # [N]
    within("p - (p0 + f_c t), dt 0.03", _max_linear_drift(ur3, q, v, 0.03, 100, True, f_c), 1e-13, measured=1.9e-15)


def test_without_projection_the_drift_is_first_order(ur3):
    """Negative control: the un-projected step drifts, and halving dt halves the drift."""
    q, v = _start(ur3, seed=43)
    T = 0.6  # [s]
    drift = [_max_linear_drift(ur3, q, v, dt, round(T / dt), False) for dt in (0.01, 0.005)]
    assert drift[0] > 1e-6, f"the un-projected drift {drift[0]:.2e} should be far above round-off"
    ratio = drift[1] / drift[0]
    within("first-order drift ratio |r - 0.5|", abs(ratio - 0.5), 0.1, measured=1.9e-3)


def test_free_motion_conserves_momentum(ur3):
    q, v = _start(ur3, seed=40)
    p0, L0 = _momentum(ur3, q, v)
    zeros = np.zeros(ur3.nv)
    dt, n = 1e-3, 500
    worst_p, worst_L, worst_vc = 0.0, 0.0, 0.0
    for q, v in _rk4(ur3, q, v, zeros[:3], zeros[3:], dt, n):
        p, L = _momentum(ur3, q, v)
        worst_p = max(worst_p, np.linalg.norm(p - p0) / np.linalg.norm(p0))
        worst_L = max(worst_L, np.linalg.norm(L - L0) / np.linalg.norm(L0))
        d = circumcentroidal(ur3, q, v)
        worst_vc = max(worst_vc, np.linalg.norm(d.mass * d.v_c - p) / np.linalg.norm(p0))
    # Truncation level of RK4 at dt 1e-3 (R3 of docs/reliability.md: 1.6e-7 at dt 3e-3).
    within("RK4 linear momentum drift, every step", worst_p, 1e-7, measured=3.2e-9)
    within("RK4 angular momentum drift, every step", worst_L, 1e-7, measured=2.3e-9)
    within("m v_c vs centroidal momentum", worst_vc, 1e-13, measured=6.8e-16)


def test_com_force_changes_momentum_by_impulse(ur3):
    q, v = _start(ur3, seed=41)
    p0, _ = _momentum(ur3, q, v)
    f_c = np.array([0.3, -0.2, 0.5])  # [N]
    dt, n = 1e-3, 300
    worst = 0.0
    for k, (q, v) in enumerate(_rk4(ur3, q, v, f_c, np.zeros(ur3.nv - 3), dt, n), start=1):
        p, _ = _momentum(ur3, q, v)
        worst = max(worst, np.linalg.norm(p - (p0 + f_c * k * dt)) / np.linalg.norm(f_c * n * dt))
    within("RK4 p(t) - (p0 + f_c t)", worst, 1e-5, measured=1.2e-7)


def test_bus_torque_moves_angular_but_not_linear_momentum(ur3):
    """Negative control: the angular-momentum bound above must fail under a bus torque."""
    q, v = _start(ur3, seed=42)
    p0, L0 = _momentum(ur3, q, v)
    F_breve = np.zeros(ur3.nv - 3)
    F_breve[:3] = [0.0, 0.0, 0.05]  # bus torque [N m]
    worst_p = 0.0
    for q, v in _reduced_euler(ur3, q, v, np.zeros(3), F_breve, 1e-3, 200):
        p, L = _momentum(ur3, q, v)
        worst_p = max(worst_p, np.linalg.norm(p - p0) / np.linalg.norm(p0))
    within("linear momentum under a bus torque", worst_p, 1e-13, measured=1.9e-15)
    assert np.linalg.norm(L - L0) / np.linalg.norm(L0) > 1e-3, "a bus torque must change the angular momentum"


def test_reconstruction_at_the_old_configuration_needs_the_gamma_rate_term(ur3):
    """v+ = Gamma(q)^-1 y+ alone implies the acceleration Gamma^-1 y_dot, off by the O(1)
    fictitious term Gamma^-1 Gamma_dot v; with ``gamma_rate_corrected`` it is ABA's."""
    rng = np.random.default_rng(44)
    dt = 1e-3
    worst_fixed, worst_term = 0.0, 0.0
    for _ in range(20):
        q, v = random_state(ur3, rng, s_min_J_floor=0.05)
        d = circumcentroidal(ur3, q, v)
        F = 0.01 * rng.standard_normal(ur3.nv)  # small, so Coriolis terms matter
        y_new = d.y + dt * reduced_acceleration(d, F[:3], F[3:])
        a_ref = pin.aba(ur3.model, ur3.create_data(), q, v, d.Gamma.T @ F)
        a_fixed = (reconstruct_velocity(d, gamma_rate_corrected(d, y_new, dt)).v - v) / dt
        a_naive = (reconstruct_velocity(d, y_new).v - v) / dt
        worst_fixed = max(worst_fixed, np.linalg.norm(a_fixed - a_ref) / np.linalg.norm(a_ref))
        # The naive step's error is exactly the fictitious term, which does not scale with dt.
        fictitious = d.Gamma_inv @ (d.Gamma_dot @ v)
        assert np.linalg.norm(fictitious) > 1e-2 * np.linalg.norm(a_ref)
        worst_term = max(worst_term, np.linalg.norm(a_naive - a_ref - fictitious) / np.linalg.norm(fictitious))
    within("corrected implied acceleration vs ABA", worst_fixed, 1e-9, measured=3.8e-13)
    within("naive error = Gamma^-1 Gamma_dot v", worst_term, 1e-9, measured=8.9e-13)
