"""Physics of the multibody plant (Pinocchio ABA + Lie-group RK4) and the digital controller.

Every number here is a measurement of the plant, never a quantity the code imposes: the plant
projects nothing onto a conserved quantity (R3 of docs/reliability.md), so momentum, Newton's law and the
one-step damping multipliers are what the integrator and the held commands actually give. Each
bound sits next to the value measured when it was set (``RELTOL_SCALE=0`` prints the residuals).

1. Convergence order of ``PinocchioPlant.run`` on a tumbling robot under a held force (R5 of
   docs/reliability.md on the plant itself): log-log fitted order and Drake's halving ratio, for
   rk4 and euler.
2. Free flight with an internal joint PD held per period: linear momentum and angular momentum
   about the CoM at every period, at RK4 truncation level and ~16x smaller per halving; a
   thruster must break the bound (negative control).
3. Newton's law for the CoM under a held bus-frame thrust: ``m dv_c = int R_WB(t) f_B dt``.
4. One-step multipliers of single damping modes of ``M_breve^-1 D_breve`` under the held command
   on the multibody plant: ``1 - dt mu`` (explicit) and ``1 / (1 + dt mu)`` (implicit).
5. With the controller at a rising rate the multibody plant approaches the reduced plant, at
   first order in ``controller.dt``.
6. The legacy law's period-2 ripple on the multibody plant; none on the reference mission.
7. Held commands within their actuator limits, and the saturation flags where they sit at them.
8. Joint hard stops: an impact, a joint pressed into its stop and two simultaneous stops leave
   the momentum at the RK4 level and no outward rate.
"""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from conftest import SPECS
from scipy.integrate import simpson
from scipy.linalg import eigh
from tolerance import within

import breve
from breve.diagnostics import direction_evidence
from breve.dynamics import circumcentroidal
from breve.inspection import load_target
from breve.damping_laws import ReducedDynamics
from breve.model import load_robot
from breve.runlog import open_run
from breve.sim.loop import StabilityWarning, prepare
from breve.sim.plants import PinocchioPlant
from breve.spec import load_spec

URDF = Path(breve.__file__).resolve().parent / "model" / "robots" / "ur3_box.urdf"
FRAMES = ["robot.bus_frame=bus", "robot.ee_frame=flange", "robot.camera_frame=camera"]
DT = 0.03  # the reference control period [s]
H_DEFAULT = 0.015  # the plant step when plant.dt is null (DEFAULT_SUBSTEPS = 2)
MEASURED_IMPACT = (6.6e-14, 6.0e-15)  # the contact time is located by the secant method
MEASURED_PRESSED = (2.7e-7, 2.3e-7, 8.6e-8)  # p, L relative; CoM [m]; free flight: ~1e-6
MEASURED_TWO = 6.8e-10


# ------------------------------------------------------------------------------ helpers
def _tumbling_state(robot, rng, omega: float = 1.0, rate: float = 0.5):
    """(q, v): bus anywhere, any attitude, joints away from their stops; |omega_B| = ``omega``
    [rad/s], bus linear velocity ~0.1 m/s, joint rates ~``rate`` rad/s."""
    q = robot.q_nominal.copy()
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.standard_normal(4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(-2.0, 2.0, robot.n_arm)
    w = rng.standard_normal(3)
    v = np.concatenate([0.1 * rng.standard_normal(3), omega * w / np.linalg.norm(w),
                        rate * rng.standard_normal(robot.n_arm)])
    return q, v


def _state_error(model, a, b) -> float:
    """|(q_a - q_b, v_a - v_b)| with the configuration difference taken on the group."""
    return float(np.linalg.norm(np.concatenate([pin.difference(model, a.q, b.q), a.v - b.v])))


def _momentum(model, data, q, v) -> np.ndarray:
    """(6,) [p_W; L_c]: linear momentum and angular momentum about the CoM, world axes (Pinocchio)."""
    h = pin.computeCentroidalMomentum(model, data, q, v)
    return np.concatenate([h.linear, h.angular])


def _order(hs, errs) -> float:
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


def _bus_rotation(q) -> np.ndarray:
    return pin.Quaternion(q[3:7]).toRotationMatrix()


def _urdf_copy(path: Path, edit) -> Path:
    """Write ``edit(text)`` of the shipped UR3 URDF to ``path``."""
    path.write_text(edit(URDF.read_text()))
    return path


def _mission(out: Path, spec: str, overrides: list[str]):
    res = breve.run(SPECS / spec, out=out, overrides=overrides)
    assert res.status == "complete", (spec, overrides, res.outcome)
    return open_run(res.run_dir)


# ------------------------------------------------------------------------------ 1. convergence order
@pytest.mark.parametrize("integrator, h0, nominal, tol, measured", [
    ("rk4", 0.03, 4, 0.3, 3.951),
    ("euler", 0.01, 1, 0.1, 1.004),
])
def test_plant_convergence_order(ur3, integrator, h0, nominal, tol, measured):
    """Tumbling robot (|omega| = 1 rad/s) under a held random generalized force over 0.3 s, at
    h0, h0/2, h0/4, h0/8 against rk4 at h0/128. Measured errors: rk4 (h0 0.03) 8.2e-6 .. 2.2e-9,
    euler (h0 0.01) 3.3e-2 .. 4.0e-3; halving ratios rk4 15.1, 15.5, 15.7, euler 2.010, 2.005,
    2.003; fitted orders 3.951 and 1.004."""
    model = ur3.model
    rng = np.random.default_rng(1)
    q, v = _tumbling_state(ur3, rng)
    tau = pin.crba(model, model.createData(), q) @ rng.standard_normal(ur3.nv)  # accelerations ~1
    T = 0.3
    hs = [h0 / 2 ** k for k in range(4)]
    ref = PinocchioPlant(ur3, 0.03 / 128, "rk4").run(q, v, tau, T)
    errs = [_state_error(model, PinocchioPlant(ur3, h, integrator).run(q, v, tau, T), ref) for h in hs]
    assert errs[-1] > 1e3 * 1e-15 * np.linalg.norm(ref.v), f"finest error {errs[-1]:.1e} is at round-off"
    p = _order(hs, errs)
    within(f"{integrator} fitted order - {nominal}", abs(p - nominal), tol, measured=abs(measured - nominal))
    for e, e_half in zip(errs, errs[1:]):  # Drake's halving check
        r = e / e_half
        assert 2 ** nominal / 4 <= r <= 4 * 2 ** nominal, f"{integrator} halving ratio {r:.3f} (errors {errs})"


# ------------------------------------------------------------------------------ 2. free flight
def _free_flight(robot, h, n_periods, integrator="rk4", f_B=None, seed=2):
    """Max relative drift of p and of L_c over every period of a free flight: thrusters and
    wheels off (unless ``f_B``), a joint PD to a moving reference computed once per 0.03 s and
    held. The PD acts through the free-floating arm inertia (the Schur complement of the bus
    block), so a 5 rad/s bandwidth stays well inside the hold's stability limit."""
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(seed)
    q, v = _tumbling_state(robot, rng)
    theta0 = q[7:].copy()
    periods = np.array([2.0, 3.0, 2.5, 1.5, 1.7, 1.3])  # [s]
    wn, zeta = 5.0, 0.7
    plant = PinocchioPlant(robot, h, integrator)
    H0 = _momentum(model, data, q, v)
    worst_p = worst_L = 0.0
    for k in range(n_periods):
        t = k * DT
        M = pin.crba(model, data, q)
        H_arm = M[6:, 6:] - M[6:, :6] @ np.linalg.solve(M[:6, :6], M[:6, 6:])
        ref = theta0 + 0.5 * np.sin(2 * np.pi * t / periods)
        tau = np.zeros(robot.nv)
        tau[6:] = H_arm @ (wn ** 2 * (ref - q[7:]) - 2 * zeta * wn * v[6:])
        if f_B is not None:
            tau[:3] = f_B
        step = plant.run(q, v, tau, DT)
        q, v = step.q, step.v
        H = _momentum(model, data, q, v)
        worst_p = max(worst_p, np.linalg.norm(H[:3] - H0[:3]) / np.linalg.norm(H0[:3]))
        worst_L = max(worst_L, np.linalg.norm(H[3:] - H0[3:]) / np.linalg.norm(H0[3:]))
    assert np.abs(v[6:]).max() > 0.1, "the arm must still be moving at the end"
    return worst_p, worst_L


def test_free_flight_momentum_drift_is_rk4_truncation(ur3):
    """5000 periods (150 s, 10^4 plant steps at the default h = 0.015 s), |omega_B| = 1 rad/s.
    Measured at h: p 2.7e-6, L 6.3e-7 (R3 of docs/reliability.md asks 1e-6 at a 5x smaller step);
    at h/2: 1.9e-7, 3.9e-8 (ratios 13.9, 16.4)."""
    n = 5000
    p1, L1 = _free_flight(ur3, H_DEFAULT, n)
    p2, L2 = _free_flight(ur3, H_DEFAULT / 2, n)
    within("rk4 linear momentum drift, every period, h 0.015", p1, 2e-5, measured=2.7e-6)
    within("rk4 angular momentum (CoM) drift, every period, h 0.015", L1, 5e-6, measured=6.3e-7)
    # Measured, not imposed: far above round-off, and fourth order (Drake's [2^4/4, 4 2^4]).
    assert min(p2, L2) > 1e-11, f"drift at h/2 ({p2:.1e}, {L2:.1e}) should be far above round-off"
    for name, a, b, measured in (("linear", p1, p2, 13.9), ("angular", L1, L2, 16.4)):
        assert 4.0 <= a / b <= 64.0, f"{name} drift ratio {a / b:.2f} per halving (measured {measured})"


def test_free_flight_euler_drift_is_first_order(ur3):
    """Semi-implicit Euler plant: drift(h/2) / drift(h) near 1/2 (R3 of docs/reliability.md).
    Measured at h = 3e-3 over 300 periods (9 s): p 5.3e-2 -> 2.6e-2 (0.494), L 2.7e-2 -> 1.4e-2
    (0.499)."""
    n = 300
    p1, L1 = _free_flight(ur3, 0.003, n, "euler")
    p2, L2 = _free_flight(ur3, 0.0015, n, "euler")
    within("euler linear drift ratio - 1/2", abs(p2 / p1 - 0.5), 0.1, measured=6.4e-3)
    within("euler angular drift ratio - 1/2", abs(L2 / L1 - 0.5), 0.1, measured=7.9e-4)


def test_thruster_breaks_the_free_flight_bound(ur3):
    """Negative control: 0.05 N of bus-frame thrust over 3 s. Measured linear drift 2.6e-2 (the
    momentum bound above is 2e-5); the angular momentum about the CoM moves too (1.1e-2)."""
    p, L = _free_flight(ur3, H_DEFAULT, 100, f_B=np.array([0.05, 0.0, 0.0]))
    assert p > 1e-3, f"an external force must change the linear momentum, drift {p:.2e} (measured 2.6e-2)"
    assert L > 1e-3, f"thrust off the CoM must change L_c, drift {L:.2e} (measured 1.1e-2)"


# ------------------------------------------------------------------------------ 3. Newton's law
def _pushed(robot, f_B, h, T, tau_rest=None):
    """Start at rest at the nominal configuration; hold ``[f_B; tau_rest]`` for ``T``. Returns
    (delta p, impulse int R_WB(t) f_B dt by Simpson over the plant steps, bus rotation angle)."""
    model, data = robot.model, robot.model.createData()
    q0, v0 = robot.q_nominal.copy(), np.zeros(robot.nv)
    tau = np.concatenate([f_B, np.zeros(robot.nv - 3) if tau_rest is None else tau_rest])
    plant = PinocchioPlant(robot, h)
    q, v, forces = q0, v0, [_bus_rotation(q0) @ f_B]
    for _ in range(int(round(T / h))):
        step = plant.run(q, v, tau, h)
        q, v = step.q, step.v
        forces.append(_bus_rotation(q) @ f_B)
    dp = _momentum(model, data, q, v)[:3] - _momentum(model, data, q0, v0)[:3]
    angle = float(np.linalg.norm(pin.log3(_bus_rotation(q0).T @ _bus_rotation(q))))
    return dp, simpson(np.array(forces), dx=h, axis=0), angle


def test_newton_law_for_the_com_under_held_thrust(ur3):
    """m (v_c(T) - v_c(0)) = int_0^T R_WB(t) f_B dt, from rest, arm joints unactuated, T = 0.3 s.

    The bus does rotate: a bus force pushes the passive arm, whose reaction turns the bus
    (0.0133 rad in 0.3 s), so ``R_WB(0) f_B T`` is off by 4.4e-3 relative; the impulse with the
    true attitude holds to the integrator's accuracy: measured 9.1e-11 at h 0.015, 5.7e-12 at
    h/2 (RK4 and Simpson are both fourth order: ratio 16.0)."""
    f_B = np.array([0.3, -0.2, 0.5])  # [N]
    T = 0.3
    dp1, imp1, angle = _pushed(ur3, f_B, H_DEFAULT, T)
    dp2, imp2, _ = _pushed(ur3, f_B, H_DEFAULT / 2, T)
    scale = np.linalg.norm(f_B) * T
    e1, e2 = np.linalg.norm(dp1 - imp1) / scale, np.linalg.norm(dp2 - imp2) / scale
    within("m dv_c - int R f dt, h 0.015", e1, 1e-9, measured=9.1e-11)
    assert 4.0 <= e1 / e2 <= 64.0, f"halving ratio {e1 / e2:.2f} (measured 16.0)"
    naive = np.linalg.norm(dp1 - _bus_rotation(ur3.q_nominal) @ f_B * T) / scale
    assert angle > 1e-3 and naive > 1e3 * e1, (
        f"the passive arm turns the bus ({angle:.2e} rad, measured 1.3e-2) and R_WB(0) f_B T misses "
        f"by {naive:.2e} (measured 4.4e-3)")


def test_newton_law_without_rotation_when_the_arm_is_held_rigid(ur3):
    """Held with the inverse-dynamics torques of a rigid translation (RNEA at a = [a_B; 0; 0]),
    the whole robot translates: the bus does not turn (measured 5.3e-18 rad) and
    m dv_c = R_WB f_B T (measured 1.9e-16 relative)."""
    model = ur3.model
    a = np.zeros(ur3.nv)
    a[:3] = [0.02, -0.01, 0.03]  # bus-frame linear acceleration [m/s^2]
    tau = pin.rnea(model, model.createData(), ur3.q_nominal, np.zeros(ur3.nv), a)
    T = 0.3
    dp, _, angle = _pushed(ur3, tau[:3], H_DEFAULT, T, tau_rest=tau[3:])
    expected = _bus_rotation(ur3.q_nominal) @ tau[:3] * T
    within("bus rotation under a rigid push [rad]", angle, 1e-12, measured=5.3e-18)
    within("m dv_c - R f T, rigid push", np.linalg.norm(dp - expected) / np.linalg.norm(expected), 1e-12,
           measured=1.9e-16)


# ------------------------------------------------------------------------------ 4. one-step multipliers
@pytest.fixture(scope="module")
def reference_setups(ur3):
    """The reference mission's initial state and parts, per controller.damping."""
    out = {}
    for damping in ("explicit", "implicit"):
        spec = load_spec(SPECS / "inspection_ideal.yaml", [f"controller.damping={damping}", "controller.gains=spec"])
        out[damping] = (spec, prepare(spec, ur3, load_target(spec.target)))
    return out


def _mode_response(robot, spec, setup, mode: str, delta: float, coriolis: bool = True):
    """One period of the damping-only command on the multibody plant from ``v_breve = delta u_i``.

    ``u_i`` is an eigenvector of ``M_breve^-1 D_breve`` at the mission's initial configuration:
    ``mode`` "bus" (largest bus-rate share), "stiffest" (largest mu) or "slowest" (smallest mu).
    The command is eqs. (1)-(2) of :mod:`breve.control.digital` (``DigitalController.command``)
    with f_explicit = 0, no stiffness and f_c = 0; ``coriolis=False`` drops eq. (1)'s
    ``C_hat[3:] y`` feed-forward (a negative control). Returns (components of v_breve+ on the
    left eigenvectors / delta (nb,), i, mu_i, the law's theoretical multiplier, the command).
    """
    plant, controller = setup.plant, setup.controller
    assert isinstance(plant, PinocchioPlant) and plant.h == H_DEFAULT
    dt = spec.controller.dt
    q = setup.q0
    dyn0 = circumcentroidal(robot, q, setup.v0)
    _, D_diag = controller.law.gains(1.0)
    D = controller.law.damping_matrix(D_diag, dyn0.oMcam.rotation)
    mus, U = eigh(D, dyn0.M_breve)  # D u = mu M u, U^T M U = I
    W = U.T @ dyn0.M_breve  # left eigenvectors of M^-1 D (rows)
    share = np.linalg.norm(U[:3], axis=0) / np.linalg.norm(U, axis=0)
    i = {"bus": int(np.argmax(share)), "stiffest": int(np.argmax(mus)), "slowest": int(np.argmin(mus))}[mode]
    mu = float(mus[i])
    expected = 1.0 - dt * mu if spec.controller.damping == "explicit" else 1.0 / (1.0 + dt * mu)
    v = dyn0.Gamma_inv @ np.concatenate([np.zeros(3), delta * U[:, i]])
    dyn = circumcentroidal(robot, q, v)
    nb = robot.nv - 3
    red = ReducedDynamics(M=dyn.M_breve, D=D, f_explicit=np.zeros(nb), v=dyn.v_breve.copy(),
                          v_des=np.zeros(nb), S=np.zeros((nb, nb)))
    v_next = controller.damping.step(red, dt)
    command = controller.command(dyn, SimpleNamespace(reduced=red), v_next, np.zeros(3))
    assert not (command.wheel_saturated.any() or command.joint_saturated.any() or command.thrust_saturated.any())
    tau = command.tau
    if not coriolis:
        tau = dyn.Gamma.T @ np.concatenate([np.zeros(3), red.M @ (v_next - red.v) / dt])
    step = plant.run(q, v, tau, dt)
    y = W @ circumcentroidal(robot, step.q, step.v).v_breve / delta
    return y, i, mu, expected, command


@pytest.mark.parametrize("damping, mode, measured_rho, measured_res, measured_other", [
    ("explicit", "bus", -2.8612, 1.6e-14, 4.7e-15),
    ("explicit", "stiffest", -32.482, 4.3e-14, 9.8e-15),
    ("implicit", "bus", 0.20571, 3.1e-15, 1.4e-15),
    ("implicit", "stiffest", 0.029001, 2.2e-16, 1.0e-16),
])
def test_one_step_multiplier_of_a_damping_mode(ur3, reference_setups, damping, mode, measured_rho, measured_res,
                                               measured_other):
    """At the reference mission's initial state, v_breve = delta u_i (delta = 1e-4; the bus mode,
    mu = 128.7 1/s, dt mu = 3.861, bus share 1.000; the stiffest, mu = 1116 1/s, dt mu = 33.48,
    the wrist), the damping-only command held one 0.03 s period on the multibody plant. The u_i
    component of v_breve+ over delta (left-eigenvector projection) is the law's multiplier:
    1 - dt mu explicit, 1/(1 + dt mu) implicit. For these two modes it agrees to round-off for
    every delta up to the actuator limits (the wheels clip the explicit bus mode from delta ~ 1e-2
    on); the other modes stay unexcited (measured <= 1e-14 of delta)."""
    spec, setup = reference_setups[damping]
    y, i, mu, expected, _ = _mode_response(ur3, spec, setup, mode, 1e-4)
    assert abs(expected - measured_rho) < 1e-3 * abs(measured_rho), f"the mode moved: mu {mu:.2f}"
    within(f"{damping} {mode} mode: rho - theory", abs(y[i] - expected), 1e-9, measured=measured_res)
    within(f"{damping} {mode} mode: other modes / delta", np.linalg.norm(np.delete(y, i)), 1e-9,
           measured=measured_other)


@pytest.mark.parametrize("damping", ["explicit", "implicit"])
def test_slowest_mode_needs_the_coriolis_feedforward(ur3, reference_setups, damping):
    """The slowest mode (mu = 1.02 1/s, camera translation) is where the held command's
    nonlinear terms show: rho - theory is first order in delta (the C_hat[3:] y feed-forward of
    eq. (1) is evaluated at the period's start and held), measured 2.4e-7 at delta 1e-3 and
    2.5e-6 at 1e-2 (ratio 10.4). Without the feed-forward it is 41x larger (9.9e-6 at 1e-3)."""
    spec, setup = reference_setups[damping]
    res = {}
    for delta in (1e-3, 1e-2):
        y, i, mu, expected, _ = _mode_response(ur3, spec, setup, "slowest", delta)
        res[delta] = abs(y[i] - expected)
    y, i, _, expected, _ = _mode_response(ur3, spec, setup, "slowest", 1e-3, coriolis=False)
    without = abs(y[i] - expected)
    within(f"{damping} slowest mode: rho - theory, delta 1e-3", res[1e-3], 2e-6, measured=2.4e-7)
    within(f"{damping} slowest mode: residual ratio delta 1e-2 / 1e-3, - 10", abs(res[1e-2] / res[1e-3] - 10), 3.0,
           measured=0.4)
    assert without > 10 * res[1e-3], (
        f"dropping C_hat y should be far worse: {without:.2e} vs {res[1e-3]:.2e} (measured 41x)")


# ------------------------------------------------------------------------------ 5. multibody -> reduced
def test_multibody_plant_approaches_the_reduced_plant_as_dt_shrinks(tmp_path):
    """The reference mission, 3 s, implicit damping, on both plants at controller.dt 0.03, 0.01,
    0.003. The reduced plant is the controller's own first-order step, so the two differ by
    O(dt): max |v_breve difference| measured 1.50e-5, 5.06e-6, 1.52e-6 (camera position 8.4e-5,
    2.9e-5, 8.6e-6 m); per dt ratio over the dt ratio 1.013 and 1.005."""
    common = ["simulation.duration=3", "simulation.termination=duration", "inspection.enabled=false",
              "metrics.window_start=0", "controller.damping=implicit"]
    dts = (0.03, 0.01, 0.003)
    dv, dpe = [], []
    for dt in dts:
        runs = {m: _mission(tmp_path / f"{m}-{dt}", "inspection_ideal.yaml",
                            common + [f"plant.model={m}", f"controller.dt={dt}"])
                for m in ("reduced", "multibody")}
        a, b = runs["reduced"], runs["multibody"]
        assert a.n_steps == b.n_steps == round(3 / dt)
        dv.append(float(np.abs(a.signal("v_breve") - b.signal("v_breve")).max()))
        dpe.append(float(np.linalg.norm(a.signal("p_e") - b.signal("p_e"), axis=1).max()))
    within("max |dv_breve| at dt 0.003 [rad/s, m/s]", dv[-1], 1e-5, measured=1.5e-6)
    assert dv[0] > 1e-7, f"the plants must differ measurably at dt 0.03 ({dv[0]:.1e}, measured 1.5e-5)"
    for k, measured in ((0, 1.3e-2), (1, 5e-3)):
        r = (dv[k + 1] / dv[k]) / (dts[k + 1] / dts[k])
        within(f"first order: (dv ratio / dt ratio) - 1, dt {dts[k]} -> {dts[k + 1]}", abs(r - 1), 0.25,
               measured=measured)
        assert dpe[k + 1] < dpe[k], f"camera position difference must shrink with dt: {dpe}"


# ------------------------------------------------------------------------------ 6. ripple
@pytest.fixture(scope="module")
def ripple_runs(tmp_path_factory):
    """legacy_truth and the reference mission on the multibody plant, 40 s (about 2 s)."""
    base = tmp_path_factory.mktemp("ripple")
    common = ["simulation.duration=40", "simulation.termination=duration", "inspection.enabled=false"]
    with pytest.warns(StabilityWarning, match=r"dt \* mu_max = 3\.8"):
        legacy = _mission(base / "legacy", "legacy_truth.yaml", common)
    return {"legacy": legacy, "inspection": _mission(base / "inspection", "inspection_ideal.yaml", common)}


def _jump_evidence(reader, window=(20.0, 40.0)):
    t = reader.signal("t")
    om = reader.signal("omega_b")[(t >= window[0]) & (t < window[1])]
    jumps = np.diff(om, axis=0)
    return direction_evidence(jumps), float(np.sqrt(np.mean(np.sum(jumps ** 2, axis=1))))


def test_legacy_ripple_on_the_multibody_plant_and_none_on_inspection(ripple_runs):
    """Over t in [20, 40] s the per-step jumps of omega_b: legacy_truth (explicit, dt mu 3.86)
    lag-1 of the dominant direction measured -0.928 (direction the bus x axis, along the
    arm mount), jump RMS 8.7e-2 rad/s, wheels saturated on 70 % of the steps; the reference
    mission (implicit) lag-1 +0.928, jump RMS 1.2e-4 rad/s (730x smaller)."""
    legacy = ripple_runs["legacy"]
    ev_l, rms_l = _jump_evidence(legacy)
    ev_i, rms_i = _jump_evidence(ripple_runs["inspection"])
    within("legacy_truth: 1 + lag-1 of the omega_b jumps", 1 + ev_l.dominant_lag1, 0.3, measured=7.2e-2)
    assert ev_i.dominant_lag1 > -0.5, f"inspection must not ripple: lag-1 {ev_i.dominant_lag1:+.3f} (measured +0.928)"
    within("jump RMS inspection / legacy_truth", rms_i / rms_l, 1e-2, measured=1.4e-3)
    assert abs(ev_l.dominant_direction[0]) > 0.99, (
        f"legacy ripple direction {ev_l.dominant_direction} (measured [1, 0, 0])")


# ------------------------------------------------------------------------------ 7. actuator limits
def test_held_commands_within_limits_and_flags_where_they_saturate(tmp_path):
    """legacy_truth for 10 s with a thruster limit of 0.1 N (inherited 2 N never binds: measured
    peak 0.19 N) and a UR3 copy whose joint drives give 6 mN m (datasheet 12-56 N m; measured
    peak demand 0.018 N m), so every actuator group saturates. Measured saturated-step fractions:
    wheels 0.72 (x axis), thrusters 0.04 / 0.35 (x / y), joint 1 0.37. At every step each held
    value is within its limit, and a flag is set exactly where the value sits on its limit."""
    limit = 0.006  # [N m]
    urdf = _urdf_copy(tmp_path / "ur3_weak.urdf", lambda s: re.sub(r'effort="[0-9.]+"', f'effort="{limit}"', s))
    arm = "[-2.767642, 2.011173, 2.018865, 2.253147, -1.196845, 1.570796]"  # ur3_box nominal
    overrides = ["simulation.duration=10", "simulation.termination=duration", "inspection.enabled=false",
                 f"robot.model={urdf}", *FRAMES, f"robot.initial_arm={arm}", "controller.base.thrust_limit=0.1"]
    with pytest.warns(StabilityWarning):
        reader = _mission(tmp_path / "run", "legacy_truth.yaml", overrides)
    spec = reader.spec["controller"]["base"]
    for value, flag, lim in (("wheel_torque_B", "bus_torque_saturated", spec["torque_limit"]),
                             ("thrust_B", "thrust_saturated", spec["thrust_limit"]),
                             ("joint_torque", "arm_torque_saturated", limit)):
        x, sat = np.abs(reader.signal(value)), reader.signal(flag)
        assert x.shape == sat.shape and sat.dtype == bool
        within(f"max |{value}| - limit", max(x.max() - lim, 0.0), 0.0, measured=0.0)
        mismatch = np.flatnonzero((x == lim) != sat)
        assert mismatch.size == 0, f"{flag} disagrees with |{value}| == {lim} at flat indices {mismatch[:10]}"
        assert sat.any(axis=1).mean() > 0.02, f"{flag}: no saturation in the run, the check proves nothing"
    assert not reader.signal("joint_speed_limited").any()  # a withheld torque would be 0 with its flag set


# ------------------------------------------------------------------------------ 8. joint stops
def _narrow_robot(path: Path, joints: tuple[str, ...], limit: float = 0.25):
    """A UR3 copy at ``path`` with ``joints`` limited to +-``limit`` rad (everything else as shipped)."""
    def edit(text):
        for name in joints:
            i = text.index(f'<joint name="{name}"')
            j = text.index("<limit", i)
            bounds = f'lower="{-limit}" upper="{limit}"'
            text = text[:j] + re.sub(r'lower="[^"]*" upper="[^"]*"', bounds, text[j:], count=1)
        return text

    robot = load_robot(_urdf_copy(path, edit), bus_frame="bus", ee_frame="flange", camera_frame="camera")
    assert np.count_nonzero(robot.upper_limit == limit) == len(joints)
    return robot


@pytest.fixture(scope="module")
def narrow_elbow(tmp_path_factory):
    """The UR3 with the elbow limited to +-0.25 rad."""
    robot = _narrow_robot(tmp_path_factory.mktemp("narrow") / "ur3_narrow.urdf", ("elbow_joint",))
    assert robot.upper_limit[ELBOW] == 0.25
    return robot


ELBOW = 2  # arm index: q[7 + 2], v[6 + 2]


def _elbow_start(robot, seed=5, gap=0.002):
    rng = np.random.default_rng(seed)
    q, v = _tumbling_state(robot, rng, omega=0.5, rate=0.3)
    q[7:] = [0.3, -1.0, robot.upper_limit[ELBOW] - gap, -1.2, 1.0, 0.2]
    v[6 + ELBOW] = 1.0  # [rad/s] into the stop
    return q, v


def _stop_momentum_change(robot, h: float, gap: float = 0.002):
    """Relative momentum change across the first stop event at plant step ``h`` (no torques),
    the elbow hitting its stop at 1 rad/s on a tumbling robot; and the state after it."""
    model, data = robot.model, robot.model.createData()
    q, v = _elbow_start(robot, gap=gap)
    H0 = _momentum(model, data, q, v)
    plant = PinocchioPlant(robot, h)
    zero = np.zeros(robot.nv)
    for _ in range(int(round(0.05 / h))):
        step = plant.run(q, v, zero, h)
        q, v = step.q, step.v
        if step.limit_stopped:
            return float(np.linalg.norm(_momentum(model, data, q, v) - H0) / np.linalg.norm(H0)), q, v
    pytest.fail("the elbow never reached its stop")


def test_joint_stop_impact_is_internal(narrow_elbow):
    """The elbow hits its stop at 1 rad/s on a tumbling robot, no torques: after the impact it
    sits on its limit with no outward rate, and the system's momentum is unchanged to the RK4
    level (the impulse is internal; the overshoot is put back along a zero-momentum motion).
    Negative control: zeroing the elbow rate alone changes the momentum by 0.22."""
    robot = narrow_elbow
    model, data = robot.model, robot.model.createData()
    changes = {}
    for h in (1e-3, 1e-4):
        changes[h], q, v = _stop_momentum_change(robot, h)
        # inelastic: after the impact the elbow is inside its range, not moving out
        assert q[7 + ELBOW] <= robot.upper_limit[ELBOW] and v[6 + ELBOW] <= 0.0
    within("momentum change across the impact, h 1e-3", changes[1e-3], 1e-11, measured=MEASURED_IMPACT[0])
    within("momentum change across the impact, h 1e-4", changes[1e-4], 1e-12, measured=MEASURED_IMPACT[1])
    q, v = _elbow_start(robot)
    naive_v = v.copy()
    naive_v[6 + ELBOW] = 0.0
    H0 = _momentum(model, data, q, v)
    naive = np.linalg.norm(_momentum(model, data, q, naive_v) - H0) / np.linalg.norm(H0)
    assert naive > 1e-2, f"zeroing the rate alone must break momentum, changed {naive:.2e} (measured 0.22)"


def test_joint_pressed_into_its_stop_keeps_momentum(narrow_elbow):
    """A held 0.5 N m drives the elbow into its stop and keeps it pressed there for 1.5 s at the
    default plant step, on a tumbling robot: the joint rests on its limit (held by its internal
    stop torque), the momentum stays at the RK4 drift level of free flight and the CoM on its
    straight line."""
    robot = narrow_elbow
    model, data = robot.model, robot.model.createData()
    h = H_DEFAULT
    q, v = _elbow_start(robot, gap=0.05)
    H0 = _momentum(model, data, q, v)
    c0, v_c = data.com[0].copy(), H0[:3] / robot.mass
    tau = np.zeros(robot.nv)
    tau[6 + ELBOW] = 0.5  # [N m], into the stop
    plant = PinocchioPlant(robot, h)
    worst_p = worst_L = worst_c = 0.0
    events = resting = 0
    for k in range(1, int(round(1.5 / h)) + 1):
        step = plant.run(q, v, tau, h)
        q, v = step.q, step.v
        events += step.limit_stopped
        resting += q[7 + ELBOW] == robot.upper_limit[ELBOW]
        H = _momentum(model, data, q, v)
        worst_p = max(worst_p, np.linalg.norm(H[:3] - H0[:3]) / np.linalg.norm(H0[:3]))
        worst_L = max(worst_L, np.linalg.norm(H[3:] - H0[3:]) / np.linalg.norm(H0[3:]))
        worst_c = max(worst_c, np.linalg.norm(data.com[0] - (c0 + v_c * k * h)))
        assert robot.lower_limit[ELBOW] <= q[7 + ELBOW] <= robot.upper_limit[ELBOW]
    assert events >= 1 and resting > 50, f"the elbow must rest on its stop ({events} impacts, {resting} periods)"
    within("linear momentum drift, pressed stop", worst_p, 1e-5, measured=MEASURED_PRESSED[0])
    within("angular momentum drift, pressed stop", worst_L, 1e-5, measured=MEASURED_PRESSED[1])
    within("CoM off its straight line [m]", worst_c, 1e-6, measured=MEASURED_PRESSED[2])


def test_simultaneous_stops_leave_no_outward_rate(tmp_path):
    """Shoulder-lift and elbow (both limited to +-0.25 rad) cross their upper stops in the same
    plant step at 1 rad/s: after it neither moves outward (one joint impulse for both), and the
    momentum is unchanged to the RK4 level."""
    robot = _narrow_robot(tmp_path / "ur3_two.urdf", ("shoulder_lift_joint", "elbow_joint"))
    model, data = robot.model, robot.model.createData()
    q, v = robot.q_nominal.copy(), np.zeros(robot.nv)
    q[7:] = [0.0, 0.25 - 1e-4, 0.25 - 1e-4, 0.0, 0.0, 0.0]  # [rad]
    v[7] = v[8] = 1.0  # [rad/s], both into their upper stops
    h = 1e-3
    H0 = _momentum(model, data, q, v)
    step = PinocchioPlant(robot, h).run(q, v, np.zeros(robot.nv), h)
    assert step.limit_stopped >= 2, f"both joints must stop in this step ({step.limit_stopped} events)"
    assert np.all(step.q[7:] <= robot.upper_limit)
    at_stop = step.q[7:] >= robot.upper_limit - 1e-9
    outward = np.where(at_stop, step.v[6:], 0.0)
    within("outward rate of a stopped joint [rad/s]", max(outward.max(), 0.0), 1e-12, measured=0.0)
    within("momentum change by the two stops", np.linalg.norm(_momentum(model, data, step.q, step.v) - H0)
           / max(np.linalg.norm(H0), 1e-300), 1e-8, measured=MEASURED_TWO)
