"""The visible part of a target: what a camera on the mission's path could ever see.

Real models carry surfaces no outside camera can see (a panel's hinge side against the bus, the
inside of a nozzle, internal structure exported with the hull), so coverage of the total area
cannot reach a gate of 0.99 on them whatever the plan. A face is *visible* when, from some
viewpoint on the camera's sphere (radius ``view_radius`` [m] about the target centre, where the
inward-looking camera flies: the orbit radius less the camera's offset from the system CoM), the
ray to the face's centroid hits that face first, within ``far`` [m] (the camera's depth band).

Viewpoints: a Fibonacci sphere of ``n_views`` points (near-uniform, deterministic). Every
viewpoint casts one ray per face (``n_views x T`` rays in one Embree call per viewpoint). A face
seen only off its centroid is missed; faces are small against the standoff on the models we fly
(the NASA models at 3.5 m: median edge 2 cm, the standoff 0.5 m). Convergence in the viewpoint
count is reported with the result (:attr:`VisibleArea.converged_to`: the visible area's change
from half the viewpoints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Default viewpoints on the camera sphere.
N_VIEWS = 400


def fibonacci_sphere(n: int) -> np.ndarray:
    """(n, 3) unit vectors, near-uniform on the sphere (golden-angle spiral, deterministic)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


@dataclass(frozen=True)
class VisibleArea:
    """The visible faces of a target.

    Attributes:
        mask: (T,) True for a visible face.
        area: visible area [m^2]; total_area: the target's [m^2].
        n_views: viewpoints used; view_radius: their sphere's radius [m]; far: depth band [m].
        converged_to: |area(n_views) - area(n_views / 2)| / area(n_views).
    """

    mask: np.ndarray
    area: float
    total_area: float
    n_views: int
    view_radius: float
    far: float
    converged_to: float

    @property
    def fraction(self) -> float:
        """Visible over total area."""
        return self.area / self.total_area if self.total_area > 0 else 0.0

    def as_dict(self) -> dict:
        return {"visible_area_m2": self.area, "total_area_m2": self.total_area, "visible_fraction": self.fraction,
                "visible_faces": int(self.mask.sum()), "n_views": self.n_views, "view_radius_m": self.view_radius,
                "far_m": self.far, "converged_to": self.converged_to}


def _seen_from(target, viewpoints: np.ndarray, far: float) -> np.ndarray:
    centroids = target.triangle_centroids
    faces = np.arange(len(centroids))
    seen = np.zeros(len(centroids), dtype=bool)
    for o in viewpoints:
        tri, t = target.ray_caster.first_hit(o, centroids - o)
        seen |= (tri == faces) & (t <= far)
    return seen


def visible_area(target, view_radius: float, far: float, n_views: int = N_VIEWS) -> VisibleArea:
    """The visible faces of ``target`` from ``n_views`` viewpoints on the sphere of ``view_radius``
    [m] within ``far`` [m] (see the module docstring)."""
    if not (view_radius > 0.0 and n_views >= 2):
        raise ValueError(f"need a positive view radius and >= 2 viewpoints, got {view_radius}, {n_views}")
    areas = target.triangle_areas
    half = _seen_from(target, view_radius * fibonacci_sphere(n_views // 2), far)
    rest = _seen_from(target, view_radius * fibonacci_sphere(n_views), far)
    mask = half | rest
    area, area_half = float(areas[mask].sum()), float(areas[half].sum())
    return VisibleArea(mask, area, float(areas.sum()), n_views, float(view_radius), float(far),
                       abs(area - area_half) / area if area > 0 else 0.0)
