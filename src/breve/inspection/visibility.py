"""The visible part of a target: what a camera in the mission's standoff band can see at all.

Real models are not closed shells: they hold the insides of boxes, the backs of panels mounted
flush, triangles buried in other parts, trusses seen only through slits. No camera outside sees
most of that, so coverage measured against the total area cannot reach its gate however the
mission flies (the Kepler model at 3.5 m: under half its area is visible). The visible area is
the denominator coverage is gated against (eq. 2 of :mod:`breve.inspection.coverage`).

Definition. The *band* is the sphere the mission's camera flies on: the helix radius minus the
camera's standoff (:func:`camera_band_radius`; the camera sits ``standoff`` inside the CoM's
helix, toward the target). Each triangle is sampled at points about ``spacing`` apart
(:func:`triangle_samples`); a sample point is *visible* when it is seen -- the segment from a
viewpoint to it is unoccluded (its first hit is the point itself, to within
:data:`~breve.inspection.raycast.HIT_TOLERANCE`) and its length lies in the camera's depth band ``[near, far]`` -- from
at least :data:`MIN_BAND_FRACTION` (1 %) of the viewpoints, a Fibonacci lattice of ``n_views``
points on the band (:func:`fibonacci_sphere`). A triangle's visible area is its area times the
fraction of its samples that are visible. Directions are not limited to a field of view: the bus
and the arm can point the camera anywhere; where it points is guidance's job.

Why 1 % of the band and not one viewpoint: on real models much surface is glimpsed through gaps
from a few points only, and that part grows without end as the lattice gets denser (the Kepler
model, seen from any one of 250 / 500 / 1000 viewpoints: 0.539 / 0.571 / 0.592 of its area);
seen from 1 % of them it is converged (0.475 / 0.482 / 0.477). A surface point seen from so
small a part of the band is also one no path of the mission's could be asked to pass through.

Sampling, and how converged it is. :data:`DEFAULT_VIEWS` = 250 viewpoints (0.57 m apart on the
reference band of radius 2.56 m) and :data:`DEFAULT_SPACING` = 0.1 m. The visible fraction at
250 against 1000 viewpoints (``tests/test_visibility.py``): reference satellite 0.9981 / 0.9981,
TDRS 0.8428 / 0.8428, Kepler 0.4751 / 0.4769, Juno 0.8860 / 0.8882 (all at 3.5 m); at 0.2 m
spacing the same to 0.005. The cost is the samples never seen, each cast at from every
viewpoint in range (samples farther than ``far`` from the band are never cast at): 0.5 s for the
satellite, 2-5 s for the NASA models, once per target and process (:func:`mission_visibility`,
which widens the spacing past :data:`MAX_SAMPLES` samples: a model loaded 30 times too large
costs seconds, not minutes, and is seen from nowhere on the band, which ``breve target`` says).

Coverage counts a triangle whole once the camera sees it (a ray of its grid hits it or its
centroid is in view, :meth:`~breve.inspection.PinholeCamera.seen_triangles`), so it is scored as
the visible area of the triangles seen over the visible area, which stays in [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from breve.inspection.raycast import in_sight

#: Viewpoints on the band sphere (see the module docstring for the convergence it was chosen from).
DEFAULT_VIEWS = 250
#: Sample spacing on the surface [m] (triangles get at least four samples whatever their size),
#: widened on a target so large that it would need more than :data:`MAX_SAMPLES` samples.
DEFAULT_SPACING = 0.1
MAX_SAMPLES = 400_000
#: A surface point is visible when it is seen from this fraction of the band's viewpoints.
MIN_BAND_FRACTION = 0.01
#: Most sub-triangles along an edge in :func:`triangle_samples` (so at most 4096 samples a triangle).
MAX_SPLIT = 64
#: Rays cast in one call at most (about 50 MB of origins and directions).
_RAYS_PER_CALL = 1 << 20


def fibonacci_sphere(n: int, radius: float) -> np.ndarray:
    """(n, 3) points of the Fibonacci lattice on the sphere of ``radius`` [m] about the origin
    (equal-area: each point holds ``4 pi r^2 / n`` of the sphere)."""
    if n < 1:
        raise ValueError(f"fibonacci_sphere: need at least one point, got {n}")
    i = np.arange(n, dtype=float) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = i * math.pi * (3.0 - math.sqrt(5.0))  # the golden angle
    rho = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return radius * np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def triangle_samples(triangles: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample points spread over triangles (T, 3, 3) [m] about ``spacing`` [m] apart.

    Triangle ``i`` is cut into ``k_i^2`` similar sub-triangles, ``k_i = max(2, ceil(longest edge /
    spacing))`` (at most :data:`MAX_SPLIT`), and sampled at their centroids: all inside the
    triangle, none on an edge it shares with a neighbour.

    Returns:
        (points (S, 3) [m], owner (S,) int64 index of the triangle each point lies on).
    """
    tri = np.asarray(triangles, dtype=float)
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    edge = np.max(np.stack([np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1),
                            np.linalg.norm(tri[:, 2] - tri[:, 1], axis=1)]), axis=0)
    k_of = np.clip(np.ceil(edge / spacing), 2, MAX_SPLIT).astype(np.int64)
    points, owner = [], []
    for k in np.unique(k_of):
        idx = np.flatnonzero(k_of == k)
        # barycentric (u, v) of the sub-triangles' centroids: k(k+1)/2 upward, k(k-1)/2 downward
        i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
        up = i + j <= k - 1
        down = i + j <= k - 2
        u = np.concatenate([(i[up] + 1.0 / 3.0), (i[down] + 2.0 / 3.0)]) / k
        v = np.concatenate([(j[up] + 1.0 / 3.0), (j[down] + 2.0 / 3.0)]) / k
        p = a[idx, None, :] + u[None, :, None] * e1[idx, None, :] + v[None, :, None] * e2[idx, None, :]
        points.append(p.reshape(-1, 3))
        owner.append(np.repeat(idx, len(u)))
    return np.concatenate(points), np.concatenate(owner)


def camera_band_radius(target, spec) -> float:
    """Radius of the sphere the mission's camera flies on [m]: the helix radius (the target's
    bounding radius plus ``guidance.orbit.clearance``) minus ``guidance.camera.standoff``."""
    return float(target.bounding_radius + spec.guidance.orbit.clearance - spec.guidance.camera.standoff)


@dataclass(frozen=True)
class Visibility:
    """How much of each triangle of a target a camera on the band can see.

    Attributes:
        fraction_visible: (T,) per triangle, the fraction of its sample points seen from some
            viewpoint, in [0, 1].
        areas: (T,) triangle areas [m^2]; visible_area: ``sum(areas * fraction_visible)`` [m^2].
        band_radius: the viewpoint sphere's radius [m]; n_views: viewpoints cast from;
        spacing: sample spacing on the surface [m]; near, far: the depth band [m];
        min_views: viewpoints a sample point had to be seen from.
    """

    fraction_visible: np.ndarray
    areas: np.ndarray
    band_radius: float
    n_views: int
    spacing: float
    near: float
    far: float
    min_views: int

    @property
    def visible_area(self) -> float:
        return float(np.dot(self.areas, self.fraction_visible))

    @property
    def total_area(self) -> float:
        return float(self.areas.sum())

    @property
    def fraction(self) -> float:
        """Visible area / total area, in [0, 1]."""
        return self.visible_area / self.total_area

    @property
    def weights(self) -> np.ndarray:
        """(T,) each triangle's visible area [m^2] (``areas * fraction_visible``)."""
        return self.areas * self.fraction_visible

    def record(self) -> dict:
        """What a run's manifest says of it."""
        return {"visible_area_m2": self.visible_area, "total_area_m2": self.total_area,
                "visible_fraction": self.fraction,
                "triangles_never_visible": int(np.count_nonzero(self.fraction_visible == 0.0)),
                "band_radius_m": self.band_radius, "n_views": self.n_views, "min_views": self.min_views,
                "spacing_m": self.spacing, "near_m": self.near, "far_m": self.far}


def visible_triangles(target, band_radius: float, near: float, far: float, spacing: float = DEFAULT_SPACING,
                      n_views: int = DEFAULT_VIEWS, min_band_fraction: float = MIN_BAND_FRACTION) -> Visibility:
    """The :class:`Visibility` of ``target`` from ``n_views`` viewpoints on the sphere of
    ``band_radius`` [m], with the depth band ``[near, far]`` [m], sampled ``spacing`` [m] apart; a
    sample point counts once it is seen from ``min_band_fraction`` of the viewpoints (at least
    one) (module docstring).

    Args:
        target: anything with ``mesh`` (``trimesh.Trimesh``), ``ray_caster``, ``triangle_areas``
            and ``sight_tolerance`` (a ``MeshTarget``, ``SatelliteTarget`` or ``SphereTarget``).
    """
    if not (band_radius > 0.0 and math.isfinite(band_radius)):
        raise ValueError(f"visible_triangles: the band radius must be finite and > 0, got {band_radius!r}")
    if not 0.0 <= near < far:
        raise ValueError(f"visible_triangles: need 0 <= near < far, got near {near!r}, far {far!r}")
    if not spacing > 0.0:
        raise ValueError(f"visible_triangles: the sample spacing must be > 0, got {spacing!r}")
    tri = np.asarray(target.mesh.triangles, dtype=float)
    n_tri = len(tri)
    samples, owner = triangle_samples(tri, spacing)
    tol = target.sight_tolerance
    need = max(1, math.ceil(min_band_fraction * n_views - 1e-9))
    sightings = np.zeros(len(samples), dtype=np.int64)
    caster = target.ray_caster
    # A sample farther than ``far`` from the band sphere is seen from nowhere on it (on a target
    # far larger than the camera's range, most of them): never cast at.
    radius = np.sqrt(np.einsum("ij,ij->i", samples, samples))
    pending = np.flatnonzero(np.abs(band_radius - radius) <= far)
    for view in fibonacci_sphere(int(n_views), float(band_radius)):
        if len(pending) == 0:
            break
        # The lattice winds pole to pole, so consecutive viewpoints see different sides: most
        # samples reach their count early, and later viewpoints cast only at the rest.
        d = samples[pending] - view
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        keep = (dist >= near) & (dist <= far)
        if keep.any():
            idx = pending[keep]
            sightings[idx[in_sight(caster, view, samples[idx], owner[idx], dist[keep], tol)]] += 1
            pending = pending[sightings[pending] < need]
    seen = sightings >= need
    per_tri = np.bincount(owner, minlength=n_tri).astype(float)
    frac = np.bincount(owner[seen], minlength=n_tri) / per_tri
    return Visibility(fraction_visible=frac, areas=np.asarray(target.triangle_areas, dtype=float),
                      band_radius=float(band_radius), n_views=int(n_views), spacing=float(spacing),
                      near=float(near), far=float(far), min_views=need)


#: The visibilities of the last few (target, band, camera) this process computed: a campaign's
#: cases mostly share one target, whose visibility takes 0.1-4 s (the reference satellite / the
#: TDRS model).
_CACHE: dict[tuple, Visibility] = {}
_CACHE_KEPT = 4


def mission_visibility(target, spec) -> Visibility:
    """The :class:`Visibility` of ``target`` from the band of the mission ``spec`` (its helix
    radius minus the camera's standoff, :func:`camera_band_radius`; the depth band of
    ``inspection.camera``), with the default sampling. Kept per process for targets with a
    ``fingerprint`` (read-only arrays)."""
    c = spec.inspection.camera
    band = camera_band_radius(target, spec)
    fingerprint = getattr(target, "fingerprint", None)
    key = None if fingerprint is None else (fingerprint(), band, c.near, c.far)
    if key in _CACHE:
        return _CACHE[key]
    spacing = max(DEFAULT_SPACING, math.sqrt(float(target.total_area) / MAX_SAMPLES))
    vis = visible_triangles(target, band, c.near, c.far, spacing)
    vis.fraction_visible.flags.writeable = False
    vis.areas.flags.writeable = False
    if key is not None:
        if len(_CACHE) >= _CACHE_KEPT:
            del _CACHE[next(iter(_CACHE))]  # the oldest
        _CACHE[key] = vis
    return vis
