"""The navigation filters riding along a mission (``navigation.enabled``): they change nothing
else, carry through a checkpoint, and their estimates stay inside their covariance on the
reference mission's own truth (its bus rates jittering under the thrusters' pulses)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SPECS, short

import breve
from breve.model import load_robot
from breve.runlog import open_run
from breve.sim.loop import Mission, prepare
from breve.sim.state import MissionState
from breve.spec import load_spec
from breve.inspection import load_target

NAV = ["navigation.enabled=true"]


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The reference mission (bus hardware), 40 s, with and without navigation."""
    out = tmp_path_factory.mktemp("nav")
    runs = {}
    for name, extra in (("off", []), ("on", NAV)):
        breve.run(SPECS / "inspection.yaml", out=out / name, overrides=short(40.0) + ["metrics.window_start=20"] + extra)
        runs[name] = open_run(out / name)
    return runs


def test_a_spec_without_navigation_dumps_and_hashes_as_before_the_section():
    spec = load_spec(SPECS / "inspection.yaml")
    assert "navigation" not in spec.model_dump(mode="json")
    assert "navigation" in load_spec(SPECS / "inspection.yaml", NAV).model_dump(mode="json")


def test_navigation_rides_along_without_changing_any_other_signal(flown):
    """Every signal of the run without navigation is bit for bit the same with it (its sensors
    draw from their own stream of the seed, and the controller still reads the truth)."""
    off, on = flown["off"].array_hashes(), flown["on"].array_hashes()
    assert set(off) < set(on)
    assert {k: on[k] for k in off} == off
    assert {k for k in on if k not in off} >= {"nav_attitude_error_deg", "nav_position_error", "nav_nees_attitude",
                                              "nav_nees_relative", "nav_attitude_sigma_deg", "nav_position_sigma"}


def test_navigation_adds_its_two_gates_to_the_scorecard(flown):
    """With navigation on the run is scored on the estimates' errors too (p99 under
    ``navigation.attitude_error_limit`` and ``position_error_limit``); without it, on nothing new."""
    rows = {r["name"]: r for r in flown["on"].summary["scorecard"]["rows"]}
    assert rows["nav_attitude_error_p99"]["status"] == "pass" and rows["nav_position_error_p99"]["status"] == "pass"
    assert rows["nav_attitude_error_p99"]["value"] < 0.02 and rows["nav_position_error_p99"]["value"] < 0.05
    assert not any(r["name"].startswith("nav_") for r in flown["off"].summary["scorecard"]["rows"])


@pytest.mark.slow
def test_the_reference_mission_flown_on_its_navigation_passes_its_gates(tmp_path):
    """``specs/inspection_nav.yaml`` (655 s, the controller on the estimate, the star tracker's
    samples 0.1 s late and the lidar's 0.2 s): every gate passes, the navigation rows too
    (measured: attitude estimate's error p99 0.0074 deg, position 0.013 m), and the camera's true
    position error is the CoM estimate's (p99 12.2 mm against 0.32 mm on the truth): what the
    navigation costs the camera."""
    result = breve.run(SPECS / "inspection_nav.yaml", out=tmp_path / "nav")
    rows = {r.name: r for r in result.scorecard.rows}
    assert result.scorecard.passed
    assert rows["nav_attitude_error_p99"].value < 0.01 and rows["nav_position_error_p99"].value < 0.02
    assert 0.005 < rows["camera_position_error_p99"].value < 0.03


def test_the_estimated_state_of_exact_estimates_is_the_true_state():
    """:meth:`Navigator.estimated_state` inverts the CoM map: given the truth as its estimates
    (attitude, bias, gyro rate, CoM position and velocity, joint angles and rates) it returns the
    mission's own ``(q, v)`` (the bus position and bus-frame velocity from Pinocchio's CoM of the
    estimated configuration), on the UR3 and on a 7-joint arm mid-mission."""
    from breve.dynamics import circumcentroidal

    for model in ("ur3_box", "ur3_7_box"):
        spec = load_spec(SPECS / "inspection.yaml", short(30.0) + NAV + [f"robot.model={model}"])
        robot = load_robot(spec.robot.model)
        mission = Mission(spec, robot, prepare(spec, robot, load_target(spec.target)))
        for _ in range(700):   # 21 s: past the start's ramp, cruising
            mission.step()
        nav, q, v = mission.setup.navigation, mission.q, mission.v
        assert np.abs(v[:3]).max() > 0.02   # a velocity to reconstruct (measured 0.037 m/s)
        data = robot.create_data()
        dyn = circumcentroidal(robot, q, v, data)
        nav.attitude.R_WB = data.oMi[1].rotation.copy()
        nav.omega_meas = v[3:6] + nav.attitude.bias
        nav.relative.x = np.concatenate([dyn.com, dyn.v_c])
        nav.q_read, nav.qdot_read = q[7:].copy(), v[6:].copy()
        q_est, v_est, _, _ = nav.estimated_state(robot, robot.create_data())
        sign = np.sign(q_est[6] * q[6])   # a quaternion and its negative are one attitude
        np.testing.assert_allclose(q_est[:3], q[:3], atol=1e-12)   # measured 4.4e-16 m
        np.testing.assert_allclose(sign * q_est[3:7], q[3:7], atol=1e-12)   # measured 1.1e-16
        np.testing.assert_allclose(q_est[7:], q[7:], atol=0)
        np.testing.assert_allclose(v_est, v, atol=1e-12)   # measured 2.8e-17


def test_navigation_control_without_navigation_is_refused():
    from breve.errors import SpecError

    with pytest.raises(SpecError, match="navigation.enabled"):
        load_spec(SPECS / "inspection.yaml", ["navigation.control=true"])


def test_the_report_draws_the_estimates_against_the_truth_in_their_3_sigma_bands(flown):
    """``navigation.png``: per axis the error (truth less estimate) and the filter's +-3 sigma;
    the figure's titles give the fraction inside, which the logged signals reproduce (measured
    99.97 % attitude, 99.2 % position on this 40 s run)."""
    from breve.diagnostics.figures import navigation_figure

    run = flown["on"]
    path = navigation_figure(run, run.path.parent / "figs")
    assert path.name == "navigation.png" and path.stat().st_size > 20_000
    e = np.asarray(run.signal("nav_attitude_error_B_deg"))
    sig = np.asarray(run.signal("nav_attitude_sigma_deg"))
    assert np.mean(np.abs(e) <= 3 * sig) > 0.97
    e = np.asarray(run.signal("nav_position_error_W"))
    sig = np.asarray(run.signal("nav_position_sigma"))
    assert np.mean(np.abs(e) <= 3 * sig) > 0.97
    assert np.allclose(np.linalg.norm(e, axis=1), run.signal("nav_position_error"), rtol=0, atol=1e-15)


def test_the_estimates_stay_inside_their_covariance_on_the_mission(flown):
    """Over the run's second half: the attitude error's NEES (6 dof: attitude and gyro bias) and
    the relative state's (6 dof) average inside chi-square's band for a time average of
    correlated samples, loosely (measured 3.8 and 9.7; over 150 s windows of 30 s read 1.7-8.1
    for the relative state); the attitude error's median is inside 3 sigma (measured 0.0032 deg
    against 0.0055 deg: the star tracker's 6 arcsec is 0.0017 deg); the encoders' error is at most
    half a count."""
    run = flown["on"]
    half = run.n_steps // 2
    for name, measured in (("nav_nees_attitude", 3.8), ("nav_nees_relative", 9.7)):
        mean = float(np.mean(np.asarray(run.signal(name))[half:]))
        assert 1.0 < mean < 12.0, (name, mean, measured)
    err = np.asarray(run.signal("nav_attitude_error_deg"))[half:]
    sig = np.asarray(run.signal("nav_attitude_sigma_deg"))[half:]
    assert np.median(err) < 3.0 * np.linalg.norm(sig, axis=1).max()
    assert float(np.max(run.signal("nav_encoder_error_max"))) <= 0.5 * 2 * np.pi / 2 ** 18 + 1e-15


def test_the_navigation_state_carries_through_a_checkpoint():
    """``step(state)`` with navigation on is a function of the state: restored from its bytes
    (the filters, the gyro's bias, the sensors' generator), the next 30 periods' navigation
    records equal those of the mission that went on."""
    spec = load_spec(SPECS / "inspection.yaml", short(5.0) + NAV)
    robot = load_robot(spec.robot.model)
    target = load_target(spec.target)
    mission = Mission(spec, robot, prepare(spec, robot, target))
    for _ in range(40):
        mission.step()
    saved = mission.state().to_bytes()
    ahead = [mission.step() for _ in range(30)]
    again = Mission(spec, robot, prepare(spec, robot, target))
    again.restore(MissionState.from_bytes(saved))
    replay = [again.step() for _ in range(30)]
    for a, b in zip(ahead, replay):
        for key in a:
            if key.startswith("nav_"):
                np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)


def test_the_filters_are_consistent_over_a_50_seed_campaign(tmp_path):
    """50 seeds of the reference mission (10 s each) on a real 2-worker Dask cluster, the
    campaign machinery's own seeding: the average of the runs' final NEES (6 dof each: runs are
    independent, the final time of each is one draw) inside the two-sided 95 % chi-square band
    for 50 runs (5.08-7.00); the fused samples' normalised innovations (each sensor's, arriving
    after its latency, 0.1 and 0.2 s) have unit mean square and are white (lag-1), pooled over
    the runs. Measured: NEES attitude 5.89, relative 5.79."""
    import warnings

    from breve.campaign import run_campaign
    from breve.navigation import chi2_interval

    campaign = {"name": "nav_consistency", "base": str(SPECS / "inspection.yaml"),
                "overrides": short(10.0) + NAV, "seeds": {"count": 50}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run_campaign(campaign, tmp_path / "c", workers=2)
    assert result.ok and len(result.records) == 50
    runs = [open_run(result.run_dir(r["case_id"])) for r in result.records]
    lo, hi = chi2_interval(6, 50)
    for name in ("nav_nees_attitude", "nav_nees_relative"):
        final = [float(run.signal(name)[-1]) for run in runs]
        assert lo <= np.mean(final) <= hi, (name, np.mean(final), (lo, hi))
    for flag, name in (("nav_star_tracker", "nav_star_innovation"), ("nav_relative_sample", "nav_relative_innovation")):
        pooled = _pooled_innovations(runs, flag, name)
        # measured: mean squares 1.092 1.086 1.026 (star tracker, 450 samples; bound +0.180) and
        # 1.033 0.993 1.025 (lidar, 442); lag-1 -0.051 0.051 -0.016 and -0.037 -0.051 -0.015 (bound 0.129)
        assert np.all(np.abs(pooled["mean_square"] - 1.0) <= pooled["mean_square_bound"]), (name, pooled)
        assert np.all(np.abs(pooled["lag1"]) <= pooled["lag1_bound"]), (name, pooled)


def _pooled_innovations(runs, flag: str, name: str) -> dict:
    """The fused samples' normalised innovations (``name``, at the periods ``flag`` is set) of
    independent runs, pooled per axis: their mean square (1 for an honest predicted covariance;
    its two-sided 99 % band for that many chi-square(1) draws) and their lag-1 autocorrelation
    (the consecutive pairs of each run, pooled: white within ``lag1_bound(pairs, 0.99)``). The
    bounds are 99 % ones because six statistics are checked at once."""
    from breve.navigation import chi2_interval, lag1_bound

    seqs = [np.asarray(run.signal(name))[np.asarray(run.signal(flag), dtype=bool)] for run in runs]
    x = np.concatenate(seqs)
    num = sum((s[:-1] * s[1:]).sum(axis=0) for s in seqs)
    pairs = sum(len(s) - 1 for s in seqs)
    lo, hi = chi2_interval(1, len(x), p=0.99)
    mean_square = (x * x).mean(axis=0)
    return {"samples": len(x), "mean_square": mean_square, "mean_square_bound": np.where(mean_square > 1, hi - 1, 1 - lo),
            "lag1": num / (x * x).sum(axis=0), "lag1_bound": lag1_bound(pairs, 0.99)}


@pytest.mark.slow
def test_the_sensor_grade_campaign_orders_the_camera_error_by_the_lidar(tmp_path):
    """``specs/campaigns/navigation_grades.yaml`` (6 whole missions, about 3 min on 2 workers):
    the camera's true position error follows the lidar's grade (measured p99 5.0, 13.6, 30.8,
    63.1 mm for 0.3x, 1x, 3x, 10x its noise), the 10x lidar fails the CoM estimate's gate and the
    consumer gyro the attitude estimate's (0.0209 deg); coverage is 0.9999 in every case."""
    import warnings

    from breve.campaign import run_campaign

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run_campaign(SPECS / "campaigns" / "navigation_grades.yaml", tmp_path / "c", workers=2)
    rows = [r["scorecard"] for r in result.records]
    cam = [r["camera_position_error_p99"] for r in rows]
    assert cam[1] < cam[0] < cam[2] < cam[3]
    assert [r["gates_passed"] for r in result.records] == [True, True, True, False, True, False]
    assert rows[3]["nav_position_error_p99"] > 0.05 and rows[5]["nav_attitude_error_p99"] > 0.02
    assert min(r["coverage_final"] for r in rows) > 0.9999


def test_the_keep_out_on_the_estimate_is_the_true_one_within_the_estimate_error(tmp_path):
    """Under ``navigation.control`` the robot's distance is also taken on the estimated
    configuration (its own pruned bounds): it differs from the true distance by no more than the
    CoM estimate's error plus 2 mm (the distance is 1-Lipschitz in each body's displacement, which
    is the bus's translation error plus what its attitude and the joints' errors swing; measured:
    |difference| - error at most -0.12 mm, the difference up to 29.6 mm in the first 40 s, where
    the error reaches 58.5 mm), and the gate's margin
    is that distance less keep_out.distance and 3 sigma of the CoM estimate."""
    result = breve.run(SPECS / "inspection_nav.yaml", out=tmp_path / "n",
                       overrides=short(40.0) + ["metrics.window_start=20"])
    run = open_run(tmp_path / "n")
    est, true = np.asarray(run.signal("nav_keep_out_distance")), np.asarray(run.signal("keep_out_distance"))
    err = np.asarray(run.signal("nav_position_error"))
    every = 5   # keep_out.every: both are taken at the same steps and held between
    at = np.arange(0, run.n_steps, every)
    assert np.all(np.abs(est[at] - true[at]) <= err[at] + 2e-3)
    sigma = np.asarray(run.signal("nav_position_sigma")).max(axis=1)
    margin = np.asarray(run.signal("nav_keep_out_margin"))
    np.testing.assert_allclose(margin[at], est[at] - (0.3 + 3.0 * sigma[at]), rtol=0, atol=1e-12)
    rows = {r.name: r for r in result.scorecard.rows}
    assert rows["nav_keep_out_margin_min"].status == "pass" and rows["keep_out_min"].value == true.min()
