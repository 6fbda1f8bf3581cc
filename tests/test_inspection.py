"""Inspection: targets, the pinhole frustum, coverage -- against known answers.

The flat-square scenes use a square gridded into c x c cells (two triangles each) facing a camera
that looks straight down at it from distance d. The frustum then samples a W x H footprint,
``W = 2 d tan(h_fov/2)``, on a ray grid of pitch ``s = W / n_rays_h`` starting half a pitch in from
its edges. With ``s <= c/2`` every triangle whose cell lies inside the sampled rectangle is hit
(its right-angle corner holds a c/2 x c/2 square, which always contains a grid point), and only
cells touching that rectangle can be hit, so the seen area is bracketed by the cell-rounded
rectangles (test_footprint_unaligned). When the footprint edges fall on cell edges the seen area is
exactly W x H.
"""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from breve.errors import SpecError
from breve.inspection import (
    CoverageMap,
    EmbreeFallbackWarning,
    EmbreeRayCaster,
    MeshTarget,
    NumpyRayCaster,
    PinholeCamera,
    SatelliteTarget,
    SphereTarget,
    load_target,
    make_ray_caster,
    make_reference_satellite,
)
from breve.inspection import raycast
from breve.inspection import satellite as sat
from conftest import SPECS
from tolerance import within

# Camera looking down -z_W from above: x_C = x_W, y_C = -y_W, z_C = -z_W (right-handed).
R_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def grid_square(side: float, n: int, z: float = 0.0, x0: float | None = None, y0: float | None = None):
    """(V, F) of a side x side square in the plane z, n x n cells, corner at (x0, y0)."""
    x0 = -side / 2 if x0 is None else x0
    y0 = -side / 2 if y0 is None else y0
    xs, ys = x0 + side * np.arange(n + 1) / n, y0 + side * np.arange(n + 1) / n
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    V = np.stack([X, Y, np.full_like(X, z)], -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def mesh_target(*parts, name="scene") -> MeshTarget:
    verts, faces, off = [], [], 0
    for V, F in parts:
        verts.append(V)
        faces.append(F + off)
        off += len(V)
    return MeshTarget(trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False), name=name)


def camera_for_footprint(d: float, W: float, H: float, n_h: int, n_v: int, **kw) -> PinholeCamera:
    return PinholeCamera(2 * math.degrees(math.atan(W / 2 / d)), 2 * math.degrees(math.atan(H / 2 / d)),
                         n_h, n_v, **kw)


def seen_area(cover: CoverageMap, tris: slice | np.ndarray) -> float:
    areas = cover.target.triangle_areas[tris]
    return float(areas[cover.counts[tris] > 0].sum())


def look_at(eye: np.ndarray, at: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    z = at - eye
    z = z / np.linalg.norm(z)
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross((1.0, 0.0, 0.0), z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@pytest.fixture(scope="module")
def satellite() -> SatelliteTarget:
    return SatelliteTarget()


@pytest.fixture(scope="module")
def square() -> MeshTarget:
    """2 m square of 0.02 m cells in the plane z = 0."""
    return mesh_target(grid_square(2.0, 100), name="square")


def satellite_poses(target, n: int, standoff: float = 0.7, seed: int = 3):
    """Poses looking at the satellite's surface from ``standoff`` along random directions."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        u = rng.standard_normal(3)
        u /= np.linalg.norm(u)
        _, t = target.ray_caster.first_hit(3.0 * u, -u)
        aim = 3.0 * u - t[0] * u
        eye = aim + standoff * u
        out.append((look_at(eye, aim), eye))
    return out


# ---------------------------------------------------------------------------------------------
# Camera


def test_camera_ray_grid_conventions():
    cam = PinholeCamera(60.0, 45.0, 8, 6)
    d = cam.directions_C
    assert d.shape == (48, 3)
    within("unit directions", np.abs(np.linalg.norm(d, axis=1) - 1).max(), 1e-15, 1.1e-16)
    # Row-major from the top-left: first ray left (-x) and up (-y), last right and down.
    assert d[0, 0] < 0 and d[0, 1] < 0 and d[-1, 0] > 0 and d[-1, 1] > 0
    assert np.all(d[:, 2] > 0)
    grid = d.reshape(6, 8, 3)
    assert np.all(np.diff(grid[:, :, 0] / grid[:, :, 2], axis=1) > 0)  # x grows along a row
    assert np.all(np.diff(grid[:, :, 1] / grid[:, :, 2], axis=0) > 0)  # y grows down the image
    # Outermost pixel centres are half a pitch inside the field of view, eq. (1).
    x_edge = grid[0, -1, 0] / grid[0, -1, 2]
    within("edge pixel centre", abs(x_edge - math.tan(math.radians(30)) * (1 - 1 / 8)), 1e-15, 0.0)
    w, h = cam.footprint(2.0)
    within("footprint", abs(w - 4 * math.tan(math.radians(30))) + abs(h - 4 * math.tan(math.radians(22.5))),
           1e-15, 0.0)


@pytest.mark.parametrize("kw", [dict(h_fov_deg=0.0), dict(v_fov_deg=180.0), dict(n_rays_h=0),
                                dict(n_rays_v=2.5), dict(near=-0.1), dict(near=1.0, far=1.0)])
def test_camera_rejects_bad_parameters(kw):
    with pytest.raises(ValueError, match="PinholeCamera"):
        PinholeCamera(**kw)


# ---------------------------------------------------------------------------------------------
# Coverage on a flat square: known answers


def test_footprint_aligned_is_exact(square):
    """Footprint 0.8 x 0.6 m at 1 m, edges on cell edges, pitch c/2: exactly W H is seen."""
    cam = camera_for_footprint(1.0, 0.8, 0.6, 80, 60)
    cover = CoverageMap(square)
    new = cover.mark(cam, R_DOWN, np.array([0.0, 0.0, 1.0]))
    assert new == cover.unique_triangles == 2 * 40 * 30
    within("aligned footprint area", abs(cover.seen_area - 0.48) / 0.48, 1e-15, 0.0)
    within("aligned footprint fraction", abs(cover.coverage - 0.48 / 4.0), 1e-16, 1.4e-17)
    assert cover.last_rays_counted == cam.n_rays


@pytest.mark.parametrize("d", [0.87, 0.955])
def test_footprint_unaligned_within_resolution(square, d):
    """Edges off the cell grid: the seen area is the footprint to the derived resolution."""
    c = 0.02
    cam = PinholeCamera(43.6, 33.4, 80, 60)
    W, H = cam.footprint(d)
    s_x, s_y = W / cam.n_rays_h, H / cam.n_rays_v
    assert max(s_x, s_y) <= c / 2                      # precondition of the bracket
    cover = CoverageMap(square)
    cover.mark(cam, R_DOWN, np.array([0.0, 0.0, d]))
    Wp, Hp = W - s_x, H - s_y                          # rectangle spanned by the ray grid
    lower, upper = (Wp - 2 * c) * (Hp - 2 * c), (Wp + 2 * c) * (Hp + 2 * c)
    assert lower <= cover.seen_area <= upper
    # The derived resolution error of the analytic footprint W H, and the error actually seen.
    resolution = max(W * H - lower, upper - W * H)
    err = abs(cover.seen_area - W * H)
    assert err <= resolution
    within(f"unaligned footprint d={d}", err / (W * H), 0.15, 1.5e-2)


def test_occluder_over_half_the_view_halves_what_is_seen():
    """A plate halfway to the square over x > 0 hides exactly half of the aligned footprint."""
    sq = grid_square(2.0, 100)
    plate = grid_square(1.0, 1, z=0.5, x0=0.0, y0=-0.5)
    open_scene = mesh_target(sq)
    blocked = mesh_target(sq, plate)
    cam = camera_for_footprint(1.0, 0.8, 0.6, 80, 60)
    p = np.array([0.0, 0.0, 1.0])
    a, b = CoverageMap(open_scene), CoverageMap(blocked)
    a.mark(cam, R_DOWN, p)
    b.mark(cam, R_DOWN, p)
    n_sq = len(sq[1])
    full, half = seen_area(a, slice(0, n_sq)), seen_area(b, slice(0, n_sq))
    within("occluded half", abs(half / full - 0.5), 1e-15, 1.1e-16)
    tri, _ = cam.cast(blocked, R_DOWN, p)
    grid = tri.reshape(cam.n_rays_v, cam.n_rays_h)
    assert np.all(grid[:, 40:] >= n_sq) and np.all((grid[:, :40] >= 0) & (grid[:, :40] < n_sq))
    seen_x = blocked.triangle_centroids[:n_sq][b.counts[:n_sq] > 0, 0]
    assert seen_x.max() < 0.0                          # only the unoccluded side


def test_a_pose_sees_triangles_smaller_than_the_ray_pitch():
    """A 1 m square of 5 mm cells under a grid of 50 mm pitch: the grid's rays alone hit one
    triangle each (0.5 % of the footprint); with the centroid sightings the pose sees the whole
    footprint, exactly, for any grid, and a plate over x > 0 hides exactly its half."""
    fine = grid_square(1.0, 200)
    n_sq = len(fine[1])
    open_scene = mesh_target(fine)
    blocked = mesh_target(fine, grid_square(1.0, 1, z=0.5, x0=0.0, y0=-0.5))
    p = np.array([0.0, 0.0, 1.0])
    seen_sets = []
    for n_h, n_v in ((4, 3), (16, 12), (64, 48)):
        cam = camera_for_footprint(1.0, 0.8, 0.6, n_h, n_v)
        grid = CoverageMap(open_scene)
        grid.mark_triangles(cam.cast(open_scene, R_DOWN, p)[0])
        assert grid.unique_triangles <= cam.n_rays
        cover = CoverageMap(open_scene)
        cover.mark(cam, R_DOWN, p)
        # the footprint's edges lie on cell edges: every centroid is strictly in or out
        within(f"footprint seen at {n_h} x {n_v} rays", abs(cover.seen_area - 0.48) / 0.48, 1e-13, 0.0)
        seen_sets.append(cover.counts > 0)
        half = CoverageMap(blocked)
        half.mark(cam, R_DOWN, p)
        within(f"occluded half at {n_h} x {n_v} rays", abs(seen_area(half, slice(0, n_sq)) / 0.24 - 1), 1e-13, 0.0)
        assert blocked.triangle_centroids[:n_sq][half.counts[:n_sq] > 0, 0].max() < 0.0
    assert all(np.array_equal(seen_sets[0], s) for s in seen_sets[1:])
    cam = camera_for_footprint(1.0, 0.8, 0.6, 16, 12)
    grid = CoverageMap(open_scene)
    grid.mark_triangles(cam.cast(open_scene, R_DOWN, p)[0])
    within("the grid's rays alone: footprint fraction seen", grid.seen_area / 0.48, 6e-3, 5.0e-3)
    # out of the depth band nothing is seen, centroids included
    far_cam = camera_for_footprint(1.0, 0.8, 0.6, 16, 12, far=0.9)
    none = CoverageMap(open_scene)
    none.mark(far_cam, R_DOWN, p)
    assert none.unique_triangles == 0


def test_skipping_the_sightings_of_triangles_seen_twice_changes_no_sum(satellite):
    """``CoverageMap.mark`` casts no centroid sightings at triangles already seen twice: over 40
    markings the sets seen once and twice, both coverages and the visible one are those of marking
    every sighting, and the sightings still made fall as the surface fills in."""
    cam = PinholeCamera()
    poses = satellite_poses(satellite, 20, standoff=0.7, seed=5)
    poses = poses + poses[::-1]  # the second half sees again what the first saw
    fast, full = CoverageMap(satellite), CoverageMap(satellite)
    cast = []
    for R, p in poses:
        fast.mark(cam, R, p)
        seen = cam.seen_triangles(satellite, R, p)
        full.mark_triangles(seen)
        cast.append(len(cam.seen_triangles(satellite, R, p, skip=fast.counts >= 2)) - cam.n_rays)  # sightings still made
        assert np.array_equal(fast.counts >= 1, full.counts >= 1) and np.array_equal(fast.counts >= 2, full.counts >= 2)
        assert (fast.coverage, fast.coverage_twice) == (full.coverage, full.coverage_twice)
    assert np.all(fast.counts <= full.counts) and np.any(fast.counts < full.counts)
    assert sum(cast[20:]) < sum(cast[:20])


def test_near_far_band(square):
    cam_kw = dict(h_fov_deg=43.6, v_fov_deg=33.4, n_rays_h=80, n_rays_v=60)
    p = np.array([0.0, 0.0, 1.0])
    t_true = 1.0 / PinholeCamera(**cam_kw).directions_C[:, 2]     # ray distance to the plane
    for near, far, expect_all in [(1.5, 3.0, False), (0.1, 0.9, False), (0.9, 1.3, True)]:
        cover = CoverageMap(square)
        cover.mark(PinholeCamera(**cam_kw, near=near, far=far), R_DOWN, p)
        assert (cover.unique_triangles > 0) == expect_all
        assert cover.last_rays_counted == (cam_kw["n_rays_h"] * cam_kw["n_rays_v"] if expect_all else 0)
    # A band through the footprint counts exactly the rays whose analytic distance is inside it.
    cam = PinholeCamera(**cam_kw, near=1.02, far=1.06)
    tri, t = cam.cast(square, R_DOWN, p)
    inside = (t_true >= 1.02) & (t_true <= 1.06)
    clear = np.minimum(np.abs(t_true - 1.02), np.abs(t_true - 1.06)) > 1e-9
    assert 0 < inside.sum() < cam.n_rays
    assert np.array_equal((tri >= 0)[clear], inside[clear])
    within("ray distance vs analytic", np.abs(t - t_true).max(), 3e-15, 2.2e-16)


def test_surface_nearer_than_near_still_occludes():
    sq = grid_square(2.0, 100)
    plate = grid_square(1.0, 1, z=0.5, x0=0.0, y0=-0.5)
    blocked = mesh_target(sq, plate)
    cam = camera_for_footprint(1.0, 0.8, 0.6, 80, 60, near=0.8, far=2.0)
    cover = CoverageMap(blocked)
    cover.mark(cam, R_DOWN, np.array([0.0, 0.0, 1.0]))
    n_sq = len(sq[1])
    assert np.all(cover.counts[n_sq:] == 0)            # plate at 0.5 m: out of the band...
    within("occluded below near", abs(seen_area(cover, slice(0, n_sq)) - 0.24), 1e-15, 2.8e-17)  # ...but opaque


def test_desired_vs_achieved_pose():
    """A 0.2 m offset pushes 0.2 x 0.6 m of the 0.8 x 0.6 m footprint off a 1 m square."""
    target = mesh_target(grid_square(1.0, 50), name="unit square")
    cam = camera_for_footprint(1.0, 0.8, 0.6, 80, 60)
    p_des = np.array([0.0, 0.0, 1.0])
    results = {}
    for offset in (0.0, 0.2):
        des, ach = CoverageMap(target), CoverageMap(target)
        des.mark(cam, R_DOWN, p_des)
        ach.mark(cam, R_DOWN, p_des + [offset, 0.0, 0.0])
        results[offset] = (des, ach)
    des, ach = results[0.0]
    assert np.array_equal(des.counts, ach.counts) and des.coverage == ach.coverage
    des, ach = results[0.2]
    within("desired coverage", abs(des.coverage - 0.48), 1e-15, 1.1e-16)
    within("achieved coverage", abs(ach.coverage - 0.42), 1e-15, 1.1e-16)
    assert not np.array_equal(des.counts, ach.counts)


def test_counts_once_per_marking_and_twice(square):
    cam = camera_for_footprint(1.0, 0.8, 0.6, 80, 60)
    cover = CoverageMap(square)
    p = np.array([0.0, 0.0, 1.0])
    assert cover.mark(cam, R_DOWN, p) == 2400
    assert cover.coverage_twice == 0.0 and cover.counts.max() == 1   # 4+ rays per triangle, one count
    assert cover.mark(cam, R_DOWN, p) == 0
    assert cover.coverage_twice == cover.coverage > 0
    cover.mark(cam, R_DOWN, p + [0.4, 0.0, 0.0])
    assert cover.coverage_twice < cover.coverage
    with pytest.raises(ValueError):
        cover.counts[0] = 5                             # the view is read-only
    cover.reset()
    assert cover.coverage == 0.0 and cover.n_marks == 0


def test_coverage_monotone_and_deterministic(satellite):
    cam = PinholeCamera()
    poses = satellite_poses(satellite, 30)
    runs = []
    for _ in range(2):
        cover = CoverageMap(satellite)
        cov, cov2, uniq, new = [0.0], [0.0], [0], 0
        for R, p in poses:
            new += cover.mark(cam, R, p)
            cov.append(cover.coverage)
            cov2.append(cover.coverage_twice)
            uniq.append(cover.unique_triangles)
        runs.append((np.array(cov), cover.counts.copy()))
        assert np.all(np.diff(cov) >= 0) and np.all(np.diff(cov2) >= 0) and np.all(np.diff(uniq) >= 0)
        assert np.all(np.array(cov2) <= np.array(cov))
        assert new == uniq[-1]
        assert np.count_nonzero(np.diff(cov) > 0) >= 10     # it does keep growing
        assert 0.3 < cov[-1] < 1.0
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])


def test_sphere_target_supports_coverage():
    target = SphereTarget(1.0)
    assert target.n_triangles == 5120 and target.bounding_radius == 1.0
    within("icosphere area", abs(target.total_area / (4 * math.pi) - 1), 1.2e-2, 1.2e-3)
    # Seen from 3 m, the visible part of a convex mesh is its front-facing triangles; their area
    # tends to the cap 2 pi r^2 (1 - r/D) = a third of the sphere. The grid's rays alone miss
    # foreshortened triangles at the limb, fewer the finer the grid; with the centroid sightings
    # a pose sees exactly the front-facing triangles, whatever its grid, and nothing behind the limb.
    eye = np.array([0.0, 0.0, 3.0])
    front = np.einsum("ij,ij->i", target.mesh.face_normals, eye - target.triangle_centroids) > 0
    front_area = target.triangle_areas[front].sum() / target.total_area
    within("front-facing area vs the visible cap", abs(front_area - 1 / 3), 2.5e-2, 2.4e-3)
    missed = []
    for n in (8, 128, 512):
        cam = PinholeCamera(60.0, 45.0, n, 3 * n // 4, near=0.0, far=10.0)
        grid = CoverageMap(target)
        grid.mark_triangles(cam.cast(target, R_DOWN, eye)[0])
        assert not np.any((grid.counts > 0) & ~front)
        missed.append(front_area - grid.coverage)
        cover = CoverageMap(target)
        cover.mark(cam, R_DOWN, eye)
        assert np.array_equal(cover.counts > 0, front), n
    assert missed[0] > missed[1] > missed[2] > 0
    within("limb area the 512 x 384 grid alone misses", missed[-1], 6e-2, 6.1e-3)
    # Guidance still gets the exact analytic aim points.
    p = np.array([[0.0, 0.0, 2.0], [3.0, 4.0, 0.0]])
    assert np.allclose(target.aim_points(p), [[0, 0, 1], [0.6, 0.8, 0]], atol=1e-15)


# ---------------------------------------------------------------------------------------------
# Ray casting backends


def test_numpy_caster_agrees_with_embree(satellite):
    emb = satellite.ray_caster
    assert isinstance(emb, EmbreeRayCaster)
    ref = NumpyRayCaster(satellite.mesh)
    cam = PinholeCamera(60.0, 45.0, 40, 30)
    n, same, dt_max = 0, 0, 0.0
    for R, p in satellite_poses(satellite, 6, standoff=0.9, seed=11):
        o, d = cam.rays_W(R, p)
        te, de = emb.first_hit(o, d)
        tn, dn = ref.first_hit(o, d)
        n += len(te)
        same += int(np.count_nonzero(te == tn))
        both = (te >= 0) & (te == tn)
        dt_max = max(dt_max, float(np.abs(de[both] - dn[both]).max()))
    within("hit triangles differing (shared origin)", 1 - same / n, 0.01, 0.0)
    within("hit distance, embree vs numpy", dt_max, 1e-14, 8.9e-16)
    # Rays with their own origins (the aim-point path).
    rng = np.random.default_rng(5)
    u = rng.standard_normal((400, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    # A frustum pointing away from everything: both report misses (and NumPy culls every triangle).
    eye = np.array([0.0, 0.0, 5.0])
    o, d = cam.rays_W(look_at(eye, eye + [0.0, 0.0, 1.0]), eye)
    assert np.all(emb.first_hit(o, d)[0] == -1) and np.all(ref.first_hit(o, d)[0] == -1)
    dirs = -u + 0.3 * rng.standard_normal((400, 3))
    te, _ = emb.first_hit(2.8 * u, dirs)
    tn, _ = ref.first_hit(2.8 * u, dirs)
    within("hit triangles differing (own origins)", np.mean(te != tn), 0.01, 0.0)
    assert 0.3 < np.mean(te >= 0) < 1.0                 # both hits and misses are compared


def _trimesh_first_hit(caster: EmbreeRayCaster, origins, directions):
    """first_hit as it was before it called the embreex scene itself: the broadcast normalisation,
    trimesh's ``intersects_first`` on broadcast origins, the float64 plane distance."""
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    d = d / np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]
    o = np.asarray(origins, dtype=float)
    tri = np.asarray(caster._intersector.intersects_first(np.broadcast_to(o, d.shape), d), dtype=np.int64)
    hit = tri >= 0
    with np.errstate(divide="ignore", invalid="ignore"):   # the float64 plane distance as NumPy had it
        n = np.take(caster._tables.normal, np.where(hit, tri, 0), axis=0)
        n_o = n @ o if o.ndim == 1 else np.einsum("ij,ij->i", n, o)
        t = (np.take(caster._tables.offset, np.where(hit, tri, 0)) - n_o) / np.einsum("ij,ij->i", n, d)
    ok = hit & (t > raycast.T_MIN)
    return np.where(ok, tri, -1), np.where(ok, t, np.inf)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_embree_scene_call_is_bit_identical_to_trimesh(satellite):
    """The direct embreex call gives trimesh's triangles, and first_hit the former distances, bit
    for bit: from camera poses (shared origin; the edges between triangles are crossed by many of
    the 46 080 rays), from own origins with unnormalised directions, and through the coverage map."""
    emb = satellite.ray_caster
    assert emb._scene is not None                  # the direct path is the one under test
    cam = PinholeCamera()                          # the reference mission's 64 x 48 rays
    poses = satellite_poses(satellite, 10, standoff=0.5, seed=21) + satellite_poses(satellite, 5, standoff=2.0, seed=4)
    # Pose 2 three times: its second marking sees nothing new (only the twice-seen set grows),
    # its third changes neither set (both sums are kept from before).
    poses = poses[:3] + [poses[2]] * 2 + poses[3:]
    cover, counts = CoverageMap(satellite), np.zeros(satellite.n_triangles, dtype=np.int64)
    n_hit = 0
    for R, p in poses:
        o, d = cam.rays_W(R, p)
        tri, t = emb.first_hit(o, d)
        tri_ref, t_ref = _trimesh_first_hit(emb, o, d)
        assert _same_bits(tri, tri_ref) and _same_bits(t, t_ref)
        d_unit = raycast._unit(d)
        assert _same_bits(d_unit, d / np.sqrt(np.einsum("ij,ij->i", d, d))[:, None])
        assert np.array_equal(emb._embree_first(o, d_unit),
                              emb._intersector.intersects_first(np.broadcast_to(o, d.shape), d_unit))
        n_hit += int(np.count_nonzero(tri >= 0))
        # The counters as the boolean-indexed update left them.
        band = np.where((t_ref >= cam.near) & (t_ref <= cam.far), tri_ref, -1)
        seen = np.zeros(satellite.n_triangles, dtype=bool)
        seen[band[band >= 0]] = True
        # the grid's rays alone (the centroid sightings are tested on their own)
        assert cover.mark_triangles(cam.cast(satellite, R, p)[0]) == int(np.count_nonzero(seen & (counts == 0)))
        counts[seen] += 1
        assert np.array_equal(cover.counts, counts)
        assert cover.last_rays_counted == int(np.count_nonzero(band >= 0))
        # eq. (1) summed afresh, as after every marking before: a sum kept from an earlier
        # marking (its set unchanged) is the same float.
        area, total = satellite.triangle_areas, satellite.total_area
        assert cover.coverage == float(area[counts >= 1].sum() / total)
        assert cover.coverage_twice == float(area[counts >= 2].sum() / total)
    assert n_hit > 0.5 * len(poses) * cam.n_rays   # mostly hits: the comparison is not vacuous
    rng = np.random.default_rng(8)
    o = rng.normal(scale=2.0, size=(3000, 3))
    # Roughly at the satellite, lengths over six decades (both normalisations are exercised).
    d = (-o + 0.5 * rng.standard_normal((3000, 3))) * rng.uniform(1e-3, 1e3, size=(3000, 1))
    tri, t = emb.first_hit(o, d)
    tri_ref, t_ref = _trimesh_first_hit(emb, o, d)
    assert _same_bits(tri, tri_ref) and _same_bits(t, t_ref)
    assert 0.1 < np.mean(tri >= 0) < 0.9               # both hits and misses
    with pytest.raises(ValueError, match="don't match"):
        emb.first_hit(o[:10], d[:11])


def test_fallback_warns_without_embree(monkeypatch, satellite):
    monkeypatch.setattr(raycast, "HAVE_EMBREE", False)
    with pytest.warns(EmbreeFallbackWarning, match="embreex"):
        caster = make_ray_caster(satellite.mesh)
    assert isinstance(caster, NumpyRayCaster)
    with pytest.raises(ValueError, match="unknown ray-casting backend"):
        make_ray_caster(satellite.mesh, "optix")


# ---------------------------------------------------------------------------------------------
# Reference satellite


def _vertex_hash(mesh) -> str:
    return hashlib.sha256(mesh.vertices.tobytes() + mesh.faces.tobytes()).hexdigest()


def test_reference_satellite_is_deterministic_and_as_designed():
    a, b = make_reference_satellite(), make_reference_satellite()
    assert _vertex_hash(a) == _vertex_hash(b)
    code = ("from breve.inspection import make_reference_satellite as m; import hashlib; x = m(); "
            "print(hashlib.sha256(x.vertices.tobytes() + x.faces.tobytes()).hexdigest())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == _vertex_hash(a)          # not an artefact of this process's state
    assert len(a.faces) == sat.N_TRIANGLES == 3308
    assert 2000 <= len(a.faces) <= 5000
    target = SatelliteTarget()
    expected_r = math.sqrt(1.8 ** 2 + 0.35 ** 2 + 0.02 ** 2)
    within("satellite bounding radius", abs(target.bounding_radius - expected_r), 1e-15, 0.0)
    assert target.watertight
    # Bus, booms, panels, mast and dish: the extents the docstring promises.
    lo, hi = a.vertices.min(axis=0), a.vertices.max(axis=0)
    within("satellite extents", np.abs(np.r_[lo, hi] - [-0.4, -1.8, -0.5, 0.4, 1.8, 0.70]).max(), 1e-15, 0.0)
    assert a.is_winding_consistent and a.volume > 0.8 * 0.8 * 1.0      # outward normals
    assert isinstance(load_target(SimpleNamespace(mesh="satellite", radius=1.0)), SatelliteTarget)


# ---------------------------------------------------------------------------------------------
# Aim points


def _helix(radius: float, n: int = 4001, turns: float = 3.0) -> np.ndarray:
    u = np.linspace(0.0, 1.0, n)
    polar = 0.05 + (math.pi - 0.1) * u
    az = 2 * math.pi * turns * u
    return radius * np.stack([np.sin(polar) * np.cos(az), np.sin(polar) * np.sin(az), np.cos(polar)], 1)


def test_aim_points_lie_on_the_inward_axis_and_on_the_surface(satellite):
    pts = _helix(satellite.bounding_radius + 1.0)
    aims = satellite.aim_points(pts)
    assert aims.shape == pts.shape
    assert satellite.n_aim_misses == 0
    _, dist = satellite.closest_points(aims[::20])
    within("aim point distance to the surface", dist.max(), 1.5e-14, 1.4e-15)
    radial = np.linalg.norm(np.cross(aims, pts), axis=1) / np.linalg.norm(pts, axis=1)
    within("aims lie on the ray toward the origin", radial.max(), 3e-15, 2.8e-16)
    assert np.all(np.linalg.norm(aims, axis=1) < np.linalg.norm(pts, axis=1))


def test_aim_points_on_a_miss_stay_on_the_axis_at_the_nearest_surface_distance():
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.2).apply_translation([1.0, 0.0, 0.0])
    target = MeshTarget(ball, name="offset ball")
    p = np.array([[0.0, 0.0, 2.0], [0.0, 0.5, 2.0]])      # rays toward the origin miss the ball
    aims = target.aim_points(p)
    assert target.n_aim_misses == 2
    _, nearest = target.closest_points(p)
    inward = -p / np.linalg.norm(p, axis=1, keepdims=True)
    off_axis = np.linalg.norm(np.cross(aims - p, inward), axis=1)
    within("miss aims on the inward axis", off_axis.max(), 1e-15, 0.0)
    within("miss aim distance - nearest surface distance",
           np.abs(np.linalg.norm(aims - p, axis=1) - nearest).max(), 1e-15, 0.0)
    # The nearest distance against the ideal sphere's (|p - c| - 0.2): the icosphere's facets.
    ideal = np.linalg.norm(p - [1.0, 0.0, 0.0], axis=1) - 0.2
    within("nearest distance vs the ideal sphere's", np.abs(nearest - ideal).max(), 5e-3, 8.7e-4)


# ---------------------------------------------------------------------------------------------
# Mesh files


def test_mesh_files_load_and_report_watertightness(tmp_path):
    box = trimesh.creation.box((1.0, 2.0, 3.0))
    box.export(tmp_path / "box.stl")
    target = load_target(SimpleNamespace(mesh=str(tmp_path / "box.stl"), radius=1.0))
    assert target.n_triangles == 12 and target.watertight
    within("box bounding radius", abs(target.bounding_radius - math.sqrt(0.25 + 1 + 2.25)), 1e-12, 0.0)
    within("box area", abs(target.total_area - 22.0), 1e-12, 0.0)
    V, F = grid_square(1.0, 2)
    trimesh.Trimesh(V, F, process=False).export(tmp_path / "sheet.obj")
    sheet = MeshTarget.from_file(tmp_path / "sheet.obj")
    assert not sheet.watertight and sheet.n_triangles == 8
    # A GLB scene is concatenated with its node transforms applied.
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box((1.0, 1.0, 1.0)), node_name="a")
    scene.add_geometry(trimesh.creation.box((1.0, 1.0, 1.0)), node_name="b",
                       transform=trimesh.transformations.translation_matrix([4.0, 0.0, 0.0]))
    scene.export(tmp_path / "pair.glb")
    pair = MeshTarget.from_file(tmp_path / "pair.glb")
    assert pair.n_triangles == 24 and pair.watertight
    within("glb bounding radius", abs(pair.bounding_radius - math.sqrt(4.5 ** 2 + 0.5)), 1e-12, 0.0)
    centred = MeshTarget.from_file(tmp_path / "pair.glb", recentre=True)
    within("recentred offset", np.abs(centred.offset_W - [-2.0, 0.0, 0.0]).max(), 1e-12, 0.0)
    within("recentred radius", abs(centred.bounding_radius - math.sqrt(2.5 ** 2 + 0.5)), 1e-12, 0.0)
    via_spec = load_target(SimpleNamespace(mesh=str(tmp_path / "pair.glb"), radius=1.0, recentre=True))
    assert via_spec.bounding_radius == centred.bounding_radius


def _write(path, data):
    (path.write_bytes if isinstance(data, bytes) else path.write_text)(data)
    return path


BAD_FILES = {
    "missing.stl": None,
    "empty.stl": b"",
    "garbage.stl": bytes(range(256)) * 3,
    "garbage.obj": b"\x00\xff\xfe" * 200,
    "garbage.glb": b"glTF but not really" * 20,
    "nan.obj": "v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n",
    "flat.obj": "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
    "badindex.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
    "points.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\n",
    "mesh.xyz3": "v 0 0 0\n",
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_mesh_files_raise_spec_error_naming_the_file(tmp_path, name):
    path = tmp_path / name
    if BAD_FILES[name] is not None:
        _write(path, BAD_FILES[name])
    with pytest.raises(SpecError) as info:
        load_target(SimpleNamespace(mesh=str(path), radius=1.0))
    assert info.value.key == "target.mesh"
    assert str(path) in str(info.value)


def test_bad_mesh_arrays_are_rejected():
    V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    cases = {
        "non-finite": (np.where(np.eye(3, dtype=bool), np.nan, V), [[0, 1, 2]]),
        "outside": (V, [[0, 1, 3]]),
        "degenerate": (np.zeros((3, 3)), [[0, 1, 2]]),
    }
    for what, (v, f) in cases.items():
        with pytest.raises(SpecError, match=what) as info:
            MeshTarget(trimesh.Trimesh(v, np.array(f), process=False, validate=False), name=f"arrays-{what}")
        assert f"arrays-{what}" in str(info.value)


def test_directory_is_not_a_mesh(tmp_path):
    with pytest.raises(SpecError, match="directory"):
        load_target(SimpleNamespace(mesh=str(tmp_path), radius=1.0))
    assert isinstance(load_target(SimpleNamespace(mesh="sphere", radius=2.5)), SphereTarget)


# ---------------------------------------------------------------------------------------------
# Hookup with mission guidance (how the loop will use the package)


def test_guidance_on_the_satellite_and_coverage_from_its_camera_poses(satellite):
    from breve.guidance import MissionGuidance
    from breve.spec import load_spec

    spec = load_spec(Path(__file__).resolve().parents[1] / "specs" / "inspection_ideal.yaml")
    guidance = MissionGuidance(satellite, spec.guidance)
    orbit_radius = np.linalg.norm(guidance.helix.points_W, axis=1)
    within("helix radius = bounding radius + clearance",
           np.abs(orbit_radius - satellite.bounding_radius - spec.guidance.orbit.clearance).max(), 1e-14, 1.1e-15)
    cam, cover = PinholeCamera(), CoverageMap(satellite)
    dt, ref = spec.controller.dt, guidance.start()
    history = []
    for k in range(3000):                               # 90 s, perfect tracking of the reference
        ref = guidance.update(k * dt, ref.p_cd_W, dt)
        if k % 10 == 0:                                 # mark every 10 steps, from the camera pose
            cover.mark(cam, ref.R_W_ed, ref.p_ed_W)
            history.append((cover.coverage, cover.last_rays_counted))
    cov, counted = np.array(history).T
    assert np.all(np.diff(cov) >= 0) and np.all(counted > 0)
    assert 0.3 < cov[-1] < 0.95                         # 0.657 when written: the first ~1/3 of the helix


def test_a_flight_that_stops_inspecting_is_told_against_its_plan(tmp_path, capsys):
    """The flown coverage against the plan's (the planned camera poses, no dynamics). With no
    stiffness at all (``controller.mode: com``) the bus stops following the inward direction and
    the camera ends up looking away: coverage stays at 0.847 while the plan sees 0.994 by 400 s;
    the run says so, with the camera axis error over the shortfall (median 100 deg). The reference
    mission cut at 200 s also fails its coverage gate, but it keeps up with its plan: nothing is
    said."""
    import json

    from breve.cli import main

    short = ["simulation.termination=duration", "inspection.mark_every=10"]
    code = main(["run", str(SPECS / "inspection_ideal.yaml"), "--out", str(tmp_path / "com"), "--set", "controller.mode=com",
                 "--set", "simulation.duration=400", *sum((["--set", s] for s in short), [])])
    assert code == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "warning: the mission is not inspecting as planned: its coverage ends at 0.847" in err, err
    record = json.loads((tmp_path / "com" / "summary.json").read_text())["inspection_shortfall"]
    within("shortfall: planned final - 0.9936", abs(record["planned_final"] - 0.9936), 1e-3, 2.3e-5)
    within("shortfall: camera axis error median - 100.5 deg", abs(record["camera_axis_error_deg"]["median"] - 100.5),
           0.5, 1.5e-2)
    # the default gate on the camera axis error fails it (p99 under 5 deg; this one is past 100 deg)
    rows = {r["name"]: r for r in json.loads((tmp_path / "com" / "summary.json").read_text())["scorecard"]["rows"]}
    assert rows["camera_axis_error_p99"]["passed"] is False and rows["camera_axis_error_p99"]["value"] > 90.0
    assert main(["run", str(SPECS / "inspection_ideal.yaml"), "--out", str(tmp_path / "ref"), "--set", "simulation.duration=200",
                 *sum((["--set", s] for s in short), [])]) == 0
    summary = json.loads((tmp_path / "ref" / "summary.json").read_text())
    assert "inspection_shortfall" not in summary
    rows = {r["name"]: r for r in summary["scorecard"]["rows"]}
    assert rows["coverage_final"]["passed"] is False
    assert rows["camera_axis_error_p99"]["passed"] is True   # it looks where it plans (measured 2.4e-3 deg)
