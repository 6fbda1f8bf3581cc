"""The visible area: what a camera on the mission's band can see, against closed forms.

Hidden surfaces are built here with known areas (a box inside a box, a box standing on a plate),
so the visible area has an exact value; the NASA models give the convergence figures the module
docstring quotes.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import SPECS
from tolerance import within

from breve.inspection import CoverageMap
from breve.inspection.targets import MeshTarget, SatelliteTarget
from breve.inspection.visibility import (
    fibonacci_sphere,
    mission_visibility,
    triangle_samples,
    visible_triangles,
)
from breve.spec import load_spec


def _box(extents, centre=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents).apply_translation(centre)


def test_fibonacci_lattice_is_on_the_sphere_and_equal_area():
    p = fibonacci_sphere(2000, 2.5)
    within("lattice radius - 2.5", np.abs(np.linalg.norm(p, axis=1) - 2.5).max(), 1e-14, 8.9e-16)
    # Archimedes: equal areas are equal bands of z, so each of 10 bands holds a tenth of the points
    counts = np.histogram(p[:, 2], bins=np.linspace(-2.5, 2.5, 11))[0]
    assert np.abs(counts - 200).max() <= 1, counts      # measured: every band 200
    # no two points closer than 0.7 of the mean spacing sqrt(4 pi r^2 / n)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(p).query(p, k=2)
    mean_spacing = np.sqrt(4 * np.pi * 2.5 ** 2 / 2000)
    within("1 - nearest neighbour / mean spacing", 1.0 - d[:, 1].min() / mean_spacing, 0.3, 0.13)


def test_triangle_samples_lie_inside_their_triangles_and_follow_the_spacing():
    tri = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                    [[0.0, 0.0, 1.0], [0.01, 0.0, 1.0], [0.0, 0.01, 1.0]]])
    pts, owner = triangle_samples(tri, 0.1)
    # the big one is cut 15 x 15 (ceil(sqrt(2) / 0.1) = 15 along its longest edge), the small one 2 x 2
    assert np.bincount(owner).tolist() == [225, 4]
    big = pts[owner == 0]
    assert np.all(big[:, 0] > 0) and np.all(big[:, 1] > 0) and np.all(big[:, 0] + big[:, 1] < 1)
    # the centroids of similar sub-triangles: their mean is the triangle's centroid
    within("mean of the samples - centroid", np.abs(big.mean(axis=0) - [1 / 3, 1 / 3, 0]).max(), 1e-14, 6.7e-16)


def test_a_box_inside_a_box_is_invisible_and_the_outer_one_wholly_visible():
    outer, inner = _box((1.0, 1.0, 1.0)), _box((0.4, 0.4, 0.4))
    target = MeshTarget(trimesh.util.concatenate([outer, inner]), name="nested boxes")
    vis = visible_triangles(target, band_radius=2.0, near=0.05, far=3.0)
    n_outer = len(outer.faces)
    assert np.all(vis.fraction_visible[:n_outer] == 1.0) and np.all(vis.fraction_visible[n_outer:] == 0.0)
    within("visible area - outer box area (6 m^2)", abs(vis.visible_area - 6.0), 1e-12, 0.0)
    within("visible fraction - 6 / (6 + 0.96)", abs(vis.fraction - 6.0 / 6.96), 1e-12, 1.1e-16)


def test_a_box_standing_on_a_plate_hides_its_base_and_the_plate_under_it():
    """The box's bottom face lies on the plate's top: neither is visible, and nothing else is
    hidden. The plate is cut into a grid so that the part under the box is its own triangles."""
    plate = trimesh.creation.box(extents=(2.0, 2.0, 0.02))
    plate = plate.subdivide_to_size(0.25)
    box = _box((0.5, 0.5, 0.5), (0.0, 0.0, 0.26))
    target = MeshTarget(trimesh.util.concatenate([plate, box]), name="box on a plate")
    vis = visible_triangles(target, band_radius=2.5, near=0.05, far=3.0, spacing=0.05)
    total = target.total_area
    hidden = total - vis.visible_area
    # plate top under the box: 0.25 m^2 (the plate's triangles do not straddle the box's edges:
    # the subdivision's grid lines fall on +-0.25 m), the box's own base: 0.25 m^2
    within("hidden area - 0.5 m^2", abs(hidden - 0.5), 1e-9, 3.6e-15)


def test_nothing_is_visible_beyond_the_cameras_far_limit():
    target = MeshTarget(_box((1.0, 1.0, 1.0)), name="box")
    vis = visible_triangles(target, band_radius=10.0, near=0.05, far=3.0)
    assert vis.visible_area == 0.0 and vis.fraction == 0.0
    with pytest.raises(ValueError, match="near < far"):
        visible_triangles(target, band_radius=2.0, near=3.0, far=3.0)
    with pytest.raises(ValueError, match="band radius"):
        visible_triangles(target, band_radius=float("nan"), near=0.05, far=3.0)


def test_coverage_of_the_visible_area_against_a_hand_count():
    """Two boxes, one hidden inside the other: marking every triangle of the outer box covers the
    whole visible area and 6 / 6.96 of the total."""
    outer, inner = _box((1.0, 1.0, 1.0)), _box((0.4, 0.4, 0.4))
    target = MeshTarget(trimesh.util.concatenate([outer, inner]), name="nested boxes")
    vis = visible_triangles(target, band_radius=2.0, near=0.05, far=3.0)
    cover = CoverageMap(target, vis)
    plain = CoverageMap(target)
    half = np.arange(len(outer.faces) // 2)
    for c in (cover, plain):
        c.mark_triangles(half)
    within("half the outer box: visible coverage - 0.5", abs(cover.coverage_visible - 0.5), 1e-15, 0.0)
    within("without a visibility it is the total's", abs(plain.coverage_visible - plain.coverage), 0.0, 0.0)
    for c in (cover, plain):
        c.mark_triangles(np.arange(len(outer.faces)))
    assert cover.coverage_visible == 1.0
    within("total coverage - 6 / 6.96", abs(cover.coverage - 6.0 / 6.96), 1e-15, 1.1e-16)


def test_mission_visibility_of_the_reference_satellite_is_kept_and_converged():
    spec = load_spec(SPECS / "inspection.yaml")
    target = SatelliteTarget()
    vis = mission_visibility(target, spec)
    assert mission_visibility(target, spec) is vis                  # kept per process
    assert not vis.fraction_visible.flags.writeable
    within("satellite band radius - (1.8385 + 1 - 0.275)", abs(vis.band_radius - 2.5588211472223787), 1e-12, 0.0)
    # the satellite is a closed, convex-ish model: nearly all of it is visible (measured 0.99808;
    # what is not: where the booms enter the bus and the panels)
    within("1 - satellite visible fraction", 1.0 - vis.fraction, 0.005, 1.9e-3)
    finer = visible_triangles(target, vis.band_radius, vis.near, vis.far, spacing=0.05, n_views=1000)
    within("satellite visible fraction, 1000 views 0.05 m vs the default", abs(finer.fraction - vis.fraction),
           2e-3, 6.7e-4)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tdrs.stl", "kepler_v009.stl", "Juno.stl"])
def test_visible_area_of_the_nasa_models_converges_in_views(name):
    """The module docstring's convergence figures: the visible fraction at the default 250
    viewpoints against 1000 (measured: TDRS 0.8428 / 0.8428, Kepler 0.4751 / 0.4769, Juno
    0.8860 / 0.8882)."""
    spec = load_spec(SPECS / "inspection.yaml")
    target = MeshTarget.from_file(SPECS / "targets" / name, recentre=True, size=3.5)
    coarse = mission_visibility(target, spec)
    fine = visible_triangles(target, coarse.band_radius, coarse.near, coarse.far, n_views=1000)
    within(f"{name}: visible fraction 250 vs 1000 views", abs(coarse.fraction - fine.fraction), 0.005, 2.2e-3)
