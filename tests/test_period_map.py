"""The closed-loop period map (breve.diagnostics.period_map) against closed forms.

With every stiffness off and the robot at rest on a frozen reference at rest, the true loop (the
digital controller's period, the multibody plant's advance over the held command) is linear in
the rates: each mode of M_breve^-1 D_breve (rates mu) is multiplied per period by the damping
law's own multiplier, the CoM channel's rate by 1 - dt D_c / m, and the positions, which nothing
pulls back, by 1. The map is taken by finite differences of the real period, so these are
measurements of the flown code, not of the law's model: they hold because, at rest, the held
command's effect over a period on the true dynamics is the law's prediction to first order.
"""

from __future__ import annotations

import numpy as np
import pytest

from breve.diagnostics.period_map import STEP, PeriodMap
from breve.inspection import load_target
from breve.model import load_robot
from breve.sim.loop import initial_damping, prepare
from breve.spec import load_spec
from conftest import SPECS
from tolerance import within

#: The diagonal gains (the closed forms are the diagonal law's; the automatic gains have theirs in
#: tests/test_tuning.py), stiffness off, actuators unlimited, no coverage (the map does not need it).
DAMPING_ONLY = ["controller.gains=spec", "inspection.enabled=false", "controller.com.K=0", "controller.base.gains.K=0",
                "controller.ee.gains.K_pos=0", "controller.ee.gains.K_rot=0",
                "controller.base.torque_limit=null", "controller.base.thrust_limit=null"]


@pytest.fixture(scope="module")
def robot():
    return load_robot("ur3_box")


def _period_map(robot, overrides):
    spec = load_spec(SPECS / "inspection_ideal.yaml", overrides)
    setup = prepare(spec, robot, load_target(spec.target))
    pm = PeriodMap(setup, robot, setup.guidance.reference_at(0.0, 0.0, 0.0, 0.0))
    M, D = initial_damping(setup, robot)
    mu = np.sort(np.real(np.linalg.eigvals(np.linalg.solve(M, D))))
    return spec, setup, pm, mu


def _closed_form(spec, robot, velocity_multipliers, nb: int) -> np.ndarray:
    """Every eigenvalue the map must have: the rates' multipliers, the CoM channel's (3), the
    positions' 1 (nv) and the last desired velocity's 0 (nb: nothing reads it without stiffness)."""
    dt = spec.controller.dt
    com = 1.0 - dt * spec.controller.com.D / robot.mass
    return np.concatenate([np.asarray(velocity_multipliers, dtype=complex), np.full(3, com), np.ones(robot.nv),
                           np.zeros(nb)]).astype(complex)


def _matched_gap(measured: np.ndarray, expected: np.ndarray) -> float:
    """Largest |measured - expected| after pairing the two multisets greedily, nearest first
    (relative to 1 + |expected|)."""
    left = list(expected)
    worst = 0.0
    for z in sorted(measured, key=lambda c: -abs(c)):
        j = int(np.argmin([abs(z - e) for e in left]))
        worst = max(worst, abs(z - left[j]) / (1.0 + abs(left[j])))
        left.pop(j)
    return worst


@pytest.mark.parametrize("damping, dt, multiplier, measured", [
    ("explicit", 0.003, lambda x: 1.0 - x, (7.0e-11, 9.5e-16)),                 # dt mu up to 3.35: one mode at -2.35
    ("implicit", 0.03, lambda x: 1.0 / (1.0 + x), (7.0e-11, 1.4e-10)),          # dt mu up to 33.5
    ("explicit_substeps", 0.03, lambda x: (1.0 - x / 2.0) ** 2, (7.0e-11, 8.0e-16)),  # two substeps: 247.8 at 33.5
])
def test_damping_only_loop_multiplies_each_rate_mode_by_the_law_multiplier(robot, damping, dt, multiplier, measured):
    extra = ["controller.damping_options.substeps=2"] if damping == "explicit_substeps" else []
    spec, setup, pm, mu = _period_map(robot, DAMPING_ONLY + [f"controller.damping={damping}", f"controller.dt={dt}"]
                                      + extra)
    res = pm.at(pm.state(setup.q0, setup.v0))
    nb = len(mu)
    expected = _closed_form(spec, robot, multiplier(dt * mu), nb)
    assert res.A.shape == (2 * robot.nv + nb,) * 2
    within(f"{damping}: period map eigenvalues vs closed form", _matched_gap(res.eigenvalues, expected), 1e-8,
           measured[0])
    within(f"{damping}: spectral radius vs closed form", abs(res.radius - np.abs(expected).max()) / res.radius, 1e-8,
           measured[1])


def test_a_one_period_delay_gives_the_roots_of_z2_minus_z_plus_dt_mu(robot):
    """Explicit damping held one period late: v_(k+1) = v_k - dt mu v_(k-1), so each rate mode
    gives both roots of z^2 - z + dt mu (complex past dt mu = 1/4: the fastest mode at 0.335 gives
    0.5 +- 0.291i); the held command is a state of the map (nv more coordinates)."""
    spec, setup, pm, mu = _period_map(robot, DAMPING_ONLY + ["controller.damping=explicit", "controller.delay=1",
                                                             "controller.dt=0.0003"])
    res = pm.at(pm.state(setup.q0, setup.v0))
    roots = np.concatenate([np.roots([1.0, -1.0, x]) for x in spec.controller.dt * mu])
    nb = len(mu)
    # the CoM channel is delayed too: its own quadratic
    dt_mu_c = spec.controller.dt * spec.controller.com.D / robot.mass
    com = np.tile(np.roots([1.0, -1.0, dt_mu_c]), 3)
    expected = np.concatenate([roots, com, np.ones(robot.nv), np.zeros(nb)]).astype(complex)
    # the held command's other coordinates (the arm's and the bus's beyond the modes) carry nothing
    expected = np.concatenate([expected, np.zeros(len(res.eigenvalues) - len(expected))])
    assert res.A.shape == (3 * robot.nv + nb,) * 2
    within("delay: eigenvalues vs the roots of z^2 - z + dt mu", _matched_gap(res.eigenvalues, expected), 1e-8, 7.0e-11)
    for z in np.roots([1.0, -1.0, spec.controller.dt * mu[-1]]):  # the fastest mode's complex pair
        assert abs(z.imag) > 0.2 and np.abs(res.eigenvalues - z).min() < 1e-6


def test_the_step_is_converged(robot):
    """Halving the finite-difference step changes the map of the reference mission's own
    controller (stiffness on, implicit damping, limits on) by 3e-10 of its largest entry."""
    spec = load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false", "controller.gains=spec"])
    setup = prepare(spec, robot, load_target(spec.target))
    pm = PeriodMap(setup, robot, setup.guidance.reference_at(0.0, 0.0, 0.0, 0.0))
    x = pm.state(setup.q0, setup.v0)
    a, b = pm.at(x, STEP), pm.at(x, STEP / 2)
    within("map at h vs h/2, relative to its largest entry", np.abs(a.A - b.A).max() / np.abs(a.A).max(), 1e-8, 3.0e-10)
    assert a.radius < 1.0 and b.radius < 1.0


def test_a_state_on_a_joint_stop_is_flagged(robot):
    """Past a joint's limit the plant's stop acts and a perturbation that crosses it reads as an
    enormous multiplier: the result names the joint instead of passing the number off as the
    loop's (the reference arm's start is inside every limit)."""
    spec = load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false", "controller.gains=spec"])
    setup = prepare(spec, robot, load_target(spec.target))
    pm = PeriodMap(setup, robot, setup.guidance.reference_at(0.0, 0.0, 0.0, 0.0))
    assert pm.at(pm.state(setup.q0, setup.v0)).outside_limits == ()
    q = setup.q0.copy()
    q[7 + 5] = robot.upper_limit[5]  # the last wrist joint (the camera's roll) on its upper stop
    assert pm.at(pm.state(q, setup.v0)).outside_limits == (5,)


def test_the_com_channel_is_its_zero_order_hold_closed_form(robot):
    """The seed's diagonal gains at the start: the slowest, largest multipliers are the
    CoM channel's (K = 0.5 N/m, D = 2 N s/m on the 15.68 kg robot), whose force is computed at the
    period's start and held while m a = f moves the CoM exactly (no internal motion moves it):
    the zero-order hold of m x'' = -K x - D x', eigenvalues of
    [[1 - dt^2 K / 2m, dt - dt^2 D / 2m], [-dt K / m, 1 - dt D / m]], three times."""
    spec = load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false", "controller.gains=spec"])
    setup = prepare(spec, robot, load_target(spec.target))
    from breve.diagnostics.period_map import start_period_map

    res = start_period_map(spec, setup, robot)
    dt, m, K, D = spec.controller.dt, robot.mass, spec.controller.com.K, spec.controller.com.D
    zoh = np.linalg.eigvals(np.array([[1 - dt * dt * K / (2 * m), dt - dt * dt * D / (2 * m)],
                                      [-dt * K / m, 1 - dt * D / m]]))
    com = [z for i, z in enumerate(res.eigenvalues) if res.tasks(i).get("CoM", 0.0) > 0.999]
    assert len(com) == 6
    within("CoM multipliers vs the zero-order hold", _matched_gap(np.array(com), np.tile(zoh, 3)), 1e-8, 5.7e-11)
    within("spectral radius vs the CoM's", abs(res.radius - np.abs(zoh).max()), 1e-8, 1.1e-10)
    assert res.task(0) == "CoM" and res.radius < 1.0


def test_at_the_automatic_gains_the_com_channel_is_the_zero_order_hold_of_its_asked_rate(robot):
    """The shipped spec (controller.gains: auto): the CoM gains are K = m omega^2, D = m mu with
    mu = controller.rates.com = 0.5 1/s and omega = mu / 2 zeta = 0.25 rad/s, so the CoM's
    zero-order hold (as above) has the real multipliers 0.99295 and 0.99203, whatever the
    robot's mass; the loop's largest multiplier is the first (the README's 0.99295)."""
    spec = load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false"])
    assert spec.controller.gains == "auto"
    setup = prepare(spec, robot, load_target(spec.target))
    from breve.diagnostics.period_map import start_period_map

    res = start_period_map(spec, setup, robot)
    dt, mu = spec.controller.dt, spec.controller.rates.com
    w = mu / (2 * spec.controller.rates.damping_ratio)
    zoh = np.linalg.eigvals(np.array([[1 - dt * dt * w * w / 2, dt - dt * dt * mu / 2], [-dt * w * w, 1 - dt * mu]]))
    within("radius vs the CoM's zero-order hold at the asked rate", abs(res.radius - np.abs(zoh).max()), 1e-8,
           1.1e-9)
    within("radius vs 0.99295 (README)", abs(res.radius - 0.99295), 5e-6, 4.6e-7)
    assert res.task(0) == "CoM"


def test_breve_check_names_the_unstable_mode_of_the_seed_law_on_the_true_robot(capsys):
    """specs/legacy_truth.yaml (the seed's explicit law on the multibody plant at 33 Hz): the period
    map's largest multiplier is the bus attitude's, near the law's own 1 - dt mu = -2.86, and check
    warns that the loop as flown is unstable; the reference mission's check says it is stable."""
    from breve.cli import check_command

    assert check_command(str(SPECS / "legacy_truth.yaml"), None, quiet=True) == 1  # the true loop is unstable
    err = " ".join(capsys.readouterr().err.split())
    assert "error: the loop as flown is unstable" in err and "--allow-unstable" in err
    assert check_command(str(SPECS / "legacy_truth.yaml"), None, quiet=True, allow_unstable=True) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "warning: closed-loop period map at the start" in err and "UNSTABLE" in err, err
    radius = float(err.split("closed-loop period map at the start")[1].split("spectral radius ")[1].split(",")[0])
    within("legacy on the true robot: radius - |1 - 3.86|", abs(radius - 2.86), 0.02, 8.2e-3)
    assert "(bus attitude 100 %)" in err
    assert check_command(str(SPECS / "inspection_ideal.yaml"), ["inspection.enabled=false"], quiet=True) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "the loop is stable near the start" in err and "(CoM 100 %)" in err, err


def test_along_the_path_the_com_channel_leads_everywhere_and_the_seed_law_is_unstable_everywhere(robot):
    """``path_period_maps`` with the robot on its moving reference at 24 points: on the reference
    mission every point's radius is the CoM channel's zero-order hold (the CoM's dynamics do not
    depend on the configuration; every other mode is inside it), to 1.1e-6: the thrust is held in
    the bus frame, which turns with the bus during the period on a moving reference; the seed's
    explicit law on the true robot is past 1 at every point, most in the bus attitude."""
    from breve.diagnostics.period_map import path_period_maps

    spec = load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false", "controller.gains=spec"])
    setup = prepare(spec, robot, load_target(spec.target))
    along = path_period_maps(spec, setup, robot)
    dt, m, K, D = spec.controller.dt, robot.mass, spec.controller.com.K, spec.controller.com.D
    zoh = np.abs(np.linalg.eigvals(np.array([[1 - dt * dt * K / (2 * m), dt - dt * dt * D / (2 * m)],
                                             [-dt * K / m, 1 - dt * D / m]]))).max()
    assert len(along.s) == 24 and along.outside_limits == () and set(along.task) == {"CoM"}
    within("radius along the path - the CoM's zero-order hold", np.abs(along.radius - zoh).max(), 1e-5, 1.1e-6)
    legacy = load_spec(SPECS / "legacy_truth.yaml", ["inspection.enabled=false"])
    setup = prepare(legacy, robot, load_target(legacy.target))
    along = path_period_maps(legacy, setup, robot)
    # past 2.8 between the poles; at the two poles, where the path turns tightly, two of the three
    # wheel axes are at their torque limit at that state (demand 0.077 N m against 0.05) and a
    # saturated axis has no loop gain left (measured 1.008, 1.011)
    assert np.all(along.radius[1:-1] > 2.8) and np.all(along.radius > 1.0)
    assert along.task[along.worst] == "bus attitude" and "UNSTABLE" in along.line()


def test_a_redundant_arm_adds_its_null_space_posture_mode():
    """The 7-joint ``ur3_7_box``, damping only, explicit at dt 0.003: the closed forms hold with
    the null row (nb = 10, nv = 13). D_breve has no null row (the posture law damps the null
    velocity on its own, at D_N = controller.arm.null_space.D = 2 1/s), so M_breve^-1 D_breve's
    null mode is 0 and the loop's is the posture law's 1 - dt D_N = 0.994, the mode wholly in the
    null space."""
    robot7 = load_robot("ur3_7_box")
    spec, setup, pm, mu = _period_map(robot7, DAMPING_ONLY + ["controller.arm.null_space.K=0", "robot.model=ur3_7_box",
                                                              "controller.damping=explicit", "controller.dt=0.003"])
    res = pm.at(pm.state(setup.q0, setup.v0))
    assert len(mu) == 10 and res.A.shape == (2 * robot7.nv + 10,) * 2
    assert np.sum(np.abs(mu) < 1e-9) == 1  # the null mode, undamped by D_breve
    mu_loop = np.where(np.abs(mu) < 1e-9, spec.controller.arm.null_space.D, mu)
    expected = _closed_form(spec, robot7, 1.0 - spec.controller.dt * mu_loop, len(mu))
    within("n = 7: eigenvalues vs closed form", _matched_gap(res.eigenvalues, expected), 1e-8, 7.0e-11)
    null = [res.eigenvalues[i] for i in range(len(res.eigenvalues))
            if abs(res.eigenvalues[i]) > 0.5 and res.tasks(i).get("null space", 0.0) > 0.999]
    assert len(null) == 1
    within("null-space mode - (1 - dt D_N)", abs(null[0] - (1.0 - spec.controller.dt * spec.controller.arm.null_space.D)),
           1e-8, 1.1e-15)



@pytest.mark.parametrize("name, measured", [("ur3_box", (1.1e-14, 9.9e-10)), ("ur3_7_box", (1.1e-14, 1.1e-9))])
def test_the_mujoco_backend_gives_the_same_period_map(name, measured):
    """The map of the same flown period with the plant on MuJoCo instead of Pinocchio's ABA
    (``plant.backend: mujoco``, the robot's MJCF twin), at the automatic gains: at the start the
    whole spectrum agrees to round-off (at rest over one period both integrate the same rigid
    bodies), and along the path, the robot moving, the radius to 1e-9 (the two integrators'
    own errors)."""
    from breve.diagnostics.period_map import path_period_maps, start_period_map

    maps = {}
    for backend in ("pinocchio", "mujoco"):
        spec = load_spec(SPECS / "inspection_ideal.yaml", [f"robot.model={name}", "inspection.enabled=false",
                                                     f"plant.backend={backend}", "controller.gains=auto"])
        robot = load_robot(name)
        setup = prepare(spec, robot, load_target(spec.target))
        assert type(setup.plant).__name__ == {"pinocchio": "PinocchioPlant", "mujoco": "MujocoPlant"}[backend]
        maps[backend] = (start_period_map(spec, setup, robot), path_period_maps(spec, setup, robot, points=6).radius)
    (a, ra), (b, rb) = maps["pinocchio"], maps["mujoco"]
    within(f"{name}: start spectrum, mujoco vs pinocchio", _matched_gap(b.eigenvalues, a.eigenvalues), 1e-12,
           measured[0])
    within(f"{name}: radius along the path, mujoco vs pinocchio", float(np.max(np.abs(rb - ra) / ra)), 1e-8,
           measured[1])


def test_breve_stability_maps_the_true_loop_along_the_path(tmp_path, capsys):
    """``breve stability`` on the seed's law on the true robot: besides dt mu over configurations,
    the period map's radius at 24 points along the path (JSON and ``period_map.png``): past 2.8 in
    the bus attitude between the poles, as ``breve check`` says (measured 2.8682)."""
    import json

    from breve.cli import stability_command

    assert stability_command(str(SPECS / "legacy_truth.yaml"), samples=8, out=str(tmp_path)) == 0
    record = json.loads((tmp_path / "stability.json").read_text())["period_map_along_path"]
    assert (tmp_path / "period_map.png").stat().st_size > 10_000
    worst = record["worst"]
    assert record["points"] == 24 and record["task"][worst] == "bus attitude"
    within("stability: largest radius along the path - 2.8682", abs(record["radius"][worst] - 2.8682), 1e-3, 4.8e-5)
    assert "largest spectral radius 2.8682" in capsys.readouterr().out


def test_the_mission_map_at_the_start_is_the_frozen_map_and_its_period_two_mode(robot):
    """breve.diagnostics.period_map.MissionPeriodMap steps the whole mission (Mission.step_from,
    guidance updating from the displaced CoM) where PeriodMap holds a frozen reference. At the
    start, on the damping-only explicit loop at dt mu 3.35, both are the same matrix (measured:
    0.0 apart, the reference at t = 0 is the start's) and read the law's period-2 mode
    1 - dt mu = -2.348."""
    from breve.diagnostics.period_map import MissionPeriodMap, start_period_map
    from breve.sim.loop import Mission

    spec, setup, pm, mu = _period_map(robot, DAMPING_ONLY + ["controller.damping=explicit", "controller.dt=0.003"])
    frozen = start_period_map(spec, setup, robot)
    mission = Mission(spec, robot, setup)
    before = mission.state()
    res = MissionPeriodMap(mission).take()
    within("mission map vs frozen map at the start", float(np.abs(res.A - frozen.A).max()), 1e-9, 0.0)
    lead = res.eigenvalues[0]
    within("mission map's leading multiplier vs 1 - dt mu_max", abs(lead - (1.0 - 0.003 * mu[-1])), 1e-8, 7e-11)
    assert abs(lead.imag) < 1e-12 and lead.real < -2.0
    after = mission.state()   # the map puts the mission back where it was
    assert after.step == before.step and np.array_equal(after.q, before.q) and np.array_equal(after.v, before.v)


@pytest.fixture(scope="module")
def scan_run(tmp_path_factory):
    """A 12 s flight of the scan aim (its swing, coverage and the automatic gains), logged (too
    short to score: the preflight says so)."""
    import breve.api as api
    from breve.sim.preflight import PreflightWarning

    out = tmp_path_factory.mktemp("scan") / "run"
    with pytest.warns(PreflightWarning):
        api.run(SPECS / "inspection_scan.yaml", out, ["simulation.duration=12"])
    return out


def test_on_the_scan_aim_the_flown_state_reads_the_com_hold_where_the_inward_stand_in_reads_growth(scan_run):
    """Mid-run on the scan aim (logged step 300, 9 s), the map of the mission's own step from its
    own state reads the CoM's zero-order hold 0.99295 (as at the start: the loop is stable, and the
    log does not grow); the doctor's reconstruction of the same logged state on a frozen inward
    reference (the scan's swing left out) reads a growing camera-rotation mode (measured 1.07):
    the reason the doctor reads the loop at its operating point, and why the flown states are
    read by the mission's own step."""
    from breve.diagnostics.period_map import MissionPeriodMap
    from breve.diagnostics.true_loop import TrueLoop
    from breve.model import robot_from_spec
    from breve.runlog import open_run
    from breve.sim.loop import Mission

    reader = open_run(scan_run)
    spec = load_spec(reader.spec)
    robot = robot_from_spec(spec.robot)
    mission = Mission(spec, robot, prepare(spec, robot, load_target(spec.target)))
    k = 300
    while mission.k < k:
        mission.step(record=False)
    assert np.array_equal(mission.q, reader.signal("q")[k])   # re-flown bit for bit
    flown = MissionPeriodMap(mission).take()
    dt, mu = spec.controller.dt, spec.controller.rates.com
    w = mu / (2 * spec.controller.rates.damping_ratio)
    zoh = np.linalg.eigvals(np.array([[1 - dt * dt * w * w / 2, dt - dt * dt * mu / 2], [-dt * w * w, 1 - dt * mu]]))
    within("flown state's radius vs the CoM's zero-order hold", abs(flown.radius - np.abs(zoh).max()), 1e-6, 2.7e-7)
    assert flown.task(0) == "CoM"
    stand_in = TrueLoop(reader.spec, reader).map_at(k)
    # measured 1.0700 (1.2399 when the scan spec slewed at the defaults, 6 deg/s and 3 deg/s^2)
    assert stand_in.radius > 1.03 and stand_in.task(0) == "camera rotation"


def test_breve_stability_on_a_run_reads_the_flown_states_period_two_mode(tmp_path, capsys):
    """``breve stability RUN_DIR`` re-flies the run and takes the map on 8 of its states: on the
    seed's law on the true robot the first states read the bus attitude's -2.8682 (as breve check
    at the start), the re-flown states equal the logged ones bit for bit (log_gap 0), and the
    figure is written."""
    import json

    import breve.api as api
    from breve.cli import stability_command

    run = tmp_path / "run"
    with pytest.warns(UserWarning):
        api.run(SPECS / "legacy_truth.yaml", run, ["simulation.duration=1.5"])
    assert stability_command(str(run), samples=8, out=str(tmp_path / "st")) == 0
    record = json.loads((tmp_path / "st" / "stability.json").read_text())["period_map_flown"]
    assert record["points"] == 8 and record["log_gap"] == 0.0
    assert (tmp_path / "st" / "period_map_flown.png").stat().st_size > 10_000
    worst = record["worst"]
    assert record["task"][worst] == "bus attitude" and record["step"][worst] <= 14
    within("flown: largest radius - 2.8682", abs(record["radius"][worst] - 2.8682), 1e-3, 4.8e-5)
    assert "on the flown states" in capsys.readouterr().out


def test_a_runs_recorded_start_map_is_breve_checks_whatever_the_run_flew(tmp_path):
    """The summary's period map at the start is taken on a setup of its own, so it is the start's
    and not the flown setup's (whose wheels end the run elsewhere): for two seeds of the reference
    mission with noise, each equal, entry for entry, to the map on a fresh setup as ``breve
    check`` takes it (taken on the flown setup instead, the radius moved by up to 1.5e-9 with
    the run's seed and length). A process keeps it by content: the second seed reads the kept record, and a
    changed gain takes a new one."""
    import json

    import breve
    from breve.diagnostics import start_record
    from breve.diagnostics.period_map import start_period_map, untaken
    from breve.model.loader import robot_from_spec

    noisy = ["simulation.duration=2", "uncertainty.enabled=true", "uncertainty.force_std=0.01",
             "uncertainty.state_position_std=0.001"]
    start_record._RECORDS = type(start_record._RECORDS)(4)
    records = []
    for seed in (1, 2):
        breve.run(SPECS / "inspection.yaml", out=tmp_path / f"s{seed}", overrides=noisy + [f"simulation.seed={seed}"])
        records.append(json.loads((tmp_path / f"s{seed}" / "summary.json").read_text())["period_map"])
    assert len(start_record._RECORDS) == 1
    spec = load_spec(SPECS / "inspection.yaml", noisy)
    robot = robot_from_spec(spec.robot)
    target = load_target(spec.target)
    fresh, _ = untaken(start_period_map, spec, prepare(spec, robot, target), robot)
    check = json.loads(json.dumps(fresh.record()))
    assert records[0] == check and records[1] == check
    breve.run(SPECS / "inspection.yaml", out=tmp_path / "gain", overrides=noisy + ["controller.rates.com=0.6"])
    other = json.loads((tmp_path / "gain" / "summary.json").read_text())["period_map"]
    assert len(start_record._RECORDS) == 2 and other["radius"] != check["radius"]
