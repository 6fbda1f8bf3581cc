"""Surface coverage: which triangles of the target the camera has seen, weighted by area.

A marking casts the camera's ray grid from one pose; every triangle hit by at least one ray
(first hit, inside the depth band), and every triangle whose centroid is in view (in the frustum
and the depth band, unoccluded: :meth:`~breve.inspection.PinholeCamera.seen_triangles`) is *seen
in that marking*, and its counter goes up by one -- once per marking, however many rays hit it.
Then, with ``A_i`` the triangle areas and ``h_i`` the counters,

    coverage = sum_{h_i >= 1} A_i / sum_i A_i,     coverage_twice = sum_{h_i >= 2} A_i / sum_i A_i   (1)

(eq. 7.1 of the original system). Against the visible area (:mod:`breve.inspection.visibility`:
``V_i`` the part of triangle ``i`` a camera in the mission's standoff band can see),

    coverage_visible = sum_{h_i >= 1} V_i / sum_i V_i                                        (2)

the gated figure: a real model's hidden surfaces (the insides of boxes, panels' backs mounted
flush) are in the total area but no camera can see them. A triangle counts whole once it is
seen, so coverage is an area measure only to within the triangle size along the edge of the seen
region. The centroid sightings keep a triangle smaller than the grid's pitch on the surface from
being skipped inside the footprint (on real models most triangles are; see
:mod:`breve.inspection.camera`). Deterministic: no randomness, order-independent sums.
"""

from __future__ import annotations

import numpy as np

from breve.carried import Carries


class CoverageMap(Carries):
    """Per-triangle seen counters of one target over a mission.

    Args:
        target: anything with ``ray_caster``, ``triangle_areas`` and ``total_area`` (a
            ``MeshTarget``, ``SatelliteTarget`` or ``SphereTarget``).
        visibility: the target's :class:`~breve.inspection.visibility.Visibility` for
            :attr:`coverage_visible`; None counts every triangle wholly visible.

    Attributes:
        n_marks: markings so far.
        last_rays_counted: rays of the last marking whose hit counted: the grid's rays in the
            depth band and the centroid sightings.
    """

    CARRIED = ("_counts", "_once", "_twice", "_once_visible", "n_marks", "last_rays_counted")   # the seen-triangle counts and the coverage read from them

    def __init__(self, target, visibility=None):
        self.target = target
        self.visibility = visibility
        self._areas = np.asarray(target.triangle_areas, dtype=float)
        self._total = float(target.total_area)
        self._visible = self._areas if visibility is None else np.asarray(visibility.weights, dtype=float)
        self._visible_total = float(self._visible.sum())
        self._counts = np.zeros(len(self._areas), dtype=np.int64)
        self._seen = np.zeros(len(self._areas), dtype=bool)  # mark_triangles' scratch mask
        self.n_marks = 0
        self.last_rays_counted = 0
        # Area fractions seen once and twice, eq. (1): None until recomputed after a marking that
        # changed the set they sum over.
        self._once: float | None = None
        self._twice: float | None = None
        self._once_visible: float | None = None

    def mark(self, camera, R_W_cam: np.ndarray, p_W: np.ndarray) -> int:
        """Count what ``camera`` sees from the pose ``(R_W_cam (3, 3), p_W (3,) [m])`` (its
        :meth:`~breve.inspection.PinholeCamera.seen_triangles`).

        Returns:
            the number of triangles seen for the first time in this marking.
        """
        # Centroid sightings only where they can change a sum of eq. (1)/(2), or what the scan
        # aim and the viewer read (seen never, once, twice or more): a triangle seen twice needs none.
        return self.mark_triangles(camera.seen_triangles(self.target, R_W_cam, p_W, skip=self._counts >= 2))

    def mark_triangles(self, tri: np.ndarray) -> int:
        """Count one marking from its per-ray triangle indices (``-1`` = nothing counted)."""
        tri = np.asarray(tri)
        hit = tri >= 0
        seen = self._seen
        seen[:] = False
        seen[tri[hit]] = True  # once per marking, however many rays hit the triangle
        counts = self._counts
        new = int(np.count_nonzero(seen & (counts == 0)))
        again = int(np.count_nonzero(seen & (counts == 1)))
        counts += seen  # adding the mask, not counts[seen] += 1: no boolean indexing
        # A sum of eq. (1) is redone only when its set of triangles grew (then from scratch, in
        # index order: the same float as ever). On the reference mission 56 % of the markings
        # see nothing new and 44 % change neither set.
        if new:
            self._once = self._once_visible = None
        if again:
            self._twice = None
        self.n_marks += 1
        self.last_rays_counted = int(np.count_nonzero(hit))
        return new

    @property
    def counts(self) -> np.ndarray:
        """(T,) markings in which each triangle was seen (a read-only view). Past 2 a triangle's
        count goes on only with the grid's rays: :meth:`mark` casts no centroid sightings at a
        triangle already seen twice, as nothing that reads the counts tells 2 from more."""
        view = self._counts.view()
        view.setflags(write=False)
        return view

    # Read every step but changed only by a marking (every inspection.mark_every steps): the sums
    # over the triangles are redone at most once per marking, not per read.
    @property
    def coverage(self) -> float:
        """Area seen at least once / total area, eq. (1), in [0, 1]."""
        if self._once is None:
            self._once = float(self._areas[self._counts >= 1].sum() / self._total)
        return self._once

    @property
    def coverage_visible(self) -> float:
        """Visible area seen at least once / visible area, eq. (2), in [0, 1] (0 when nothing
        is visible)."""
        if self._once_visible is None:
            seen = float(self._visible[self._counts >= 1].sum())
            self._once_visible = seen / self._visible_total if self._visible_total > 0.0 else 0.0
        return self._once_visible

    @property
    def coverage_twice(self) -> float:
        """Area seen in at least two markings / total area, in [0, 1]."""
        if self._twice is None:
            self._twice = float(self._areas[self._counts >= 2].sum() / self._total)
        return self._twice

    @property
    def seen_area(self) -> float:
        """Area seen at least once [m^2]."""
        return float(self._areas[self._counts >= 1].sum())

    @property
    def unique_triangles(self) -> int:
        """Triangles seen at least once."""
        return int(np.count_nonzero(self._counts))

    def reset(self) -> None:
        """Forget every marking."""
        self._counts[:] = 0
        self._once = self._twice = self._once_visible = None
        self.n_marks = 0
        self.last_rays_counted = 0
