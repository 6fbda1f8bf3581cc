"""The compiled multibody step (breve.sim.plants._aba, _liegroup, _rk4) against Pinocchio and against physics.

Pinocchio is the independent reference for ABA, integrate and Jlog6(exp6(.)); where Pinocchio's
own Jlog6 loses digits (|omega| in ~1e-4 .. 1e-2, and near pi) the reference is the Bernoulli
series of dexp^-1 instead. One RK4 step is compared with the Python plant's, and the physics
checks (momentum of a free-floating run, order 4 by step halving) involve no Pinocchio dynamics.
Every tolerance is commented with the value measured when it was set.
"""

from __future__ import annotations

from fractions import Fraction
from math import factorial

import numpy as np
import pinocchio as pin
import pytest

from breve.model import load_robot
from breve.sim.plants import _aba, _liegroup, _rk4, _tree
from breve.sim.plants.multibody import PinocchioPlant

#: Joint limits for a step that starts off every stop (rk4_step reads them only on a stop).
NO_STOP = np.zeros(0)

ROBOTS = ["ur3_box", "ur5_box", "ur3_7_box", "xarm7_box"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def random_state(robot, rng):
    """Random joint angles within limits (and within +-pi), unit quaternion, v ~ N(0, 1),
    tau ~ N(0, 10)."""
    m = robot.model
    q = np.empty(m.nq)
    q[:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(np.maximum(robot.lower_limit, -np.pi), np.minimum(robot.upper_limit, np.pi))
    return q, rng.normal(size=m.nv), rng.normal(scale=10.0, size=m.nv)


def mission_state(robot, rng):
    """Near the nominal pose, slow base (0.05 m/s, 0.05 rad/s), arm rates 0.3 rad/s, a base
    wrench ~ 1 N (N m) and arm torques ~ 0.05 N m (the wrists' inertias are ~1e-4 kg m^2)."""
    nv = robot.model.nv
    q = robot.q_nominal.copy()
    q[:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] += rng.normal(scale=0.3, size=nv - 6)
    v = np.r_[rng.normal(scale=0.05, size=6), rng.normal(scale=0.3, size=nv - 6)]
    return q, v, np.r_[rng.normal(size=6), rng.normal(scale=0.05, size=nv - 6)]


def _hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _bernoulli(n):
    B = [Fraction(1)] + [Fraction(0)] * n
    for k in range(1, n + 1):
        B[k] = -sum(Fraction(factorial(k), factorial(j) * factorial(k - j + 1)) * B[j] for j in range(k))
    return [float(b) for b in B]


_B = _bernoulli(40)


def dexp_inv_series(xi):
    """Reference ``Jlog6(exp6(xi)) = sum_n B_n / n! (-ad_xi)^n`` (no cancellation; |xi| <~ 1)."""
    ad = np.zeros((6, 6))
    ad[:3, :3] = ad[3:, 3:] = _hat(xi[3:])
    ad[:3, 3:] = _hat(xi[:3])
    J, P = np.zeros((6, 6)), np.eye(6)
    for n in range(41):
        J += _B[n] / factorial(n) * P
        P = P @ -ad
    return J


# -- ABA ----------------------------------------------------------------------------------------


def test_aba_matches_pinocchio(robot):
    m = robot.model
    data, tree = m.createData(), _tree.tree_of(m)
    rng = np.random.default_rng(10)
    worst = 0.0
    for _ in range(200):
        q, v, tau = random_state(robot, rng)
        a = _aba.aba(*tree, q, v, tau)
        a_pin = pin.aba(m, data, q, v, tau)
        worst = max(worst, np.max(np.abs(a - a_pin)) / np.max(np.abs(a_pin)))
    assert worst <= 1e-13  # measured 5e-16 .. 1.6e-15 (xarm7_box) over 200 states


def _toy_model(rng):
    """Free flyer, an unaligned revolute, RY, and a branch (RX on the base), with gravity and
    armature: the general cases the robots do not exercise."""
    m = pin.Model()

    def inertia():
        A = rng.normal(size=(3, 3))
        return pin.Inertia(rng.uniform(1.0, 5.0), 0.2 * rng.normal(size=3), A @ A.T + 0.1 * np.eye(3))

    def placement():
        return pin.SE3(pin.exp3(rng.normal(size=3)), 0.3 * rng.normal(size=3))

    axis = rng.normal(size=3)
    j1 = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    j2 = m.addJoint(j1, pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis)), placement(), "a")
    j3 = m.addJoint(j2, pin.JointModelRY(), placement(), "b")
    j4 = m.addJoint(j1, pin.JointModelRX(), placement(), "c")
    for j in (j1, j2, j3, j4):
        m.appendBodyToJoint(j, inertia(), pin.SE3.Identity())
    m.gravity = pin.Motion(np.r_[0.0, 0.0, -9.81, 0.0, 0.0, 0.0])
    m.armature = rng.uniform(0.0, 0.5, size=m.nv)
    return m


def test_aba_general_tree_gravity_armature():
    rng = np.random.default_rng(11)
    m = _toy_model(rng)
    data, tree = m.createData(), _tree.tree_of(m)
    worst = 0.0
    for _ in range(100):
        q = pin.randomConfiguration(m, -np.ones(m.nq), np.ones(m.nq))
        v, tau = rng.normal(size=m.nv), rng.normal(scale=10.0, size=m.nv)
        a_pin = pin.aba(m, data, q, v, tau)
        worst = max(worst, np.max(np.abs(_aba.aba(*tree, q, v, tau) - a_pin)) / np.max(np.abs(a_pin)))
    assert worst <= 1e-13  # measured 1.2e-15


def test_tree_of_refuses_other_joints():
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    m.addJoint(j, pin.JointModelPX(), pin.SE3.Identity(), "slider")
    with pytest.raises(ValueError, match="JointModelPX"):
        _tree.tree_of(m)


# -- Lie-group maps -----------------------------------------------------------------------------


@pytest.mark.parametrize("scale", [0.0, 1e-300, 1e-12, 1e-8, 1e-5, 1.3e-4, 1e-3, 1.05e-2, 0.1, 1.0, 3.0])
def test_integrate_matches_pinocchio(scale):
    """Through both Taylor branches of Pinocchio's exp6 (|w| < 1.2e-4) and exp3 (|w|^2 < 1.2e-4)."""
    robot = load_robot("ur5_box")
    m, tree = robot.model, _tree.tree_of(robot.model)
    rng = np.random.default_rng(12)
    lo, hi = np.r_[-np.ones(7), robot.lower_limit], np.r_[np.ones(7), robot.upper_limit]
    worst = 0.0
    for _ in range(100):
        q = pin.randomConfiguration(m, lo, hi)
        dq = scale * rng.normal(size=m.nv)
        worst = max(worst, np.max(np.abs(_liegroup.integrate(tree.joint, q, dq) - pin.integrate(m, q, dq))))
    assert worst <= 1e-15  # measured <= 2.2e-16 at every scale


@pytest.mark.parametrize("scale", [0.0, 1e-12, 1e-8, 1e-6, 0.05, 0.3, 0.49, 0.51, 1.0, 2.0])
def test_jlog6_exp6_matches_pinocchio(scale):
    """Where Pinocchio's Jlog6 is itself accurate: its Taylor branch (|w| < 1.2e-4 with a trace
    that rounds to 3) and |w| >= ~0.05, away from pi."""
    rng = np.random.default_rng(13)
    worst = 0.0
    for _ in range(200):
        xi = scale * rng.normal(size=6)
        if np.linalg.norm(xi[3:]) > 3.0:  # near pi Pinocchio's log3 loses digits (1e-13 at 3.1)
            continue
        worst = max(worst, np.max(np.abs(_liegroup.jlog6_exp6(xi) - pin.Jlog6(pin.exp6(xi)))))
    assert worst <= 1e-13  # measured <= 1.5e-14 (scale 2.0), <= 1.1e-16 for the tiny scales


@pytest.mark.parametrize("scale", [1e-5, 1e-4, 3e-4, 1e-3, 1e-2, 0.05, 0.3, 0.6])
def test_jlog6_exp6_against_series(scale):
    """In the band where Pinocchio's Jlog6 cancels (it is off by up to 1.4e-8 at |xi| ~ 3e-4,
    measured), the Bernoulli series of dexp^-1 is the reference."""
    rng = np.random.default_rng(14)
    worst = 0.0
    for _ in range(100):
        xi = scale * rng.normal(size=6)
        worst = max(worst, np.max(np.abs(_liegroup.jlog6_exp6(xi) - dexp_inv_series(xi))))
    assert worst <= 1e-14  # measured <= 1.1e-15 (scale 0.6), 1.1e-16 .. 2.2e-16 below


def test_jlog6_exp6_inverts_jexp6():
    rng = np.random.default_rng(15)
    for _ in range(100):
        xi = rng.normal(size=6)
        if np.linalg.norm(xi[3:]) > 3.0:
            continue
        residual = _liegroup.jlog6_exp6(xi) @ pin.Jexp6(xi) - np.eye(6)
        assert np.max(np.abs(residual)) <= 1e-13  # measured <= 5.6e-15


# -- RK4 ----------------------------------------------------------------------------------------


def _rk4_reference(m, data, q0, v0, tau, h, pinocchio_jlog6=False):
    """The plant's scheme from Pinocchio's ABA and integrate, with the series dexp^-1 (accurate
    where Pinocchio's Jlog6 is not, at stage points |xi| ~ h |v|), or with Pinocchio's
    ``Jlog6(exp6(xi))`` (the plant's Python implementation before the compiled one)."""

    def rate(xi, w):
        k = w.copy()
        J = pin.Jlog6(pin.exp6(xi[:6])) if pinocchio_jlog6 else dexp_inv_series(xi[:6])
        k[:6] = J @ w[:6]
        return k

    def acc(xi, v):
        return pin.aba(m, data, pin.integrate(m, q0, xi), v, tau).copy()

    a1 = acc(np.zeros(m.nv), v0)
    v2 = v0 + 0.5 * h * a1
    xi = 0.5 * h * v0
    a2 = acc(xi, v2)
    k2 = rate(xi, v2)
    v3, xi = v0 + 0.5 * h * a2, 0.5 * h * k2
    a3 = acc(xi, v3)
    k3 = rate(xi, v3)
    v4, xi = v0 + h * a3, h * k3
    a4 = acc(xi, v4)
    k4 = rate(xi, v4)
    w = h / 6.0
    return pin.integrate(m, q0, w * (v0 + 2.0 * (k2 + k3) + k4)), v0 + w * (a1 + 2.0 * (a2 + a3) + a4)


def test_rk4_step_matches_plant(robot):
    m, h = robot.model, 0.015
    data, tree = m.createData(), _tree.tree_of(m)
    plant = PinocchioPlant(robot, h)
    rng = np.random.default_rng(16)
    worst_plant, worst_ref = np.zeros(2), np.zeros(2)
    for _ in range(20):
        q, v, tau = mission_state(robot, rng)
        qa, va = _rk4.rk4_step(*tree, q, v, tau, h, False, NO_STOP, NO_STOP)
        assert all(np.array_equal(x, y) for x, y in zip(plant._rk4(q, v, tau, h), (qa, va)))  # the plant's step
        for worst, (qb, vb) in ((worst_plant, _rk4_reference(m, data, q, v, tau, h, pinocchio_jlog6=True)),
                                (worst_ref, _rk4_reference(m, data, q, v, tau, h))):
            worst[0] = max(worst[0], np.max(np.abs(qa - qb)) / np.max(np.abs(qb)))
            worst[1] = max(worst[1], np.max(np.abs(va - vb)) / np.max(np.abs(vb)))
    # against the scheme on Pinocchio's Jlog6 (the plant before it was compiled): q differs by
    # Pinocchio's Jlog6 rounding at |xi| ~ 1e-3 (measured
    # 2.1e-13 .. 1.6e-12 relative on q, 1.6e-16 .. 5.6e-16 on v)
    assert worst_plant[0] <= 1e-11 and worst_plant[1] <= 1e-14
    # against the same scheme with an accurate dexp^-1: measured <= 1.9e-16 (q), 5.6e-16 (v)
    assert worst_ref[0] <= 1e-14 and worst_ref[1] <= 1e-14


def _momentum(m, data, q, v):
    """Centroidal momentum [linear; angular] in world axes (conserved in free fall, tau_B = 0)."""
    return pin.computeCentroidalMomentum(m, data, q, v).vector.copy()


def test_free_floating_momentum_conserved():
    """Arm torques are internal: with no base wrench and no gravity the system's momentum holds;
    RK4 keeps it to its truncation error (fourth order: halving h divides the drift by ~16).
    The held 0.05 N m torques spin ur5_box's wrist_3 (3.4e-4 kg m^2 about its axis) to 48 rad/s
    in the second, which sets the drift."""
    robot = load_robot("ur5_box")
    m = robot.model
    drift = {}
    for h, n in ((0.015, 67), (0.0075, 134)):  # ~1 s
        data, tree = m.createData(), _tree.tree_of(m)
        rng = np.random.default_rng(17)
        q, v, _ = mission_state(robot, rng)
        tau = np.r_[np.zeros(6), rng.normal(scale=0.05, size=m.nv - 6)]
        h0 = _momentum(m, data, q, v)
        for _ in range(n):
            q, v = _rk4.rk4_step(*tree, q, v, tau, h, False, NO_STOP, NO_STOP)
        drift[h] = np.max(np.abs(_momentum(m, data, q, v) - h0)) / np.max(np.abs(h0))
    # relative to max |h|; measured 1.2e-6 at h = 0.015 s (2.7e-11 when the file's 0.6 m wrist
    # cylinders, 100 times the inertia, kept the wrists slow), 8.7e-8 at h / 2: ratio 13.5
    assert drift[0.015] <= 1e-5
    assert drift[0.015] / drift[0.0075] >= 8.0


def test_rk4_order_four():
    """Error at T = 0.24 s against a run at h/8 of the finest: log-log slope ~4."""
    robot = load_robot("ur3_box")
    m = robot.model
    tree = _tree.tree_of(m)
    rng = np.random.default_rng(18)
    q0, v0, tau = mission_state(robot, rng)

    def run(n):
        q, v = q0, v0
        for _ in range(n):
            q, v = _rk4.rk4_step(*tree, q, v, tau, 0.24 / n, False, NO_STOP, NO_STOP)
        return q, v

    q_ref, v_ref = run(256)
    steps = np.array([4, 8, 16, 32])
    errors = []
    for n in steps:
        q, v = run(n)
        errors.append(np.linalg.norm(np.r_[pin.difference(m, q_ref, q), v - v_ref]))
    slope = -np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 3.8 <= slope <= 4.3  # measured 4.02 (errors 4.4e-4 .. 1.0e-7, pairwise 4.04, 4.02, 4.01)


# -- run_free -----------------------------------------------------------------------------------


def test_run_free_steps_and_stops():
    robot = load_robot("ur3_box")
    m, h = robot.model, 0.015
    tree = _tree.tree_of(m)
    rng = np.random.default_rng(19)
    q0, v0, tau = mission_state(robot, rng)
    lower, upper = robot.lower_limit, robot.upper_limit

    # free: n steps, each bit-identical to rk4_step
    q, v = q0, v0
    for _ in range(3):
        q, v = _rk4.rk4_step(*tree, q, v, tau, h, False, NO_STOP, NO_STOP)
    q_run, v_run, k = _rk4.run_free(*tree, q0, v0, tau, h, 3, lower, upper, _rk4.NO_WHEELS, False)
    assert k == 3 and np.array_equal(q_run, q) and np.array_equal(v_run, v)

    # a stop put between the third step's start and end on an arm joint that passes there
    q, v, theta = q0, v0, [q0[7:]]
    for _ in range(3):
        q, v = _rk4.rk4_step(*tree, q, v, tau, h, False, NO_STOP, NO_STOP)
        theta.append(q[7:])
    theta = np.array(theta)
    j = int(np.argmax(theta[3] - theta[:3].max(axis=0)))
    assert theta[3, j] > theta[:3, j].max()
    up = upper.copy()
    up[j] = 0.5 * (theta[:3, j].max() + theta[3, j])
    q2, v2, _ = _rk4.run_free(*tree, q0, v0, tau, h, 2, lower, upper, _rk4.NO_WHEELS, False)
    q_run, v_run, k = _rk4.run_free(*tree, q0, v0, tau, h, 10, lower, up, _rk4.NO_WHEELS, False)
    assert k == 2 and np.array_equal(q_run, q2) and np.array_equal(v_run, v2)

    # starting on a stop: nothing done
    on = upper.copy()
    on[0] = q0[7]
    q_run, v_run, k = _rk4.run_free(*tree, q0, v0, tau, h, 5, lower, on, _rk4.NO_WHEELS, False)
    assert k == 0 and np.array_equal(q_run, q0) and np.array_equal(v_run, v0)


_INTERPRETED = """
import sys, numpy as np
from breve.model import load_robot
from breve.sim.plants import _aba, _liegroup, _rk4, _tree
data = dict(np.load(sys.argv[1]))
robot = load_robot("ur3_box")
tree = _tree.tree_of(robot.model)
q, v, tau, lower, upper = data["q"], data["v"], data["tau"], data["lower"], data["upper"]
out = {"a": _aba.aba(*tree, q, v, tau)}
out["q1"], out["v1"] = _rk4.rk4_step(*tree, q, v, tau, 0.015, False, lower, upper)
qs = q.copy(); qs[8] = upper[1]  # the shoulder on its upper stop, pushed into it
out["qs"], out["vs"] = _rk4.rk4_step(*tree, qs, np.r_[v[:7], 0.0, v[8:]], tau, 0.015, True, lower, upper)
np.savez(sys.argv[2], **out)
"""


def test_interpreted_fallback_agrees(tmp_path):
    """``NUMBA_DISABLE_JIT=1`` runs the same source in the interpreter (the explicit fallback):
    ABA and an RK4 step, off and on a joint stop, to the bit as compiled (no fast-math: the
    compiled code keeps Python's order of operations)."""
    import os
    import subprocess
    import sys

    robot = load_robot("ur3_box")
    q, v, tau = mission_state(robot, np.random.default_rng(31))
    tau[7] = 20.0  # [N m] pushes the shoulder into its upper stop
    lower, upper = np.ascontiguousarray(robot.lower_limit), np.ascontiguousarray(robot.upper_limit)
    np.savez(tmp_path / "in.npz", q=q, v=v, tau=tau, lower=lower, upper=upper)
    subprocess.run([sys.executable, "-c", _INTERPRETED, str(tmp_path / "in.npz"), str(tmp_path / "out.npz")],
                   check=True, env={**os.environ, "NUMBA_DISABLE_JIT": "1"})
    got = np.load(tmp_path / "out.npz")
    tree = _tree.tree_of(robot.model)
    want = {"a": _aba.aba(*tree, q, v, tau)}
    want["q1"], want["v1"] = _rk4.rk4_step(*tree, q, v, tau, 0.015, False, lower, upper)
    qs = q.copy()
    qs[8] = upper[1]
    want["qs"], want["vs"] = _rk4.rk4_step(*tree, qs, np.r_[v[:7], 0.0, v[8:]], tau, 0.015, True, lower, upper)
    assert want["vs"][7] == 0.0  # held on its stop by the resting torque
    for key, value in want.items():
        np.testing.assert_array_equal(got[key], value, err_msg=key)  # measured: every entry equal
