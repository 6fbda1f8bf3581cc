"""Keep-out distance (breve.inspection.keepout): known-answer geometry, the reference robot
against the satellite, and a short mission's log and gate."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import trimesh

import breve
from breve.inspection import load_target
from breve.inspection.keepout import BOUND_SLACK, KeepOut, Primitive, distance, robot_bodies
from breve.model import load_robot
from breve.sim.loop import prepare
from breve.spec import load_spec
from breve.spec.schema import MissionSpec
from conftest import SPECS, short
from tolerance import within

SPHERE = trimesh.creation.icosphere(subdivisions=4, radius=1.0)  # the 'sphere' target's mesh
# Discretisation: the mesh lies between the unit sphere (its vertices) and the sphere through
# the face planes' nearest point to the centre, 1 - EPS (EPS measured: 1.14e-3).
EPS = 1.0 - float(np.min(np.abs(np.einsum("ij,ij->i", SPHERE.face_normals, SPHERE.triangles[:, 0]))))


def _at(p, R=np.eye(3)):
    return pin.SE3(np.asarray(R, float), np.asarray(p, float))


def test_discretisation_error_is_small():
    within("icosphere(4) face-plane depth below the unit sphere", EPS, 2e-3, 1.14e-3)


@pytest.mark.parametrize("prim, analytic", [
    (Primitive("sphere", _at([0, 0, 2.0]), radius=0.1), 0.9),                   # |c| - 1 - r
    (Primitive("sphere", _at([1.2, -0.9, 0.4]), radius=0.05), math.sqrt(1.44 + 0.81 + 0.16) - 1.05),
    # capsule along x at height 1.5: nearest point the segment's middle, 1.5 - 1 - r
    (Primitive("capsule", _at([0, 0, 1.5], pin.utils.rotate("y", math.pi / 2)), radius=0.05, length=0.6), 0.45),
    # capsule pointing at the centre: its lower end point 1.3 - 0.2, minus r
    (Primitive("capsule", _at([0, 1.5, 0], pin.utils.rotate("x", math.pi / 2)), radius=0.02, length=0.4), 0.28),
    # box centred at x = 1.6, half 0.1: its -x face at 1.5
    (Primitive("box", _at([1.6, 0, 0]), half=(0.1, 0.2, 0.2)), math.sqrt(1.5 ** 2 + 0.0) - 1.0),
])
def test_known_answer_outside(prim, analytic):
    d, i = distance([prim], SPHERE)
    assert i == 0
    # the mesh is inside the sphere: the distance is at least the analytic one, and at most EPS more
    # (the box face is flat: its nearest surface point is on the x axis, the same bound holds)
    within(f"{prim.kind} mesh distance minus analytic (below)", analytic - d, 1e-9, 0.0)
    within(f"{prim.kind} mesh distance minus analytic (above)", d - analytic, EPS + 1e-9, 6.0e-4)


def test_nearest_of_several_and_penetration():
    far = Primitive("sphere", _at([0, 0, 3.0]), radius=0.1)
    near = Primitive("sphere", _at([0, 0, 1.3]), radius=0.1)
    d, i = distance([far, near], SPHERE)
    assert i == 1 and abs(d - 0.2) <= EPS + 1e-9
    crossing = Primitive("capsule", _at([0, 0, 1.0]), radius=0.05, length=0.2)   # across the surface
    inside = Primitive("sphere", _at([0.1, 0, 0]), radius=0.1)                   # wholly inside
    deep_box = Primitive("box", _at([0, 0, 0.3]), half=(0.1, 0.1, 0.1))
    for p in (crossing, inside, deep_box):
        assert distance([p], SPHERE)[0] <= 0.0, p
    # wholly inside: minus the depth of its surface below the mesh, 1 - 0.2 (to EPS)
    within("inside sphere's signed distance", abs(distance([inside], SPHERE)[0] + 0.8), EPS + 1e-9, 9.6e-4)


@pytest.fixture(scope="module")
def reference():
    spec = load_spec(SPECS / "inspection.yaml")
    robot = load_robot(spec.robot.model)
    target = load_target(spec.target)
    return spec, robot, target, prepare(spec, robot, target)


def test_reference_robot_initial_state(reference):
    spec, robot, target, setup = reference
    data = robot.create_data()
    pin.forwardKinematics(robot.model, data, setup.q0)
    ko = setup.keep_out
    assert ko is not None and len(ko.names) == 14 and ko.names[0] == "bus" and ko.names[-1] == "camera"
    res = ko.update(data)
    ref = ko.brute(data)
    assert (res.distance, res.body) == (ref.distance, ref.body)
    # brute force on the vertices: every body's mesh distance is at most its distance to the
    # nearest vertex, and at least that minus the largest triangle's circumradius
    V = np.asarray(target.mesh.vertices)
    tri = target.mesh.triangles
    circum = float(np.max(np.linalg.norm(tri - tri.mean(axis=1, keepdims=True), axis=2)))
    prims = ko.world_primitives(data)
    cam = prims[-1]
    d_cam = distance([cam], target.mesh)[0]
    v_cam = float(np.min(np.linalg.norm(V - cam.pose.translation, axis=1))) - cam.radius
    assert v_cam - circum <= d_cam <= v_cam + 1e-12
    assert res.distance <= d_cam
    # the start is above the north pole: CoM 1 m outside the bounding sphere, camera 0.275 m
    # toward the target, nearest body the camera; measured 1.84277 m (the dish rim, z = 0.70)
    assert ko.names[res.body] == "camera"
    within("initial keep-out distance [m]", abs(res.distance - 1.84277), 1e-4, 2.2e-6)
    assert res.distance > spec.keep_out.distance


def test_pruned_matches_every_body_along_a_path(reference):
    spec, robot, target, setup = reference
    ko = KeepOut(robot, target)
    data = robot.create_data()
    rng = np.random.default_rng(0)
    q = setup.q0.copy()
    calls = 0
    for _ in range(60):  # a random walk of the bus and joints
        q[0:3] += rng.normal(0.0, 0.01, 3) - 0.02 * q[0:3] / np.linalg.norm(q[0:3])
        q[7:] += rng.normal(0.0, 0.02, robot.n_arm)
        pin.forwardKinematics(robot.model, data, q)
        res = ko.update(data)
        calls += res.n_exact
        assert res.distance == ko.brute(data).distance
    assert calls < 60 * len(ko.names) / 2  # the bound skips most bodies


def test_defaults_and_short_mission(tmp_path):
    spec = MissionSpec()
    gate = spec.metrics.gates[-1]
    assert gate.name == "keep_out_min" and gate.reduction == "min" and gate.op == ">"
    assert gate.limit == spec.keep_out.distance and gate.window_start == 0.0
    assert spec.keep_out.enabled is None and spec.keep_out.every >= 1
    res = breve.run(SPECS / "inspection.yaml", out=tmp_path / "ko", overrides=short(3))
    reader = breve.runlog.open_run(res.run_dir)
    d = np.asarray(reader.signal("keep_out_distance"))
    body = np.asarray(reader.signal("keep_out_body"))
    assert len(d) == reader.n_steps and np.all(np.isfinite(d)) and body.min() >= 0
    row = res.scorecard.row("keep_out_min")
    assert row.value == pytest.approx(float(d.min()), rel=0, abs=0) and row.status == "pass"
    # measured 1.84254 m (the camera descends 0.2 mm in the first 3 s)
    within("short mission min keep-out distance [m]", abs(row.value - 1.84254), 1e-4, 5e-7)
    off = breve.run(SPECS / "inspection.yaml", out=tmp_path / "off", overrides=short(0.3) + ["keep_out.enabled=false"])
    assert "keep_out_distance" not in breve.runlog.open_run(off.run_dir).signals()


def _walk(robot, q0, rng, n, step_p=0.01, step_R=0.02, step_q=0.05, inward=0.02):
    """n configurations of a random walk of the bus (drifting ``inward`` [m] a step toward the
    target) and the joints."""
    q = q0.copy()
    for _ in range(n):
        q[0:3] += rng.normal(0.0, step_p, 3) - inward * q[0:3] / np.linalg.norm(q[0:3])
        R = pin.exp3(rng.normal(0.0, step_R, 3)) @ pin.Quaternion(q[3:7]).matrix()
        q[3:7] = pin.Quaternion(R).coeffs()
        q[7:] += rng.normal(0.0, step_q, robot.n_arm)
        yield q.copy()


def test_bound_is_a_lower_bound(reference):
    """Eq. 1 of KeepOut: at every state each body's bound is below its exact distance, with
    margin to spare beyond BOUND_SLACK (which covers coal's own error only)."""
    spec, robot, target, setup = reference
    ko = KeepOut(robot, target)
    data = robot.create_data()
    pin.forwardKinematics(robot.model, data, setup.q0)
    ko.update(data)
    slack = []
    for q in _walk(robot, setup.q0, np.random.default_rng(1), 80):
        pin.forwardKinematics(robot.model, data, q)
        b = ko.bound(data)
        exact = np.array([ko.exact(i, data) for i in range(len(ko.names))])
        slack.append(exact - (b + BOUND_SLACK))
        ko.update(data)
    slack = np.concatenate(slack)
    # the geometric bound alone (without BOUND_SLACK) holds: smallest margin measured 1.56e-5 m,
    # median 2.1e-2 m; every body is bounded (a floor for each after the first update)
    assert np.all(np.isfinite(slack)) and float(slack.min()) >= 0.0


def test_cut_call_is_the_full_call_or_its_level(reference):
    """_Target.distance(..., below): the full call's bits when the distance is below ``below``,
    ``below`` itself otherwise (coal's traversal started from that minimum)."""
    spec, robot, target, setup = reference
    ko = KeepOut(robot, target)
    data = robot.create_data()
    for q in _walk(robot, setup.q0, np.random.default_rng(2), 5):
        pin.forwardKinematics(robot.model, data, q)
        for i in range(len(ko.names)):
            M = data.oMi[ko._joints[i]] * ko._local[i]
            d = ko._tgt.distance(ko._compute[i], M)
            assert d > 0.0
            for below in (d * 0.5, d, math.nextafter(d, math.inf), d + 1e-6, d + 0.1):
                cut = ko._tgt.distance(ko._compute[i], M, below)
                assert cut == (d if d < below else below), (ko.names[i], below)


def test_tie_goes_to_the_lower_index_as_brute(reference):
    """Two identical bodies: brute's argmin is the first; so is update's, whichever it visits
    first (the later one is cut just above the minimum so that a tie shows)."""
    spec, robot, target, setup = reference
    bodies = robot_bodies(robot)
    ko = KeepOut(robot, target, bodies=[bodies[-1]] + bodies)  # the camera twice: 0 and 14
    data = robot.create_data()
    for k, q in enumerate(_walk(robot, setup.q0, np.random.default_rng(3), 6)):
        pin.forwardKinematics(robot.model, data, q)
        if k % 2:
            ko._last[0] += 1.0  # visit the twin at 14 first
        res, ref = ko.update(data), ko.brute(data)
        assert (res.distance, res.body) == (ref.distance, ref.body) and ref.body == 0


def test_pruned_cost_on_mission_states(reference):
    """Along a mission-like path (the bus about 1.5 cm per update, the arm barely moving) most
    bodies are skipped, and most of the calls made are cut ones."""
    spec, robot, target, setup = reference
    ko = KeepOut(robot, target)
    data = robot.create_data()
    full, calls, n = 0, 0, 0
    for q in _walk(robot, setup.q0, np.random.default_rng(4), 60, step_p=0.009, step_R=0.002, step_q=0.002, inward=0.0):
        pin.forwardKinematics(robot.model, data, q)
        res = ko.update(data)
        assert (res.distance, res.body) == (ko.brute(data).distance, ko.brute(data).body)
        if n:  # after the first update, which computes every body in full
            calls += res.n_exact
            full += res.n_exact - res.n_cut
        n += 1
    # measured: 2.68 coal calls per update, of which 1.88 not cut (found below the level); the
    # former q-based bound made 3.10 full calls on this walk (the reference mission: 3.20 and
    # 1.56 against 3.11 full, bench/keepout_cost.py)
    assert calls < 3.0 * (n - 1) and full < 2.2 * (n - 1)


def test_ball_distances_are_the_surface_distance_less_the_radius(reference):
    """coal's ball-to-mesh distance against the brute-force closest point on the mesh
    (:func:`breve.inspection.raycast.closest_points`, Ericson's Voronoi-region test), at path
    points of the reference orbit."""
    from breve.inspection.keepout import ball_distances
    from breve.inspection.raycast import closest_points

    spec, robot, target, setup = reference
    pts = np.asarray(setup.guidance.helix.points_W)[::1000]
    _, surface, _ = closest_points(target.mesh.vertices, target.mesh.faces, pts)
    for radius in (0.0, 0.315, 0.8):
        d = ball_distances(target, pts, radius)
        within(f"ball of {radius} m: coal - (closest point - radius) [m]", np.abs(d - (surface - radius)).max(),
               1e-9, 4.5e-16)


@pytest.mark.parametrize("mesh", ["satellite", "Juno.stl"])
def test_the_least_ball_distance_on_a_path_is_the_full_sequences_with_a_tenth_of_the_calls(reference, mesh):
    """:func:`nearest_ball` (the path keep-out's minimum, by Lipschitz branch and bound with cut
    coal calls) returns the same bits and index as the minimum of every sample's full call, on the
    reference orbit about the reference satellite and about NASA's Juno model at 3 m."""
    from breve.inspection.keepout import ball_distances, nearest_ball, robot_reach
    from breve.sim.preflight import PATH_KEEP_OUT_STRIDE

    spec, robot, target, setup = reference
    if mesh != "satellite":
        spec = load_spec(SPECS / "inspection.yaml", [f"target.mesh={SPECS / 'targets' / mesh}", "target.size=3.0"])
        target = load_target(spec.target)
        setup = prepare(spec, robot, target)
    reach, _ = robot_reach(robot, setup.q0)
    pts = np.asarray(setup.guidance.helix.points_W)[::PATH_KEEP_OUT_STRIDE]
    d_all = ball_distances(target, pts, reach)
    d, i, calls = nearest_ball(target, pts, reach)
    assert (d, i) == (float(d_all.min()), int(np.argmin(d_all)))
    # measured: 194 (satellite), 296 (Juno) of 2001 centres
    assert calls < 0.2 * len(pts)


def test_the_least_ball_distance_through_the_target_and_on_a_tie():
    """Centres on a line through the icosphere (inside: negative, computed in full, never cut)
    and a sequence whose least value repeats: the first index of the least, as ``np.argmin``."""
    from breve.inspection.keepout import ball_distances, nearest_ball

    line = np.c_[np.linspace(-3.0, 3.0, 401), np.full(401, 0.1), np.zeros(401)]
    for radius in (0.0, 0.3):
        d_all = ball_distances(SPHERE, line, radius)
        d, i, _ = nearest_ball(SPHERE, line, radius, coarse=16)
        assert d < 0.0 and (d, i) == (float(d_all.min()), int(np.argmin(d_all)))
    twice = np.r_[line[:200], line[:200]]     # every distance twice: the first of the least wins
    d_all = ball_distances(SPHERE, twice, 0.1)
    assert nearest_ball(SPHERE, twice, 0.1, coarse=7)[:2] == (float(d_all.min()), int(np.argmin(d_all)))


def test_robot_reach_bounds_every_body_from_the_com(reference):
    """Every keep-out body's points lie within the reach of the system CoM (checked on each
    primitive's own points: box corners, capsule ends plus radius, the camera sphere), and the
    farthest is the camera at the standoff: 0.275 + 0.04 m."""
    from breve.inspection.keepout import CAMERA_RADIUS, robot_reach

    spec, robot, target, setup = reference
    reach, body = robot_reach(robot, setup.q0)
    data = robot.create_data()
    com = pin.centerOfMass(robot.model, data, setup.q0)
    far = []
    for prim in setup.keep_out.world_primitives(data):
        V = prim.vertices() @ prim.pose.rotation.T + prim.pose.translation
        far.append(float(np.max(np.linalg.norm(V - com, axis=1))) + prim.radius)
    assert max(far) <= reach + 1e-12 and body == "camera"
    within("reach - (standoff + camera radius) [m]", abs(reach - (spec.guidance.camera.standoff + CAMERA_RADIUS)),
           1e-9, 4e-14)


def test_a_path_too_near_the_target_for_the_robot_is_warned(reference):
    """At clearance 0.5 m the reference path passes 0.49 m from the satellite with a robot that
    reaches 0.315 m: the path keep-out bound (0.171 m) is under the 0.3 m limit, and the warning
    names both numbers and a clearance that clears it; at the default 1.0 m there is none."""
    from breve.sim.preflight import path_keep_out, path_keep_out_warnings

    spec, robot, target, setup = reference
    keep = path_keep_out(setup, robot, target)
    assert path_keep_out_warnings(spec, keep) == [] and keep.bound > spec.keep_out.distance
    near = load_spec(SPECS / "inspection.yaml", ["guidance.orbit.clearance=0.5"])
    low = path_keep_out(prepare(near, robot, target), robot, target)
    within("bound at 0.5 m vs at 1.0 m, less 0.5 m [m]", abs((keep.bound - low.bound) - 0.5), 0.02, 5.6e-3)
    (line,) = path_keep_out_warnings(near, low)
    assert f"{low.bound:.3g} m from the target" in line and "guidance.orbit.clearance (now 0.5 m) to 0.65 m or more" in line
    # the proposed clearance clears it (measured 0.3194 m)
    fixed = load_spec(SPECS / "inspection.yaml", ["guidance.orbit.clearance=0.65"])
    assert path_keep_out(prepare(fixed, robot, target), robot, target).bound >= spec.keep_out.distance
