"""The digital controller: held actuator commands, their limits, the delay, the damping it flies.

The multibody plant's physics tests are in test_plant_multibody.py; these test what the
controller hands to any plant.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SPECS, short
from tolerance import within

import breve
from breve.control.digital import ActuatorCommand, DampingMode, damping_summary, effective_damping
from breve.dynamics import circumcentroidal
from breve.inspection import load_target
from breve.damping_laws import ImexEuler, get_damping_law
from breve.model import load_robot
from breve.runlog import open_run
from breve.sim.loop import StabilityWarning, prepare
from breve.spec import load_spec


@pytest.fixture(scope="module")
def mission():
    spec = load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false", "controller.gains=spec"])
    robot = load_robot(spec.robot.model)
    return spec, robot, load_target(spec.target)


def _initial_modes(spec, robot, target, damping: str):
    setup = prepare(spec, robot, target)
    dyn = circumcentroidal(robot, setup.q0, setup.v0)
    law = setup.controller.law
    _, D = law.gains(1.0)
    return effective_damping(get_damping_law(damping), dyn.M_breve, law.damping_matrix(D, dyn.oMcam.rotation),
                             spec.controller.dt)


def test_effective_damping_of_the_implicit_law(mission):
    """Per mode rho = 1 / (1 + dt mu): the bus mode (mu = D_b / I_bus = 128.7 1/s) flies at
    0.206x, the camera-rotation mode (mu = 1116 1/s) at 0.029x; the explicit law's bus mode
    grows -2.86x per period."""
    spec, robot, target = mission
    imex = _initial_modes(spec, robot, target, "imex_euler")
    bus = max(imex, key=lambda m: m.bus_share)
    within("bus mode mu vs D_b / I_bus", abs(bus.mu - 2.0 / 0.015539375), 1e-6, measured=4e-11)
    within("bus mode ratio vs 1/(1 + dt mu)", abs(bus.ratio - 1 / (1 + 0.03 * bus.mu)), 1e-12, measured=0.0)
    within("bus mode ratio vs 0.2057", abs(bus.ratio - 0.2057), 1e-4, measured=1.2e-5)
    within("fastest mode ratio vs 0.0290", abs(imex[0].ratio - 0.0290), 1e-4, measured=5e-7)
    explicit = _initial_modes(spec, robot, target, "explicit_euler")
    bus_x = max(explicit, key=lambda m: m.bus_share)
    within("explicit bus multiplier vs -2.861", abs(bus_x.rho + 2.861), 1e-3, measured=1.6e-4)
    assert all(abs(m.mu_effective - m.mu) <= 1e-9 * m.mu for m in explicit)  # explicit flies the spec's rate
    text = damping_summary(imex, "implicit", 0.03)
    assert "0.206x" in text and "0.029x" in text
    assert "grows -2.86x" in damping_summary(explicit, "explicit", 0.03)
    assert damping_summary([DampingMode(1.0, 0.99, 0.97, 1.0)], "implicit", 0.03) is None


def test_manifest_records_controller_and_plant(tmp_path):
    res = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "r", overrides=short(1) + ["inspection.enabled=false"])
    m = open_run(res.run_dir).manifest
    assert m["plant"] == {"model": "multibody", "backend": "pinocchio", "integrator": "rk4", "dt": 0.015, "substeps": 2}
    c = m["controller"]
    assert (c["dt"], c["damping"], c["damping_law"], c["delay"]) == (0.03, "implicit", "imex_euler", 0)
    assert len(c["effective_damping"]) == 9
    assert np.all(np.diff([x["mu"] for x in c["effective_damping"]]) <= 0)


@pytest.mark.parametrize(("plant", "measured"), [("multibody", 0.27), ("reduced", 0.27)])
def test_reference_gains_with_sampled_damping_diverge(tmp_path, plant, measured):
    """The reference mission's gains under the explicit (sampled) law: the camera-rotation mode
    has dt mu = 33.5 (multiplier -32.5 per period), so a round-off seed grows to a joint rate
    above 1 rad/s within half a second on either plant, and the run ends diverged (the
    actuator limits only bound the wild motion for a while: on the multibody plant M_breve
    loses definiteness at 1.14 s)."""
    with pytest.warns(StabilityWarning):
        res = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / plant,
                        overrides=short(5) + ["inspection.enabled=false", "controller.damping=explicit",
                                              "controller.gains=spec", f"plant.model={plant}"])
    assert res.status == "diverged"
    reader = open_run(res.run_dir)
    fast = np.abs(reader.signal("v")[:, 6:]).max(axis=1) > 1.0
    assert fast.any()
    t_fast = float(reader.signal("t")[np.argmax(fast)])
    within(f"{plant}: time to a joint rate above 1 rad/s [s]", t_fast, 0.5, measured=measured)


def test_commands_are_clipped_to_their_actuators_and_flagged(mission):
    """Limits tightened so that all three saturate: every held command within its limit, flags
    exactly where the demand exceeded it, the speed governor withholds outward torque."""
    spec, robot, target = mission
    spec = load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false", "controller.base.thrust_limit=1e-4",
                                                 "controller.base.torque_limit=1e-4"])
    setup = prepare(spec, robot, target)
    ctl = setup.controller
    ctl.joint_limit = np.full(robot.n_arm, 1e-6)
    q, v = setup.q0, setup.v0
    for k in range(100):  # into the mission, where every actuator is working
        dyn = circumcentroidal(robot, q, v)
        ref = setup.guidance.update(0.03 * k, dyn.com, 0.03)
        d = ctl.decide(dyn, ref, dyn.com, dyn.v_c)
        step = setup.plant.advance(q, v, dyn, d, 0.03)
        q, v = step.q, step.v
    demand = d.command.tau_demand
    # joints 1-2 moving the way their torque pushes, past a tiny rated speed
    ctl.speed_limit = np.where(np.arange(robot.n_arm) < 2, 1e-12, np.inf)
    v = v.copy()
    v[6:8] = 1e-9 * np.sign(demand[6:8])
    dyn = circumcentroidal(robot, q, v)
    ref = setup.guidance.update(3.0, dyn.com, 0.03)
    d = ctl.decide(dyn, ref, dyn.com, dyn.v_c)
    cmd = d.command
    assert np.all(np.abs(cmd.thrust_B) <= 1e-4) and np.all(np.abs(cmd.wheel_torque_B) <= 1e-4)
    assert np.all(np.abs(cmd.joint_torque) <= 1e-6)
    np.testing.assert_array_equal(cmd.thrust_saturated, np.abs(cmd.tau_demand[0:3]) > 1e-4)
    np.testing.assert_array_equal(cmd.wheel_saturated, np.abs(cmd.tau_demand[3:6]) > 1e-4)
    outward = (np.abs(v[6:]) >= ctl.speed_limit) & (cmd.tau_demand[6:] * v[6:] > 0)
    np.testing.assert_array_equal(cmd.speed_limited, outward)
    assert outward.any() and np.all(cmd.joint_torque[outward] == 0.0)
    np.testing.assert_array_equal(cmd.joint_saturated, (np.abs(cmd.tau_demand[6:]) > 1e-6) & ~outward)
    assert cmd.wheel_saturated.any() and cmd.joint_saturated.any()


def test_one_period_delay_holds_the_previous_command(mission):
    """controller.delay: 1 holds each command from the next period on; the first period is
    actuator-off. Without delay the held command is the one just computed."""
    spec, robot, target = mission
    delayed = prepare(load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false", "controller.gains=spec", "controller.delay=1"]),
                      robot, target)
    prompt = prepare(spec, robot, target)
    q, v = prompt.q0, prompt.v0
    previous = None
    for k in range(4):
        dyn = circumcentroidal(robot, q, v)
        ref = delayed.guidance.update(0.03 * k, dyn.com, 0.03)
        prompt.guidance.update(0.03 * k, dyn.com, 0.03)
        d = delayed.controller.decide(dyn, ref, dyn.com, dyn.v_c)
        p = prompt.controller.decide(dyn, ref, dyn.com, dyn.v_c)
        np.testing.assert_array_equal(p.held.tau, p.command.tau)
        np.testing.assert_array_equal(d.command.tau, p.command.tau)
        expected = ActuatorCommand.zero(robot.nv).tau if previous is None else previous
        np.testing.assert_array_equal(d.held.tau, expected)
        previous = d.command.tau
        step = prompt.plant.advance(q, v, dyn, p, 0.03)
        q, v = step.q, step.v
    assert np.abs(previous).max() > 0


class _PythonImex(ImexEuler):
    """IMEX Euler written in Python on scipy's LAPACK wrapper (no compiled update): makes the
    controller take its stage-by-stage path."""

    kernel_code = None

    def _step_impl(self, sys, dt):
        return sys.v + self._solve(sys.M + dt * sys.D, dt * self._residual(sys, sys.v), "M + dt D")


def _decisions(spec, robot, target, controller, n=40, force=None):
    """n consecutive decisions of ``controller`` along the mission's first periods (the states
    flown by a separate controller, so that both see the same inputs)."""
    setup = prepare(spec, robot, target)
    q, v = setup.q0, setup.v0
    dt = spec.controller.dt
    out = []
    for k in range(n):
        dyn = circumcentroidal(robot, q, v)
        ref = setup.guidance.update(dt * k, dyn.com, dt)
        out.append(controller.decide(dyn, ref, dyn.com, dyn.v_c, force))
        step = setup.plant.advance(q, v, dyn, setup.controller.decide(dyn, ref, dyn.com, dyn.v_c, force), dt)
        q, v = step.q, step.v
    return out


def _fields(d):
    c, a = d.ctrl, d.command
    red = c.reduced
    return [c.f_c_W, c.f_c_saturated, red.D, red.f_explicit, red.v_des, red.S, c.F_breve, c.x_tilde, c.e, c.gamma,
            c.K_diag, c.D_diag, c.z_b_err_deg, c.z_e_err_deg, a.tau, a.tau_demand, a.F_breve, a.thrust_saturated,
            a.wheel_saturated, a.joint_saturated, a.speed_limited, d.held.tau, d.v_breve_next, d.f_c_W, d.mu_max,
            d.sound]


@pytest.mark.parametrize(("robot_name", "damping", "overrides"), [
    ("ur3_box", "implicit", []),
    # Explicit damping with a one-period delay is stable iff dt mu_max < 1 (the roots of
    # z^2 - z + dt mu): at 0.03 s (dt mu_max 33.5, the camera's modes) the flown states diverge
    # within the 40 periods, and where depends on the CPU's rounding; at 0.5 ms dt mu_max is 0.56
    # (measured over 200 periods); the 1e-6 N thrust limit saturates in all 40 periods.
    ("ur3_box", "explicit", ["controller.base.thrust_limit=1e-6", "controller.delay=1", "controller.dt=0.0005"]),
    ("ur3_box", "implicit_pd", []),
    ("ur3_box", "explicit_substeps", ["controller.damping_options.substeps=3"]),
    ("ur3_7_box", "implicit", []),
])
def test_compiled_period_is_its_stages_called_one_by_one(robot_name, damping, overrides):
    """The controller's one compiled call per period (law, actuation noise, damping step,
    command with limits, mu_max) gives, bit for bit, what the same kernels give called one by
    one from Python (``law.compute``, ``DampingLaw.step``, ``command``, ``max_damping_rate``):
    the buffer layout and the state carried between periods (the feed-forward's last v_des,
    the camera integral, the delayed command) are right."""
    spec = load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false", f"robot.model={robot_name}",
                                                 f"controller.damping={damping}", "controller.ee.integral.enabled=true",
                                                 *overrides])
    robot, target = load_robot(spec.robot.model), load_target(spec.target)
    fused = prepare(spec, robot, target).controller
    stepwise = prepare(spec, robot, target).controller
    stepwise._compiled = False
    force = np.array([1e-4, -2e-4, 5e-5])
    assert fused._compiled
    for a, b in zip(_decisions(spec, robot, target, fused, force=force),
                    _decisions(spec, robot, target, stepwise, force=force)):
        for x, y in zip(_fields(a), _fields(b)):
            if x is None or y is None:
                assert x is y
            else:
                np.testing.assert_array_equal(x, y)
    assert fused.damping.n_steps == stepwise.damping.n_steps == 40
    assert fused.damping.n_linear_solves == stepwise.damping.n_linear_solves


def test_a_python_damping_law_flies_the_compiled_laws_numbers(mission):
    """A registered-style damping law with a Python update (scipy's ``dposv``) takes the
    stage-by-stage path and reproduces the compiled IMEX step to the bit (the compiled
    LAPACK bridge passes scipy's arguments)."""
    spec, robot, target = mission
    compiled = prepare(spec, robot, target).controller
    python = prepare(spec, robot, target).controller
    python.damping = _PythonImex()
    python._period_setup(robot)
    assert not python._compiled
    for a, b in zip(_decisions(spec, robot, target, compiled), _decisions(spec, robot, target, python)):
        for x, y in zip(_fields(a), _fields(b)):
            np.testing.assert_array_equal(x, y)


def test_a_failed_period_says_which_matrix(mission):
    """M_breve not positive definite: the compiled period raises LinAlgError naming the damping
    law's matrix, as the stage-by-stage path does."""
    spec, robot, target = mission
    setup = prepare(spec, robot, target)
    dyn = circumcentroidal(robot, setup.q0, setup.v0)
    ref = setup.guidance.update(0.0, dyn.com, 0.03)
    dyn.M_breve = -np.eye(9)
    for compiled in (True, False):
        ctl = prepare(spec, robot, target).controller
        ctl._compiled = compiled
        with pytest.raises(np.linalg.LinAlgError, match=r"M \+ dt D is not positive definite"):
            ctl.decide(dyn, ref, dyn.com, dyn.v_c)


@pytest.mark.parametrize("compiled", [True, False])
def test_an_absurd_command_is_not_sound(mission, compiled):
    """The divergence guard's common path, folded into the period: ``sound`` is true on the
    mission's states and false once the command passes 1e10 (a Coriolis block inflated to 1e12)
    or is not finite, on both paths."""
    spec, robot, target = mission
    setup = prepare(spec, robot, target)
    ctl = setup.controller
    ctl._compiled = compiled
    dyn = circumcentroidal(robot, setup.q0, setup.v0 + 0.01)
    ref = setup.guidance.update(0.0, dyn.com, 0.03)
    assert ctl.decide(dyn, ref, dyn.com, dyn.v_c).sound
    dyn.C_breve = np.full((9, 9), 1e12)
    assert not ctl.decide(dyn, ref, dyn.com, dyn.v_c).sound
    dyn.C_breve = np.full((9, 9), np.nan)
    assert not ctl.decide(dyn, ref, dyn.com, dyn.v_c).sound


def test_a_subclass_overriding_the_update_is_flown_by_its_own_update(mission):
    """A damping law deriving from a shipped one with its own ``_step_impl`` is not flown by the
    parent's compiled update: the controller takes the stage-by-stage path and its
    ``v_breve_next`` is the subclass's step."""
    spec, robot, target = mission

    class Halved(ImexEuler):
        def _step_impl(self, sys, dt):
            return sys.v + 0.5 * (super()._step_impl(sys, dt) - sys.v)

    setup = prepare(spec, robot, target)
    ctl = setup.controller
    ctl.damping = Halved()
    ctl._period_setup(robot)
    assert not ctl._compiled
    dyn = circumcentroidal(robot, setup.q0, setup.v0 + 0.01)
    ref = setup.guidance.update(0.0, dyn.com, 0.03)
    d = ctl.decide(dyn, ref, dyn.com, dyn.v_c)
    np.testing.assert_array_equal(d.v_breve_next, Halved().step(d.ctrl.reduced, 0.03))


def test_bad_arguments_are_refused_clearly(mission):
    spec, robot, target = mission
    setup = prepare(spec, robot, target)
    ctl = setup.controller
    with pytest.raises(ValueError, match=r"joint_limit needs one value per arm joint, shape \(6,\)"):
        ctl.joint_limit = np.ones(5)
    dyn = circumcentroidal(robot, setup.q0, setup.v0)
    ref = setup.guidance.update(0.0, dyn.com, 0.03)
    with pytest.raises(TypeError, match="force_offset"):
        ctl.decide(dyn, ref, dyn.com, dyn.v_c, lambda f: f)
