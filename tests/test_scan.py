"""The scan aim (``guidance.camera.aim: scan``, :mod:`breve.guidance.scan`).

Guidance-level tests fly the reference alone (the CoM exactly on its reference, coverage marked
from the reference camera pose); the mission tests fly ``specs/inspection_scan.yaml`` on the
multibody plant. Every numeric bound is ``within(name, residual, bound, measured)`` (run with
``RELTOL_SCALE=0`` to print the residuals).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import SPECS, short
from tolerance import within

import breve
from breve.errors import SpecError
from breve.guidance import MissionGuidance
from breve.guidance.scan import AimSlew, ScanPlanner, candidate_swings, swing_rate, swing_rotation
from breve.inspection import CoverageMap, PinholeCamera, SphereTarget, load_target
from breve.inspection.camera import camera_from_spec
from breve.runlog import open_run
from breve.spec import dump_spec, load_spec, spec_hash

SCAN = SPECS / "inspection_scan.yaml"
DT = 0.03

#: spec_hash of specs/inspection.yaml since it flies controller.gains: auto and the camera axis
#: error is gated (the default gates changed; before, 9459d28e... with the diagonal gains and
#: 61b5a2a8dc5e... before the scan aim existed): the aim keys, left out of the dump at their
#: defaults, do not change it.
INSPECTION_HASH = "d4d82b43593d6479a45877db34ef7f56776314129440a25968b2e6dc39df0ba7"

#: Time [s] at which the inward aim's coverage first reaches 0.99 on specs/inspection.yaml,
#: measured (examples/scan_vs_inward.py; tests/scenarios/test_scan_vs_inward.py measures it again).
INWARD_T99 = 387.3


_camera = camera_from_spec


def fly(spec, n_steps: int):
    """References of ``n_steps`` steps with the CoM on its reference; coverage marked every
    ``inspection.mark_every`` steps from the reference camera pose. Returns (refs, guidance, cover)."""
    target = load_target(spec.target)
    g = MissionGuidance(target, spec.guidance)
    camera, cover = _camera(spec), CoverageMap(target)
    if spec.guidance.camera.aim == "scan":
        g.attach_coverage(cover, camera, target)
    p_c = g.start().p_cd_W
    refs, swings = [], []
    for k in range(n_steps):
        ref = g.update(k * DT, p_c, DT)
        refs.append(ref)
        swings.append(g.record())
        if k % spec.inspection.mark_every == 0:
            cover.mark(camera, ref.R_W_ed, ref.p_ed_W)
        p_c = ref.p_cd_W
    return refs, swings, g, cover


@pytest.fixture(scope="module")
def scan_flight():
    """180 s of the scan spec's reference (startup ramp included): 6000 steps, 60 re-plans."""
    return fly(load_spec(SCAN), 6000)


# --------------------------------------------------------------------------------------------
# Spec: defaults add nothing, bad options name their key
# --------------------------------------------------------------------------------------------


def test_default_aim_adds_nothing_to_the_dump_or_the_hash():
    spec = load_spec(SPECS / "inspection.yaml")
    assert spec.guidance.camera.aim == "inward"
    assert "aim" not in dump_spec(spec) and "scan:" not in dump_spec(spec)
    assert spec_hash(spec) == INSPECTION_HASH
    scan = load_spec(SCAN)
    assert "aim: scan" in dump_spec(scan) and spec_hash(scan) != INSPECTION_HASH
    # inward with non-default scan options keeps them (they are what the spec says)
    assert "cone_deg: 20.0" in dump_spec(load_spec({}, ["guidance.camera.scan.cone_deg=20"]))


@pytest.mark.parametrize("override, key", [
    ("guidance.camera.aim=sideways", "guidance.camera.aim"),
    ("guidance.camera.scan.cone_deg=0", "guidance.camera.scan.cone_deg"),
    ("guidance.camera.scan.cone_deg=75", "guidance.camera.scan.cone_deg"),
    ("guidance.camera.scan.rings=0", "guidance.camera.scan.rings"),
    ("guidance.camera.scan.per_ring=0", "guidance.camera.scan.per_ring"),
    ("guidance.camera.scan.replan_period=-1", "guidance.camera.scan.replan_period"),
    ("guidance.camera.scan.max_rate_deg=0", "guidance.camera.scan.max_rate_deg"),
    ("guidance.camera.scan.max_accel_deg=nan", "guidance.camera.scan.max_accel_deg"),
    ("guidance.camera.scan.score_rays_h=0", "guidance.camera.scan.score_rays_h"),
    ("guidance.camera.scan.horizon=-0.5", "guidance.camera.scan.horizon"),
])
def test_bad_scan_option_names_its_key(override, key):
    with pytest.raises(SpecError) as info:
        load_spec(SCAN, [override])
    assert info.value.key == key


def test_unknown_scan_key_and_scan_without_coverage(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("guidance:\n  camera:\n    aim: scan\n    scan:\n      cone: 30\n")
    with pytest.raises(SpecError) as info:
        load_spec(f)
    assert info.value.key == "guidance.camera.scan.cone" and "cone_deg" in str(info.value)
    with pytest.raises(SpecError) as info:
        load_spec(SCAN, ["inspection.enabled=false"])
    assert "guidance.camera.aim" in str(info.value) and "inspection.enabled" in str(info.value)


# --------------------------------------------------------------------------------------------
# Candidates, swing kinematics, slew
# --------------------------------------------------------------------------------------------


def test_candidates_lie_in_the_cone():
    cone = math.radians(30.0)
    c = candidate_swings(cone, 3, 8)
    assert c.shape == (25, 2) and np.all(c[0] == 0.0)
    r = np.linalg.norm(c, axis=1)
    assert np.allclose(np.sort(np.unique(np.round(r, 12))), [0.0, cone / 3, 2 * cone / 3, cone])
    # the camera axis of each candidate pose is |theta| from the bus's inward axis
    planner = ScanPlanner(SphereTarget(1.0), PinholeCamera(), load_spec(SCAN).guidance.camera.scan)
    R_bd = pin.exp3(np.array([0.3, -0.2, 0.5]))
    R, p = planner.poses(np.array([0.0, 0.0, 3.0]), R_bd, 0.275)
    angle = np.arccos(np.clip(R[:, :, 2] @ R_bd[:, 2], -1, 1))
    within("candidate axis angle - |theta| [rad]", np.abs(angle - r).max(), 1e-12, measured=8.6e-16)
    assert angle.max() <= cone + 1e-12
    within("candidate camera distance from the CoM - standoff [m]",
           np.abs(np.linalg.norm(p - [0.0, 0.0, 3.0], axis=1) - 0.275).max(), 1e-14, measured=2.8e-16)


def test_swing_rate_is_the_derivative_of_the_swing():
    theta, theta_dot, h = np.array([0.3, -0.4]), np.array([0.05, 0.08]), 1e-6
    w = pin.log3(swing_rotation(theta + h * theta_dot) @ swing_rotation(theta - h * theta_dot).T) / (2 * h)
    within("swing rate vs central difference [rad/s]", np.abs(w - swing_rate(theta, theta_dot)).max(), 1e-9,
           measured=3.0e-11)


def test_slew_respects_rate_acceleration_and_cone():
    """Goals jump between random candidates every 1 to 150 steps (200 seeded sequences)."""
    cone, vmax, amax = math.radians(30.0), math.radians(6.0), math.radians(3.0)
    cands = candidate_swings(cone, 3, 8)
    worst_r = worst_v = worst_a = 0.0
    for seed in range(200):
        rng = np.random.default_rng(seed)
        every = int(rng.integers(1, 150))
        slew, goal = AimSlew(cone, vmax, amax), cands[0]
        prev = slew.theta_dot.copy()
        for k in range(3000):
            if k % every == 0:
                goal = cands[rng.integers(len(cands))]
            slew.advance(goal, DT)
            worst_r = max(worst_r, float(np.linalg.norm(slew.theta)))
            worst_v = max(worst_v, float(np.linalg.norm(slew.theta_dot)))
            worst_a = max(worst_a, float(np.linalg.norm(slew.theta_dot - prev)) / DT)
            prev = slew.theta_dot.copy()
    within("swing past the cone [rad]", max(worst_r - cone, 0.0), 2e-5, measured=5.6e-6)
    within("swing rate past max_rate [rad/s]", max(worst_v - vmax, 0.0), 1e-12, measured=2.8e-17)
    within("swing acceleration past max_accel [rad/s^2]", max(worst_a - amax, 0.0), 1e-12, measured=8.3e-16)
    # and it arrives: a held goal is reached and held still
    slew = AimSlew(cone, vmax, amax)
    for _ in range(1000):
        slew.advance(cands[-1], DT)
    within("held goal reached [rad]", np.linalg.norm(slew.theta - cands[-1]), 1e-12, measured=0.0)
    within("held goal: rate at rest [rad/s]", np.linalg.norm(slew.theta_dot), 1e-12, measured=0.0)


@pytest.mark.parametrize("rate_deg, accel_deg, warned, past_deg", [
    (6.0, 0.3, True, 2.37),     # the swing leaves the 30 deg cone: 2.365 deg past measured
    (2.5, 0.3, False, 0.0),     # specs/inspection_scan.yaml's limits: 28.79 deg at most measured
    (6.0, 3.0, False, 1.7e-4),  # the scan defaults: 1.66e-4 deg past measured (the discrete braking)
])
def test_the_preflight_warns_of_the_slew_limits_that_let_the_swing_leave_its_cone(rate_deg, accel_deg, warned,
                                                                                   past_deg):
    """max_rate^2 / cone past 3/4 of max_accel: the edge braking cannot cover the outward turn of
    crossing at full rate, and goals switched every 9 s (40000 steps, seeded) carry the swing out
    of the cone; the preflight says so, and is silent where the slew holds it."""
    from breve.sim.preflight import scan_slew_warnings

    spec = load_spec(SCAN, [f"guidance.camera.scan.max_rate_deg={rate_deg}",
                            f"guidance.camera.scan.max_accel_deg={accel_deg}"])
    lines = scan_slew_warnings(spec)
    assert bool(lines) == warned and all("guidance.camera.scan" in line for line in lines)
    cone = math.radians(30.0)
    cands = candidate_swings(cone, 3, 8)
    rng = np.random.default_rng(0)
    slew, goal, worst = AimSlew(cone, math.radians(rate_deg), math.radians(accel_deg)), cands[0], 0.0
    for k in range(40000):
        if k % 300 == 0:
            goal = cands[rng.integers(len(cands))]
        slew.advance(goal, DT)
        worst = max(worst, math.hypot(*slew.theta))
    past = math.degrees(worst - cone)
    if warned:
        assert past > 1.0, past
    else:
        within("swing past the cone [deg]", max(past, 0.0), 1e-3, measured=past_deg)


# --------------------------------------------------------------------------------------------
# The scan reference: smooth, the bus's reference untouched, deterministic
# --------------------------------------------------------------------------------------------


def test_scan_reference_is_smooth_and_its_feed_forward_is_its_rate(scan_flight):
    refs, swings, g, _ = scan_flight
    o = load_spec(SCAN).guidance.camera.scan
    theta = np.array([s["aim_swing"] for s in swings])
    rate = np.array([s["aim_swing_rate"] for s in swings])
    moved = np.degrees(np.linalg.norm(theta, axis=1)).max()
    assert moved > 0.9 * o.cone_deg  # the arm is used: the aim reaches the cone's edge
    within("swing rate past max_rate [deg/s]", np.degrees(np.linalg.norm(rate, axis=1)).max() - o.max_rate_deg,
           1e-9, measured=1.8e-15)
    accel = np.degrees(np.linalg.norm(np.diff(rate, axis=0), axis=1)).max() / DT
    within("swing acceleration past max_accel [deg/s^2]", accel - o.max_accel_deg, 1e-9, measured=2.5e-14)
    within("swing past the cone [deg]", max(np.degrees(np.linalg.norm(theta, axis=1)).max() - o.cone_deg, 0.0),
           1e-3, measured=0.0)
    # the swing is the integral of its rate, step to step
    within("theta_(k+1) - theta_k - theta_dot_k dt [rad]", np.abs(theta[1:] - theta[:-1] - rate[:-1] * DT).max(),
           1e-15, measured=2.8e-17)
    # omega_ed_W is the camera reference's rotation rate: log(R_(k+1) R_k^T) / dt (first order)
    R = np.array([r.R_W_ed for r in refs])
    w = np.array([r.omega_ed_W for r in refs])
    fd = np.array([pin.log3(R[k + 1] @ R[k].T) / DT for k in range(len(R) - 1)])
    within("camera rate feed-forward vs finite difference [rad/s]", np.abs(fd - w[:-1]).max(), 5e-4, measured=5.2e-5)
    # the camera position reference relative to the CoM moves at nu's linear part
    rel = np.array([r.p_ed_W - r.p_cd_W for r in refs])
    nu = np.array([r.nu_e_plus_des[:3] for r in refs])
    within("camera CoM-relative velocity feed-forward vs finite difference [m/s]",
           np.abs(np.diff(rel, axis=0) / DT - nu[:-1]).max(), 5e-4, measured=7.3e-5)
    within("camera standoff from the CoM reference - 0.275 [m]", np.abs(np.linalg.norm(rel, axis=1) - 0.275).max(),
           1e-14, measured=2.8e-16)


def test_bus_reference_is_the_inward_aims(scan_flight):
    """The bus keeps pointing inward: the scan aim changes the camera reference only."""
    refs, _, _, _ = scan_flight
    inward, _, _, _ = fly(load_spec(SCAN, ["guidance.camera.aim=inward"]), len(refs))
    for a, b in zip(refs, inward):
        for name in ("s", "s_dot", "p_cd_W", "v_cd_W", "a_cd_W", "R_W_bd", "omega_bd_D"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert max(np.linalg.norm(a.p_ed_W - b.p_ed_W) for a, b in zip(refs, inward)) > 0.1  # the camera differs


def test_scan_reference_is_deterministic(scan_flight):
    refs, _, _, cover = scan_flight
    again, _, _, cover2 = fly(load_spec(SCAN), len(refs))
    for a, b in zip(refs, again):
        assert np.array_equal(a.R_W_ed, b.R_W_ed) and np.array_equal(a.nu_e_plus_des, b.nu_e_plus_des)
    assert np.array_equal(cover.counts, cover2.counts)


# --------------------------------------------------------------------------------------------
# The scorer
# --------------------------------------------------------------------------------------------


def test_planner_picks_the_unseen_half():
    """Known answer: a unit sphere, the camera 0.325 m above its pole (the frustum on the sphere
    whichever candidate), its +x half already seen: the planner turns the camera toward -x, and
    every candidate toward -x outscores its mirror toward +x."""
    target = SphereTarget(1.0)
    planner = ScanPlanner(target, PinholeCamera(), load_spec(SCAN).guidance.camera.scan)
    cover = CoverageMap(target)
    p_cd = np.array([0.0, 0.0, 1.6])
    R_bd = np.diag([1.0, -1.0, -1.0])        # z toward the centre, x along world x
    cover.mark_triangles(np.flatnonzero(target.triangle_centroids[:, 0] > 0.0))
    goal = planner.plan(p_cd, R_bd, 0.275, cover.counts)
    z = R_bd @ swing_rotation(goal)[:, 2]
    assert z[0] < -0.2  # ring 2 (20 deg), azimuth 45 deg off -x measured: z_x = -0.24
    scores = planner.last_scores
    # mirror about the world x = 0 plane: the swing (theta_x, theta_y) -> (theta_x, -theta_y)
    index = {tuple(np.round(c, 12)): i for i, c in enumerate(planner.candidates)}
    R, _ = planner.poses(p_cd, R_bd, 0.275)
    pairs = [(i, index[tuple(np.round(c * [1.0, -1.0], 12))]) for i, c in enumerate(planner.candidates)
             if R[i, 0, 2] < -1e-9]
    assert len(pairs) == 11 and all(R[m, 0, 2] > 1e-9 for _, m in pairs)
    assert all(scores[i] > scores[m] for i, m in pairs)
    # everything seen: nothing to gain anywhere, back to the inward axis
    cover.mark_triangles(np.arange(len(target.triangle_areas)))
    assert np.array_equal(planner.plan(p_cd, R_bd, 0.275, cover.counts), np.zeros(2))
    assert planner.last_scores.max() == 0.0


# --------------------------------------------------------------------------------------------
# Missions
# --------------------------------------------------------------------------------------------


def test_scan_mission_is_bit_identical_run_to_run(tmp_path):
    a = breve.run(SCAN, out=tmp_path / "a", overrides=short(40))
    b = breve.run(SCAN, out=tmp_path / "b", overrides=short(40))
    ha, hb = open_run(a.run_dir).array_hashes(), open_run(b.run_dir).array_hashes()
    assert ha == hb and "aim_swing" in ha


def _t99(reader) -> float | None:
    t, c = reader.signal("t"), reader.signal("coverage")
    return float(t[np.argmax(c >= 0.99)]) if c.max() >= 0.99 else None


@pytest.mark.slow
def test_at_the_scan_defaults_the_swings_fill_the_wheels(tmp_path):
    """Why specs/inspection_scan.yaml slews gently: at the scan defaults (6 deg/s, 3 deg/s^2) the
    arm's reaction fills the reference wheels to their capacity and turns the bus past the
    pointing gate (~12 s)."""
    res = breve.run(SCAN, out=tmp_path / "defaults", overrides=["guidance.camera.scan.max_rate_deg=6",
                                                                 "guidance.camera.scan.max_accel_deg=3"])
    card = res.scorecard
    assert not card.passed and card.row("wheel_momentum_capacity").value >= 1.0   # measured 1.0 (saturated)
    within("bus pointing error max [deg] past its 1 deg gate", abs(card.row("bus_pointing_error_max").value - 1.75),
           0.25, measured=0.003)   # measured 1.753 deg


def test_scan_mission_covers_in_three_quarters_of_the_inward_time(tmp_path, ur3):
    """specs/inspection_scan.yaml: the scan aim on the 3-turn helix, on the reference bus
    hardware, reaches coverage 0.99 in 0.63 of the inward aim's time on the reference 5-turn helix,
    every gate passing (the wheels at a third of their capacity), the arm inside its joint limits
    and well clear of singular."""
    res = breve.run(SCAN, out=tmp_path / "scan")
    reader = open_run(res.run_dir)
    assert res.status == "complete" and res.scorecard.passed, [r.name for r in res.scorecard.rows if r.status in ("fail", "n/a")]
    t99 = _t99(reader)
    assert t99 is not None
    within("scan t99 / inward t99 (goal 0.75)", t99 / INWARD_T99, 0.75, measured=245.7 / 387.3)
    q = reader.signal("q")[:, 7:]
    assert np.all(q >= ur3.lower_limit) and np.all(q <= ur3.upper_limit)
    excursion = np.degrees(q.max(axis=0) - q.min(axis=0))
    assert excursion[:4].min() > 10.0  # the arm moves: 45, 25, 26, 11, 0.2, 15 deg measured
    card = res.scorecard
    within("0.3 m / keep-out min (gate: < 1)", 0.3 / card.row("keep_out_min").value, 1.0, measured=0.3 / 0.712)
    within("camera position error max, whole log [m]", card.row("camera_position_error_max").value, 0.01,
           measured=4.0e-4)
    # the arm's reaction on the bus: 1.2e-2 deg on the idealised bus's torque, 0.47 on the wheels
    within("bus pointing error max, whole log [deg] (gate 1)", card.row("bus_pointing_error_max").value, 1.0,
           measured=0.470)
    within("wheel momentum over capacity (gate 1)", card.row("wheel_momentum_capacity").value, 1.0, measured=0.339)
    within("0.05 / s_min_J min over the log", 0.05 / reader.signal("s_min_J").min(), 1.0, measured=0.05 / 0.094)
    swing = np.degrees(np.linalg.norm(reader.signal("aim_swing"), axis=1)).max()
    within("largest swing [deg] (cone 30)", swing, 30.0 + 1e-3, measured=27.2)
