"""The bus hardware (breve.hardware): allocation, pulse modulation, the gyrostat plant, the spec.

Closed forms on the reference layout (twelve one-way thrusters in opposed, offset pairs; three
wheels on the bus axes), and the physics of the plant against invariants it does not impose:
the system's angular momentum with the wheels' (Pinocchio's centroidal momentum plus
``R_B A h``), and the impulse of a pulse in the system's linear momentum.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from breve.control.digital import ActuatorCommand
from breve.errors import SpecError
from breve.hardware import _daqp
from breve.hardware.allocation import Allocator, BusCommand
from breve.hardware.layout import bus_hardware
from breve.hardware.plant import BusPlant
from breve.hardware.presets import THRUSTER
from breve.model import load_robot
from breve.sim.plants.multibody import PinocchioPlant
from breve.spec import load_spec
from breve.spec.bus_hardware import BusHardwareSpec
from conftest import SPECS
from tolerance import within

DT = 0.03


@pytest.fixture(scope="module")
def spec():
    return load_spec("specs/inspection.yaml")   # the reference bus hardware


@pytest.fixture(scope="module")
def hw(spec):
    return bus_hardware(spec.bus)


def _allocator(spec, hw, modulation="none", gain=0.0):
    bus = spec.bus.model_copy(update={
        "allocation": spec.bus.allocation.model_copy(update={"modulation": modulation}),
        "momentum": spec.bus.momentum.model_copy(update={"gain": gain})})
    return Allocator(hw, bus, DT)


# -- allocation ---------------------------------------------------------------------------------


def test_a_pure_force_is_fired_by_the_pair_that_pushes_that_way(spec, hw):
    """f = 0.05 N along +x, no torque, CoM at the bus origin: the two +x thrusters fire 0.025 N
    each (the least propellant), nothing else; the wheels idle."""
    cmd = _allocator(spec, hw).allocate([0.05, 0.0, 0.0], np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    u = cmd.on_time * hw.max_force / DT
    want = np.zeros(12)
    want[0:2] = 0.025
    within("pure force: thrusts against the closed form [N]", np.max(np.abs(u - want)), 1e-8, 9.8e-12)
    within("pure force: residual [N, N m]", np.max(np.abs(cmd.residual)), 1e-8, 2.5e-12)
    within("pure force: wheel torque [N m]", np.max(np.abs(cmd.motor_torque)), 1e-10, 6.8e-13)


def test_a_torque_beyond_the_wheels_is_made_up_by_a_thruster_couple(spec, hw):
    """tau_z = 0.006 N m, over the wheel's 0.004: the wheel gives its 0.004 (the bus feels -m,
    so m = -0.004) and one x thruster against the other of the opposite direction give the
    0.002 N m left, 0.002 / 0.04 / 2 = 0.025 N each, with no net force."""
    cmd = _allocator(spec, hw).allocate(np.zeros(3), [0.0, 0.0, 0.006], np.zeros(3), np.zeros(3), np.zeros(3))
    within("couple: residual [N, N m]", np.max(np.abs(cmd.residual)), 1e-7, 2.0e-9)
    within("couple: z wheel at its limit [N m]", abs(cmd.motor_torque[2] + 0.004), 1e-12, 0.0)
    within("couple: thruster torque [N m]", abs(cmd.thruster_torque_B[2] - 0.002), 1e-7, 2.0e-9)
    within("couple: net force [N]", np.max(np.abs(cmd.thrust_B)), 1e-12, 6.9e-18)
    u = cmd.on_time * hw.max_force / DT
    within("couple: propellant-least (two thrusters at 0.025 N) [N]", abs(u.sum() - 0.05), 1e-6, 5.0e-8)


def test_a_force_beyond_the_thrusters_is_met_in_least_squares(spec, hw):
    """0.3 N over the +x pair's 2 F: both fire the full period, the residual is the 0.3 N left
    (the closed form of the bounded least squares), and the torque is still met."""
    cmd = _allocator(spec, hw).allocate([2 * THRUSTER["max_force"] + 0.3, 0.0, 0.0], [0.0, 0.001, 0.0], np.zeros(3), np.zeros(3), np.zeros(3))
    within("saturated: both +x thrusters full period [s]", np.max(np.abs(cmd.on_time[0:2] - DT)), 1e-9, 0.0)
    within("saturated: force residual is the 0.3 N left [N]", abs(cmd.residual[0] - 0.3), 1e-9, 0.0)
    within("saturated: torque still met [N m]", np.max(np.abs(cmd.residual[3:6])), 1e-8, 5.9e-10)


def test_a_momentum_dump_leaves_no_net_force(spec, hw):
    """No wrench asked, wheels off their set-point: the thrusters make the dump torque -k H_w
    with zero net force, and the wheels take the opposite, so that H_w decays at k."""
    k = 0.2
    al = _allocator(spec, hw, gain=k)
    H_w = np.array([0.005, -0.003, 0.002])
    h = H_w  # at rest, absolute = relative momentum; axes = bus axes
    cmd = al.allocate(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), h)
    within("dump: net force [N]", np.max(np.abs(cmd.thrust_B)), 1e-12, 1.7e-18)
    # -k H_w is 1e-3 N m: the propellant weight trades 3e-4 of it (the weights' ratio)
    within("dump: thruster torque is -k H_w [N m]", np.max(np.abs(cmd.thruster_torque_B + k * H_w)), 1e-6, 3.1e-7)
    within("dump: the wheels' momentum rate is -k H_w [N m]", np.max(np.abs(cmd.motor_torque + k * H_w)), 1e-6,
           3.1e-7)
    within("dump: the bus feels nothing [N m]", np.max(np.abs(cmd.bus_torque_B(hw.axis_B))), 1e-12, 1.0e-15)


def test_remainder_modulation_keeps_the_impulse_and_the_minimum_pulse(spec, hw):
    """A steady 3 ms a period wanted of one +x pair (under the 10 ms minimum): every pulse is at
    least the minimum, and after 100 periods the fired on-time is the wanted 0.3 s to within
    one minimum pulse per thruster (what the remainder still owes)."""
    al = _allocator(spec, hw, modulation="remainder")
    u_wanted = THRUSTER["max_force"] * 0.003 / DT   # mean thrust for 3 ms a period
    fired = np.zeros(12)
    pulses = []
    for _ in range(100):
        cmd = al.allocate([2 * u_wanted, 0.0, 0.0], np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
        fired += cmd.on_time
        pulses.extend(t for t in cmd.on_time if t > 0.0)
    assert min(pulses) >= THRUSTER["min_on_time"] - 1e-15
    within("modulation: impulse kept [s of on-time]", np.max(np.abs(fired[0:2] - 0.3)), THRUSTER["min_on_time"],
           5.8e-11)
    # the pair fires together (no torque kick from a pulse of one alone)
    assert np.array_equal(fired[0] > 0, fired[1] > 0)


# -- the gyrostat plant -------------------------------------------------------------------------


def _held(nv, bus: BusCommand):
    tau = np.zeros(nv)
    off = np.zeros(3, dtype=bool)
    cmd = ActuatorCommand(tau, tau.copy(), np.zeros(nv - 3), off, off, np.zeros(nv - 6, dtype=bool),
                          np.zeros(nv - 6, dtype=bool), bus)
    return SimpleNamespace(held=cmd)


def _bus_command(n_t, n_w, on_time=None, motor=None) -> BusCommand:
    z6 = np.zeros(6)
    return BusCommand(np.zeros(n_t) if on_time is None else on_time, np.zeros(n_w) if motor is None else motor,
                      np.zeros(3), np.zeros(3), z6, z6, 0.0, 0.0)


def _system_momentum(robot, q, v, hw, h):
    data = robot.model.createData()
    hg = pin.computeCentroidalMomentum(robot.model, data, q, v)
    R_B = pin.Quaternion(q[3:7]).toRotationMatrix()   # q[3:7] = (x, y, z, w)
    return hg.linear.copy(), hg.angular + R_B @ (hw.axis_B @ h)


def test_a_wheel_spun_up_in_free_flight_conserves_the_systems_angular_momentum(hw):
    """Motor torques held for 3 s on a robot at rest: the rotors gain ``m t`` exactly, and the
    robot turns the other way so that its angular momentum plus the wheels' (R_B A h) stays
    zero, to the plant's RK4 accuracy (not imposed: nothing projects the state)."""
    robot = load_robot("ur3_box")
    plant = PinocchioPlant(robot, DT / 2)
    plant.bus = BusPlant(hw, np.zeros(3))
    m = np.array([0.002, -0.001, 0.003])
    q, v = robot.q_nominal.copy(), np.zeros(robot.nv)
    held = _held(robot.nv, _bus_command(12, 3, motor=m))
    n = 100
    for _ in range(n):
        rec = plant.advance(q, v, None, held, DT)
        q, v = rec.q, rec.v
    within("spin-up: h = m t [N m s]", np.max(np.abs(rec.wheels - m * n * DT)), 1e-15, 1.7e-17)
    lin, ang = _system_momentum(robot, q, v, hw, rec.wheels)
    within("spin-up: angular momentum of robot + wheels [N m s]", np.linalg.norm(ang), 1e-11, 9.4e-14)
    within("spin-up: linear momentum [N s]", np.linalg.norm(lin), 1e-11, 4.2e-13)
    # the robot really turned: its own angular momentum carries the wheels' opposite
    assert np.linalg.norm(ang - pin.Quaternion(q[3:7]).toRotationMatrix() @ (hw.axis_B @ rec.wheels)) > 1e-3
    # speed relative to the bus from h = J (a . omega + Omega)
    Omega = rec.diagnostics["wheel_speed_rpm"] * np.pi / 30.0
    within("spin-up: wheel speed from h = J (a.omega + Omega) [rad/s]",
           np.max(np.abs(hw.rotor_inertia * (Omega + v[3:6]) - rec.wheels)), 1e-15, 1e-19)


def test_gyroscopic_coupling_conserves_momentum_with_the_bus_turning(hw):
    """Wheels spinning at a third of their capacity and the robot tumbling, no torque: the
    gyroscopic torque turns momentum between bus and wheels, and the sum is conserved to RK4's
    accuracy; halving the plant step shrinks the error by ~16 (order 4)."""
    robot = load_robot("ur3_box")
    errors = []
    for h in (DT / 2, DT / 4):
        plant = PinocchioPlant(robot, h)
        h0 = hw.capacity / 3.0
        plant.bus = BusPlant(hw, h0)
        q = robot.q_nominal.copy()
        v = np.zeros(robot.nv)
        v[3:6] = [0.3, -0.2, 0.4]
        held = _held(robot.nv, _bus_command(12, 3))
        _, ang0 = _system_momentum(robot, q, v, hw, h0)
        for _ in range(100):
            rec = plant.advance(q, v, None, held, DT)
            q, v = rec.q, rec.v
        _, ang = _system_momentum(robot, q, v, hw, rec.wheels)
        errors.append(np.linalg.norm(ang - ang0))
        within("gyrostat: wheels' absolute momentum unchanged without motor torque [N m s]",
               np.max(np.abs(rec.wheels - h0)), 0.0, 0.0)
    within("gyrostat: angular momentum drift at dt/2 [N m s]", errors[0], 1e-9, 1.7e-11)
    assert errors[0] / errors[1] > 8.0, f"not fourth order: {errors}"


def test_a_thruster_pulse_puts_its_impulse_F_t_into_the_momentum(hw):
    """One +x thruster fires 13 ms inside a 30 ms period on a robot at rest: the system's linear
    momentum is ``F t d`` (d the thrust direction in the world, the bus barely turning), and
    the plant cut the period at both pulse edges."""
    robot = load_robot("ur3_box")
    plant = PinocchioPlant(robot, DT / 2)
    plant.bus = BusPlant(hw, np.zeros(3))
    q, v = robot.q_nominal.copy(), np.zeros(robot.nv)
    on = np.zeros(12)
    on[0] = 0.013
    rec = plant.advance(q, v, None, _held(robot.nv, _bus_command(12, 3, on_time=on)), DT)
    lin, ang = _system_momentum(robot, rec.q, rec.v, hw, rec.wheels)
    R0 = pin.Quaternion(q[3:7]).toRotationMatrix()
    impulse = THRUSTER["max_force"] * 0.013 * (R0 @ hw.direction_B[0])
    # the bus turns ~1e-5 rad during the pulse: the force turns with it, a 1e-5 relative error
    within("pulse: linear momentum is F t d [N s]", np.linalg.norm(lin - impulse), 1e-8, 9.4e-10)
    assert np.linalg.norm(ang) > 1e-5, "the pulse acts off the CoM: it turns the robot"
    assert rec.substeps == 3, "the period is cut at the pulse's two edges: 8.5 + 13 + 8.5 ms, one step each"


# -- the spec ------------------------------------------------------------------------------------


@pytest.mark.parametrize("base, overrides, needle", [
    ("inspection_ideal", ["bus.thrusters=reference"], "bus.thrusters needs bus.wheels"),
    ("inspection_ideal", ["bus.thrusters=reference", "bus.wheels=reference"], "controller.base.thrust_limit"),
    ("inspection", ["resources.isp=70"], "resources.isp"),
    ("inspection", ["plant.model=reduced"], "the seed's reduced plant has no wheel state"),
])
def test_a_hardware_spec_that_contradicts_itself_is_refused_by_name(base, overrides, needle):
    with pytest.raises(SpecError, match=needle.replace(".", r"\.")):
        load_spec(f"specs/{base}.yaml", overrides=overrides)


def test_thrusters_that_cannot_push_every_way_are_refused():
    one_way = [{"position": [0.0, 0.0, 0.0], "direction": [1.0, 0.0, 0.0], "max_force": 0.1, "min_on_time": 0.01,
                "isp": 230.0}] * 6
    bad = BusHardwareSpec(thrusters=one_way, wheels="reference")
    with pytest.raises(ValueError, match="one-way thrust"):
        bus_hardware(bad)


def test_the_idealised_bus_dumps_and_hashes_as_before():
    plain = load_spec("specs/inspection_ideal.yaml")
    assert "bus" not in plain.model_dump()
    assert "bus" in load_spec("specs/inspection.yaml").model_dump()


# -- the reference mission on its hardware ----------------------------------------------------------


def test_the_reference_mission_flies_on_flyable_hardware(tmp_path):
    """``specs/inspection.yaml`` end to end (655 s, ~35 s here): it passes its gates, the
    wheels never pass a sixth of their capacity (the idealised bus needs 6.53x its own), the
    allocation meets every wrench the law asks, and the propellant is within the budget."""
    import breve
    from breve.runlog.reader import open_run

    res = breve.run("specs/inspection.yaml", out=tmp_path / "flyable")
    reader = open_run(res.run_dir)
    card = res.scorecard
    assert res.status == "complete" and card.passed
    within("wheel momentum / capacity, max over wheels and the log", card.row("wheel_momentum_capacity").value,
           0.25, measured=0.159)
    within("wheel speed / limit", reader.signal("wheel_speed_fraction").max(), 0.25, measured=0.159)
    within("allocation force residual [N]", reader.signal("allocation_force_residual").max(), 1e-12,
           measured=9.2e-17)
    within("allocation torque residual [N m]", reader.signal("allocation_torque_residual").max(), 1e-12,
           measured=3.4e-17)
    within("bus pointing error max [deg] (gate 1)", card.row("bus_pointing_error_max").value, 0.8, measured=0.52)
    within("camera position error max [m]", card.row("camera_position_error_max").value, 1e-3, measured=4.2e-4)
    within("propellant / bus.propellant_mass", card.row("propellant_budget").value, 0.5, measured=0.28)
    within("largest thruster duty", reader.signal("thruster_duty")[-1], 0.4, measured=0.26)


def test_the_report_draws_the_hardware_over_the_mission(tmp_path):
    """A 30 s run on the hardware: the report's ``bus_hardware.png`` is drawn (a PNG of the
    standard width) from the logged wheel momenta, on-times and propellant; on the idealised bus
    it is left out with its reason."""
    import breve
    from breve.diagnostics.figures import FigureUnavailable, hardware_figure
    from breve.runlog.reader import open_run

    short = ["simulation.duration=30", "simulation.termination=duration", "inspection.enabled=false"]
    run = open_run(breve.run("specs/inspection.yaml", out=tmp_path / "hw", overrides=short).run_dir)
    path = hardware_figure(run, tmp_path / "figures")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and int.from_bytes(data[16:20], "big") == 1000
    assert run.signal("thruster_on_time").shape[1] == 12 and run.signal("wheel_momentum").shape[1] == 3
    ideal = open_run(breve.run("specs/inspection_ideal.yaml", out=tmp_path / "ideal", overrides=short).run_dir)
    with pytest.raises(FigureUnavailable, match="wheel_momentum"):
        hardware_figure(ideal, tmp_path / "figures")


def test_the_compiled_pulsed_period_is_the_python_loop(hw, monkeypatch):
    """The compiled period (``breve.hardware._pulses``) against the Python loop that flies the
    periods with a joint stop: the same state after ten periods of pulses, motor torques and a
    tumbling bus, to round-off (bit-identical here: the same operations in the same order)."""
    from breve.hardware import _pulses

    robot = load_robot("ur3_box")
    rng = np.random.default_rng(3)
    on = np.where(rng.random((10, 12)) < 0.4, rng.uniform(0.0, DT, (10, 12)), 0.0)
    motor = rng.uniform(-0.004, 0.004, (10, 3))

    def fly(compiled: bool):
        plant = PinocchioPlant(robot, DT / 2)
        plant.bus = BusPlant(hw, hw.capacity / 4)
        q, v = robot.q_nominal.copy(), np.zeros(robot.nv)
        v[3:6] = [0.3, -0.2, 0.4]
        v[6:] = 0.1
        for k in range(10):
            rec = plant.advance(q, v, None, _held(robot.nv, _bus_command(12, 3, on[k], motor[k])), DT)
            q, v = rec.q, rec.v
        return q, v, rec.wheels, rec.substeps

    q_c, v_c, h_c, n_c = fly(True)
    real = _pulses.pulsed_period
    monkeypatch.setattr(_pulses, "pulsed_period", lambda *a: (False,) + real(*a)[1:])
    q_p, v_p, h_p, n_p = fly(False)
    assert n_c == n_p
    within("compiled vs Python period: q", np.max(np.abs(q_c - q_p)), 1e-13, 0.0)
    within("compiled vs Python period: v", np.max(np.abs(v_c - v_p)), 1e-12, 0.0)
    within("compiled vs Python period: wheel momenta [N m s]", np.max(np.abs(h_c - h_p)), 1e-16, 0.0)


def test_the_compiled_allocation_arithmetic_is_numpys():
    """The allocation's arithmetic around DAQP is compiled (breve.hardware._allocation) in
    NumPy's order, so that the logs stay bit-identical on a machine: its matrix-vector products on
    the reference hardware's shapes, its norms, its sums (NumPy's pairwise reduction, 0 to 128
    elements) and its clip (NumPy's sign of a zero at a bound) against NumPy itself on random data.

    Bit-identity is a promise about one machine: NumPy may reach another CPU's BLAS or SIMD
    kernels, which round otherwise. So the products, norms and sums are held to the rounding
    bound of their length (``n eps sum |terms|``), and were bit-equal on every sample here when
    written (measured: largest difference 0.0); Numba's own ``@`` (BLAS) differs from NumPy's in
    the last bit on 2984 of 5000 thruster-force products and its ``np.linalg.norm`` on 37731 of
    200000 3-vectors, which is why the kernels sum in NumPy's order. The clip rounds nothing and
    is exact on any machine."""
    from breve.hardware import _allocation as K

    eps = np.finfo(float).eps
    spec = load_spec(SPECS / "inspection.yaml")
    hw = bus_hardware(spec.bus)
    B = hw.wrench_per_newton
    B_force, B_torque = np.ascontiguousarray(B[0:3]), np.ascontiguousarray(B[3:6])
    A, A_pinv = hw.axis_B, np.linalg.pinv(hw.axis_B)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        u, w, h = rng.random(hw.n_thrusters) * 0.1, rng.normal(size=3), rng.normal(size=hw.n_wheels)
        for got, M, x in ((K.matvec(B_force, u), B[0:3], u), (K.matvec(B_torque, u), B[3:6], u),
                          (K.matvec(A, h), A, h), (K.matvec_t(A, w), A.T, w), (K.matvec(A_pinv, w), A_pinv, w)):
            bound = M.shape[1] * eps * (np.abs(M) @ np.abs(x))
            assert np.all(np.abs(got - M @ x) <= bound)   # measured 0.0
        w = w * 10.0 ** rng.uniform(-8, 3, size=3)
        assert abs(K.norm3(w) - np.linalg.norm(w)) <= 4 * eps * np.linalg.norm(w)   # measured 0.0
    for n in range(129):
        v = rng.normal(size=n) * 10.0 ** rng.uniform(-5, 5, size=n)
        assert abs(K.numpy_sum(v) - v.sum()) <= n * eps * np.abs(v).sum()   # measured 0.0
        lo = rng.normal(size=n)
        hi = lo + rng.random(n)
        np.testing.assert_array_equal(K.numpy_clip(v, lo, hi), np.clip(v, lo, hi))
    zeros = np.array([-0.0, 0.0, -0.0])
    at = np.array([0.0, -0.0, -0.0])
    assert np.array_equal(np.signbit(K.numpy_clip(zeros, at, np.ones(3))), np.signbit(np.clip(zeros, at, np.ones(3))))


@pytest.mark.skipif(not _daqp.AVAILABLE, reason="another daqp than the compiled call's structure layout")
def test_the_compiled_daqp_call_is_the_wrappers_to_the_bit():
    """``breve.hardware._daqp.quadprog`` fills DAQP's C structures itself and calls the solver
    ``daqp.solve`` calls: on 1500 random problems of the allocation's kind (simple bounds, then
    rows as equalities or as two-sided inequalities, feasible or not) the exit flag is the
    wrapper's on all, and where it is optimal (1262 of them, measured) every bit of ``x`` is. A
    wrong field offset would show here as other solutions, flags or a crash."""
    import daqp

    settings = _daqp.settings(1e-14)
    rng = np.random.default_rng(11)
    optimal = 0
    for k in range(1500):
        n, mA = int(rng.integers(3, 16)), int(rng.integers(0, 7))
        G = rng.normal(size=(n + 3, n))
        H = G.T @ G + 1e-3 * np.eye(n)
        f, A = rng.normal(size=n), rng.normal(size=(mA, n))
        upper = np.concatenate([rng.uniform(0.1, 2.0, n), rng.normal(size=mA)])
        equal = k % 2 == 0
        lower = np.concatenate([-rng.uniform(0.0, 2.0, n), upper[n:] - (0.0 if equal else rng.uniform(0.0, 1.0, mA))])
        sense = np.concatenate([np.zeros(n, np.int32), np.full(mA, 5 if equal else 0, np.int32)])
        x_ref, _, flag_ref, _ = daqp.solve(H, f, A, upper.copy(), lower.copy(), sense.copy(), primal_tol=1e-14)
        x = np.empty(n)
        flag = _daqp.quadprog(H, f, A, upper.copy(), lower.copy(), sense.copy(), settings, x)
        assert flag == flag_ref, k
        if flag == 1:
            optimal += 1
            assert x.tobytes() == np.asarray(x_ref).tobytes(), k
    assert optimal > 300   # both kinds occur (measured: 1262 optimal)


def test_the_one_call_allocation_is_the_three_calls(spec, hw):
    """``Allocator.allocate`` in one compiled call (prepare, DAQP, finish) against the same
    allocator on the wrapper's path, period after period with the modulation's remainder carried:
    every field of every command to the bit, on wrenches the thrusters can give and on ones they
    cannot (the least squares' path; measured: 40 of 400 periods)."""
    one, three = Allocator(hw, spec.bus, DT), Allocator(hw, spec.bus, DT)
    if one._daqp_settings is None:
        pytest.skip("another daqp than the compiled call's structure layout")
    three._daqp_settings = None
    rng = np.random.default_rng(5)
    beyond = 0
    for k in range(400):
        scale = 50.0 if k % 10 == 0 else 0.05   # every tenth beyond the thrusters
        args = (rng.normal(size=3) * scale, rng.normal(size=3) * 1e-3, rng.normal(size=3) * 0.1,
                rng.normal(size=3) * 1e-3, rng.normal(size=hw.n_wheels) * 1e-2)
        a, b = one.allocate(*args), three.allocate(*args)
        beyond += bool(np.abs(a.residual).max() > 1e-6)
        for name in ("on_time", "motor_torque", "thrust_B", "thruster_torque_B", "residual", "modulation_residual"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), (k, name)
        assert (a.fired_impulse, a.propellant) == (b.fired_impulse, b.propellant), k
        assert one.remainder.tobytes() == three.remainder.tobytes(), k
    assert beyond >= 30   # measured 40
