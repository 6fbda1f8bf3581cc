"""Pinhole camera frustum as a grid of rays.

Camera frame ``C`` (the OpenCV convention): origin at the optical centre, **+z along the optical
axis** (into the scene), **+x to the right** of the image, **+y down** the image. A pose is
``(R_W_cam, p_W)``: the world-from-camera rotation (its columns are the camera axes in world
coordinates) and the optical centre in the world [m]; a direction is ``d_W = R_W_cam d_C``.

Rays go through pixel centres of an ``n_rays_h x n_rays_v`` image on the plane ``z = 1``:

    x_i = tan(h_fov / 2) ((2 i + 1) / n_rays_h - 1),   y_j = tan(v_fov / 2) ((2 j + 1) / n_rays_v - 1)   (1)

``d_C = (x_i, y_j, 1) / |(x_i, y_j, 1)|``, row-major (j outer, i inner), so on a plane facing the
camera at distance ``L`` the rays sample the footprint ``2 L tan(h_fov/2) x 2 L tan(v_fov/2)`` on
a regular grid of pitch ``2 L tan(fov/2) / n``, half a pitch in from its edges. The first surface
hit along each ray counts only if its distance along the ray is within ``[near, far]``; a surface
nearer than ``near`` still occludes what is behind it (it is opaque, only out of focus).

What a pose *sees* (:meth:`PinholeCamera.seen_triangles`, what coverage counts) is the triangles
the grid's rays hit, and every triangle whose centroid is in view: inside the frustum of eq. (1)'s
fields of view, at a distance in ``[near, far]``, unoccluded (:func:`~breve.inspection.raycast.in_sight`).
The grid alone skips triangles smaller than its pitch on the surface (at 2 m the reference grid's
pitch is 36 mm). On the Juno model at 3.5 m, 3 % of whose visible area lies on triangles under
20 mm across, the planned poses of an 8-turn helix left unseen 56 % of the visible area on its
triangles under 5 mm and 5.5 % of that on triangles of 20-40 mm; the inward aim's coverage
stalled at 0.985-0.987 for any number of turns and either tilt (0.9978 with the sightings). The
centroid sightings make what a pose sees independent of the grid's pitch
(``tests/test_inspection.py``). Each costs a ray, and most of the centroids in view that no ray
hit are occluded: from the reference mission's pose a marking casts about 2200 of them, twice
the grid's cost. Coverage skips triangles already seen twice (nothing its sums need), but an
occluded centroid is never seen and is cast at by every marking that has it in view, so the
saving is small: a marking costs about three grid casts (``bench/coverage_cost.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from breve.inspection.raycast import in_sight


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole frustum sampled by a grid of rays.

    Args:
        h_fov_deg: full horizontal field of view (about camera y) [deg], in (0, 180).
        v_fov_deg: full vertical field of view (about camera x) [deg], in (0, 180).
        n_rays_h: rays across the image (along camera x).
        n_rays_v: rays down the image (along camera y).
        near: nearest counted hit distance along a ray [m], >= 0.
        far: farthest counted hit distance along a ray [m], > near.

    The defaults are the reference mission's (see the report of the inspection issue): 60 x 45 deg,
    64 x 48 rays, depth band [0.05, 3.0] m.
    """

    h_fov_deg: float = 60.0
    v_fov_deg: float = 45.0
    n_rays_h: int = 64
    n_rays_v: int = 48
    near: float = 0.05
    far: float = 3.0

    def __post_init__(self):
        for name in ("h_fov_deg", "v_fov_deg"):
            value = getattr(self, name)
            if not 0.0 < value < 180.0:
                raise ValueError(f"PinholeCamera.{name} must be in (0, 180) degrees, got {value}")
        for name in ("n_rays_h", "n_rays_v"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"PinholeCamera.{name} must be a positive integer, got {value}")
        if not (math.isfinite(self.near) and self.near >= 0.0):
            raise ValueError(f"PinholeCamera.near must be finite and >= 0 m, got {self.near}")
        if not self.far > self.near:
            raise ValueError(f"PinholeCamera.far ({self.far} m) must exceed near ({self.near} m)")

    @property
    def n_rays(self) -> int:
        return int(self.n_rays_h) * int(self.n_rays_v)

    @cached_property
    def directions_C(self) -> np.ndarray:
        """(n_rays_v * n_rays_h, 3) unit ray directions in the camera frame, eq. (1), row-major."""
        nh, nv = int(self.n_rays_h), int(self.n_rays_v)
        x = math.tan(math.radians(self.h_fov_deg) / 2) * ((2 * np.arange(nh) + 1) / nh - 1)
        y = math.tan(math.radians(self.v_fov_deg) / 2) * ((2 * np.arange(nv) + 1) / nv - 1)
        X, Y = np.meshgrid(x, y)  # (nv, nh): row j, column i
        d = np.stack([X, Y, np.ones_like(X)], axis=-1).reshape(-1, 3)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        d.setflags(write=False)
        return d

    def footprint(self, distance: float) -> tuple[float, float]:
        """(width, height) [m] of the frustum on a plane facing the camera at ``distance`` [m]."""
        return (2 * distance * math.tan(math.radians(self.h_fov_deg) / 2),
                2 * distance * math.tan(math.radians(self.v_fov_deg) / 2))

    def rays_W(self, R_W_cam: np.ndarray, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(origin (3,), unit directions (n_rays, 3)) in the world for the pose ``(R_W_cam, p_W)``."""
        R = np.asarray(R_W_cam, dtype=float).reshape(3, 3)
        return np.asarray(p_W, dtype=float).reshape(3), self.directions_C @ R.T

    def cast(self, target, R_W_cam: np.ndarray, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cast the frustum at ``target`` (anything with a ``ray_caster``) from a pose.

        Args:
            target: e.g. a :class:`~breve.inspection.MeshTarget` or ``SphereTarget``.
            R_W_cam: (3, 3) world-from-camera rotation; p_W: (3,) optical centre [m].

        Returns:
            tri: (n_rays,) index of the triangle seen by each ray, -1 where the first hit is
                missing or outside ``[near, far]``.
            t: (n_rays,) distance to the first hit along the ray [m] (``inf`` on a miss; kept
                even when outside the band).
        """
        origin, d = self.rays_W(R_W_cam, p_W)
        tri, t = target.ray_caster.first_hit(origin, d)
        tri = np.where((t >= self.near) & (t <= self.far), tri, -1)
        return tri, t

    def seen_triangles(self, target, R_W_cam: np.ndarray, p_W: np.ndarray,
                       skip: np.ndarray | None = None) -> np.ndarray:
        """Indices of the triangles the pose ``(R_W_cam (3, 3), p_W (3,) [m])`` sees (module
        docstring): the grid's per-ray hits of :meth:`cast` (``-1`` where a ray counted nothing),
        then the triangles no ray hit whose centroid is in view. A triangle may appear more than
        once (several rays); :meth:`~breve.inspection.CoverageMap.mark_triangles` counts it once.

        Args:
            target: anything with ``ray_caster``, ``triangle_centroids`` (T, 3) [m] and
                ``sight_tolerance`` [m] (a ``MeshTarget``, ``SatelliteTarget`` or ``SphereTarget``).
            skip: (T,) bool, triangles whose centroid is not to be cast at (a caller that needs
                no more of them: :meth:`~breve.inspection.CoverageMap.mark`); None casts at all.

        Returns:
            (n_rays + K,) int64 triangle indices, ``-1`` for the grid's rays that counted nothing.
        """
        tri, _ = self.cast(target, R_W_cam, p_W)
        R = np.asarray(R_W_cam, dtype=float).reshape(3, 3)
        p = np.asarray(p_W, dtype=float).reshape(3)
        centroids = target.triangle_centroids
        d_W = centroids - p
        d_C = d_W @ R  # rows R^T d: the centroids in the camera frame
        z = d_C[:, 2]
        dist = np.sqrt(np.einsum("ij,ij->i", d_W, d_W))
        in_view = ((z > 0.0) & (np.abs(d_C[:, 0]) <= self._tan_half_h * z) & (np.abs(d_C[:, 1]) <= self._tan_half_v * z)
                   & (dist >= self.near) & (dist <= self.far))
        in_view[tri[tri >= 0]] = False  # a ray already saw these
        if skip is not None:
            in_view &= ~skip
        cand = np.flatnonzero(in_view)
        seen = cand[in_sight(target.ray_caster, p, centroids[cand], cand, dist[cand], target.sight_tolerance)]
        return np.concatenate([tri, seen])

    @cached_property
    def _tan_half_h(self) -> float:
        return math.tan(math.radians(self.h_fov_deg) / 2)

    @cached_property
    def _tan_half_v(self) -> float:
        return math.tan(math.radians(self.v_fov_deg) / 2)


def camera_from_spec(spec) -> PinholeCamera:
    """The mission's camera: the spec's ``inspection.camera`` block (fields of view [deg], ray
    grid, depth band [m])."""
    c = spec.inspection.camera
    return PinholeCamera(c.h_fov_deg, c.v_fov_deg, c.n_rays_h, c.n_rays_v, c.near, c.far)
