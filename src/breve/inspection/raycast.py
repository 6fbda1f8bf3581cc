"""First-hit ray casting against a triangle mesh, and closest points on it.

Two casters share one interface, ``first_hit(origins, directions) -> (tri, t)``:

* :class:`EmbreeRayCaster` -- Intel Embree (embreex) on the scene trimesh's ``RayMeshIntersector``
  builds. Embree finds the triangle (single precision, on a copy of the mesh shifted and scaled
  to a ~100 m box); the distance ``t`` is then recomputed in double precision on that triangle's
  plane (eq. 1). The rays are handed to the embreex scene directly, transformed exactly as
  trimesh's ``intersects_first`` would (same operations in the same order, so the same float32
  bits), without its per-call copies of the origins and its bookkeeping.
* :class:`NumpyRayCaster` -- a vectorized Moller-Trumbore reference in pure NumPy, used only when
  embreex is missing (:func:`make_ray_caster` warns), and by the tests as an oracle.

Möller-Trumbore (Möller & Trumbore, "Fast, minimum storage ray/triangle intersection", 1997). For
a ray ``o + t d`` and a triangle ``(a, b, c)`` with ``e1 = b - a``, ``e2 = c - a``, ``s = o - a``:

    det = e1 . (d x e2),  u = s . (d x e2) / det,  v = d . (s x e1) / det,  t = e2 . (s x e1) / det   (1)

and the ray hits when ``u >= 0, v >= 0, u + v <= 1, t > 0``. Faces are two-sided (no back-face
culling), as in Embree's default build. When every ray shares one origin (a camera), ``s`` and
``s x e1`` are per-triangle constants, and ``det``, ``u det``, ``v det`` become three products of
the (N, 3) direction matrix with (3, T) per-triangle matrices; triangles whose bounding sphere
lies outside the cone of the rays are culled first (conservatively: no hit is lost).

Conventions: ``directions`` need not be unit length; they are normalised, so ``t`` is always a
distance [m] along the ray. A miss is ``tri = -1, t = inf``.
"""

from __future__ import annotations

import warnings

import numpy as np

from breve._arrays import kernel_floats
from breve.inspection import _raycast

try:  # embreex is a declared dependency; the fallback exists for platforms without wheels
    from trimesh.ray.ray_pyembree import RayMeshIntersector
    from trimesh.util import TOL_ZERO as _TRIMESH_TOL_ZERO

    HAVE_EMBREE = True
except ImportError:  # pragma: no cover - exercised only where embreex is missing
    RayMeshIntersector = None
    _TRIMESH_TOL_ZERO = 0.0
    HAVE_EMBREE = False

# Pairs (ray x triangle) evaluated at once by the NumPy paths: ~10 float arrays of this size live
# at a time, so 2^18 keeps the working set near 20 MB.
_PAIRS_PER_CHUNK = 1 << 18
# trimesh's util.unitize sums the squares by np.dot with a float64 ones vector (eq. 2).
_ONES3 = np.ones(3)
# Hits closer than this along the ray are ignored (the ray's own start surface) [m].
T_MIN = 1e-9


class EmbreeFallbackWarning(UserWarning):
    """embreex is not importable: ray casting uses the (much slower) NumPy reference."""


def _unit(directions: np.ndarray) -> np.ndarray:
    """(N, 3) unit rows of ``directions`` (compiled, :func:`breve.inspection._raycast.unit`)."""
    u, nonzero = _raycast.unit(np.ascontiguousarray(directions, dtype=float).reshape(-1, 3))
    if not nonzero:
        raise ValueError("ray directions must be non-zero")
    return u


def _broadcast_origins(origins: np.ndarray, n: int) -> np.ndarray:
    o = np.asarray(origins, dtype=float)
    return np.broadcast_to(o, (n, 3)) if o.shape == (3,) else o


class _TriangleTables:
    """Per-triangle vertex ``a`` and edges ``e1 = b - a``, ``e2 = c - a`` in float64."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        tri = np.asarray(vertices, dtype=float)[np.asarray(faces)]
        self.a = np.ascontiguousarray(tri[:, 0])
        self.e1 = np.ascontiguousarray(tri[:, 1] - tri[:, 0])
        self.e2 = np.ascontiguousarray(tri[:, 2] - tri[:, 0])
        self.n_triangles = len(tri)
        # Plane of each triangle: normal n (not unit) and offset n . a, for the distance recompute.
        self.normal = np.cross(self.e1, self.e2)
        self.offset = np.einsum("ij,ij->i", self.normal, self.a)
        # Bounding sphere of each triangle (centroid, largest vertex distance), for culling.
        self.centre = tri.mean(axis=1)
        self.radius = np.linalg.norm(tri - self.centre[:, None, :], axis=2).max(axis=1) * (1 + 1e-9)

    def first_hits(self, origins: np.ndarray, directions: np.ndarray, tri32: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Embree's triangles ``tri32`` (N,) (-1: miss) with ``t = (n . a - n . o) / (n . d)``,
        the ``t`` of eq. (1), recomputed in float64 on each hit triangle's plane; a hit at or
        behind ``T_MIN`` is dropped (compiled: :func:`breve.inspection._raycast.first_hits`).

        Args:
            origins: (3,) shared origin or (N, 3) [m]; directions: (N, 3) unit; tri32: (N,).

        Returns:
            ``(tri (N,) int64, -1 for a miss; t (N,) [m], inf for a miss)``.
        """
        o = kernel_floats(np.ascontiguousarray(origins, dtype=float))   # a kept path table's points are read-only
        hits = _raycast.first_hits if o.ndim == 1 else _raycast.first_hits_from
        return hits(o, directions, np.ascontiguousarray(tri32, dtype=np.int32), self.normal, self.offset, T_MIN)


class EmbreeRayCaster:
    """First hits by Embree (the embreex scene of ``trimesh.ray.ray_pyembree.RayMeshIntersector``).

    trimesh's ``intersects_first(o, d)`` hands embreex the rays

        o_s = f32((f64(f32(o)) - o_min) * s),   d_s = f32(f32(d) * (1 / sqrt((f32(d) * f32(d)) . 1)))   (2)

    (``o_min`` the mesh's lowest corner, ``s = 100 / mesh.scale``; the products and the norm as
    trimesh's ``util.unitize`` takes them). :meth:`_embree_first` does exactly (2), with the
    origin transformed once when all rays share it, and calls the scene itself: the same float32
    rays, so the same triangles (a test holds it to ``intersects_first`` bit for bit).

    Args:
        mesh: a ``trimesh.Trimesh``. It must not change afterwards: the scene is taken once (trimesh
            would rebuild its cached scene on a change; this caster keeps the first).
    """

    backend = "embree"

    def __init__(self, mesh):
        if not HAVE_EMBREE:
            raise ImportError("embreex is not installed: pip install embreex (or use NumpyRayCaster)")
        self._intersector = RayMeshIntersector(mesh)
        self._tables = _TriangleTables(mesh.vertices, mesh.faces)
        wrap = self._intersector._scene  # trimesh's _EmbreeWrap: the scene, its shift and scale
        self._scene = getattr(wrap, "scene", None)
        if self._scene is not None and hasattr(wrap, "origin") and hasattr(wrap, "scale"):
            self._scene_origin = np.array(wrap.origin, dtype=np.float64)  # o_min of eq. (2) [m]
            self._scene_scale = float(wrap.scale)                          # s of eq. (2) [1/m]
        else:  # pragma: no cover - a trimesh whose wrapper differs: go through intersects_first
            self._scene = None
        self._embree_first(np.zeros(3), np.array([[0.0, 0.0, 1.0]]))  # build the BVH now

    def _embree_first(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Embree's first-hit triangle per ray, as ``intersects_first`` gives it (eq. 2).

        Args:
            o: (3,) shared origin or (N, 3) origins [m], float64; d: (N, 3) directions, float64.

        Returns:
            (N,) int32 face index, -1 for a miss.
        """
        if self._scene is None:  # pragma: no cover - see __init__
            return self._intersector.intersects_first(_broadcast_origins(o, len(d)), d)
        if o.shape != (3,) and o.shape != d.shape:
            raise ValueError(f"ray origins {o.shape} and directions {d.shape} don't match")
        # Origins: an elementwise chain, so one shared origin transformed alone gives the bits
        # every broadcast copy would get.
        o_s = ((o.astype(np.float32).astype(np.float64) - self._scene_origin) * self._scene_scale).astype(np.float32)
        if o_s.ndim == 1:
            o_s = np.broadcast_to(o_s, d.shape)  # embreex reads it through its strides: no copy
        # Directions: trimesh's util.unitize on the float32 copy, operation for operation (its
        # norm sums the float32 squares in float64 through np.dot with a float64 ones vector).
        # (Left in NumPy: compiled, the same steps measured 30 us against 28 on 3072 rays.)
        d32 = d.astype(np.float32)
        norm = np.sqrt(np.dot(d32 * d32, _ONES3))
        valid = norm > _TRIMESH_TOL_ZERO
        if valid.all():          # always, for the unit directions first_hit passes
            norm **= -1
        else:                    # pragma: no cover - unitize leaves (near-)zero rows as they are
            norm[valid] **= -1
        # unitize's d32 * norm[:, None] promotes to float64 and multiplies there; done a column
        # at a time here (a length-3 broadcast is slow): the same exact products.
        d_s = d32.astype(np.float64)
        for j in range(3):
            np.multiply(d_s[:, j], norm, out=d_s[:, j])
        return self._scene.run(o_s, d_s.astype(np.float32))

    def first_hit(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First triangle hit by each ray and the distance to it.

        Args:
            origins: (N, 3) or (3,) ray origins [m].
            directions: (N, 3) ray directions (any non-zero length).

        Returns:
            tri: (N,) int64 face index, -1 for a miss.
            t: (N,) distance along the ray [m], ``inf`` for a miss.
        """
        d = _unit(directions)
        o = np.asarray(origins, dtype=float)
        # Embree works in float32 on a rescaled copy; t is recomputed in float64 on the hit plane.
        return self._tables.first_hits(o, d, self._embree_first(o, d))


class NumpyRayCaster:
    """First hits by vectorized Moller-Trumbore in NumPy (reference and fallback).

    Exact in float64 up to ties on shared edges (where either neighbour may be reported, the
    lower index wins here). Cost is O(N T): fine for tests and a few thousand triangles, about two
    orders of magnitude slower than Embree on the reference satellite.

    Args:
        mesh: a ``trimesh.Trimesh`` (or anything with ``vertices`` and ``faces``).
    """

    backend = "numpy"

    def __init__(self, mesh):
        self._tables = _TriangleTables(mesh.vertices, mesh.faces)

    def first_hit(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Same contract as :meth:`EmbreeRayCaster.first_hit`."""
        d = _unit(directions)
        o = np.asarray(origins, dtype=float)
        if o.shape == (3,) or (o.ndim == 2 and len(o) > 0 and np.all(o == o[0])):
            return self._shared_origin(o.reshape(-1, 3)[0], d)
        return self._general(_broadcast_origins(o, len(d)), d)

    def _shared_origin(self, o: np.ndarray, d: np.ndarray):
        tb = self._tables
        keep = self._in_cone(o, d)
        if len(keep) == 0:
            return np.full(len(d), -1, dtype=np.int64), np.full(len(d), np.inf)
        a, e1, e2 = tb.a[keep], tb.e1[keep], tb.e2[keep]
        s = o - a                                     # (T, 3)
        q = np.cross(s, e1)                           # (T, 3)
        # det = d . (e2 x e1), u det = d . (e2 x s), v det = d . q, t det = e2 . q  (eq. 1 rearranged)
        A = np.ascontiguousarray(np.cross(e2, e1).T)  # (3, T)
        B = np.ascontiguousarray(np.cross(e2, s).T)
        C = np.ascontiguousarray(q.T)
        D = np.einsum("ij,ij->i", e2, q)              # (T,)
        n, T = len(d), len(a)
        tri = np.full(n, -1, dtype=np.int64)
        t = np.full(n, np.inf)
        step = max(1, _PAIRS_PER_CHUNK // max(T, 1))
        with np.errstate(divide="ignore", invalid="ignore"):
            for i in range(0, n, step):
                di = d[i:i + step]
                det = di @ A
                u = (di @ B) / det
                v = (di @ C) / det
                tt = D / det
                ok = (det != 0.0) & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (tt > T_MIN)
                self._pick(np.where(ok, tt, np.inf), tri[i:i + step], t[i:i + step])
        hit = tri >= 0
        tri[hit] = keep[tri[hit]]
        return tri, t

    def _in_cone(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Indices (ascending) of triangles whose bounding sphere meets the cone of the rays.

        With the cone axis ``k`` (mean ray direction) and half-angle ``alpha`` (largest ray angle
        from it), a ray can only hit a triangle whose bounding sphere (centre ``c``, radius
        ``rho``, seen at distance ``L = |c - o|``) satisfies ``angle(c - o, k) <= alpha +
        asin(rho / L)``; the rest are culled (exactly: no hit is lost).
        """
        tb = self._tables
        k = d.sum(axis=0)
        nk = np.linalg.norm(k)
        if not nk > 0:
            return np.arange(tb.n_triangles)
        k /= nk
        alpha = float(np.arccos(np.clip((d @ k).min(), -1.0, 1.0)))
        if alpha >= 0.5 * np.pi:
            return np.arange(tb.n_triangles)
        w = tb.centre - o
        L = np.linalg.norm(w, axis=1)
        inside = L <= tb.radius
        with np.errstate(divide="ignore", invalid="ignore"):
            beta = np.arccos(np.clip((w @ k) / L, -1.0, 1.0))
            spread = np.arcsin(np.clip(tb.radius / L, 0.0, 1.0))
        return np.flatnonzero(inside | (beta <= alpha + spread + 1e-9))

    def _general(self, o: np.ndarray, d: np.ndarray):
        tb = self._tables
        n, T = len(d), tb.n_triangles
        tri = np.full(n, -1, dtype=np.int64)
        t = np.full(n, np.inf)
        step = max(1, _PAIRS_PER_CHUNK // max(T, 1))
        with np.errstate(divide="ignore", invalid="ignore"):
            for i in range(0, n, step):
                di, oi = d[i:i + step, None, :], o[i:i + step, None, :]
                p = np.cross(di, tb.e2)                              # (k, T, 3)
                det = np.einsum("ktj,tj->kt", p, tb.e1)
                s = oi - tb.a                                        # (k, T, 3)
                u = np.einsum("ktj,ktj->kt", s, p) / det
                q = np.cross(s, tb.e1)
                v = np.einsum("kj,ktj->kt", di[:, 0], q) / det
                tt = np.einsum("tj,ktj->kt", tb.e2, q) / det
                ok = (det != 0.0) & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (tt > T_MIN)
                self._pick(np.where(ok, tt, np.inf), tri[i:i + step], t[i:i + step])
        return tri, t

    @staticmethod
    def _pick(tt: np.ndarray, tri_out: np.ndarray, t_out: np.ndarray) -> None:
        j = np.argmin(tt, axis=1)
        best = tt[np.arange(len(tt)), j]
        hit = np.isfinite(best)
        tri_out[hit] = j[hit]
        t_out[hit] = best[hit]


def make_ray_caster(mesh, backend: str = "auto"):
    """A first-hit caster for ``mesh``.

    Args:
        mesh: a ``trimesh.Trimesh``.
        backend: ``"auto"`` (Embree, or NumPy with an :class:`EmbreeFallbackWarning` when embreex
            is missing), ``"embree"`` or ``"numpy"``.
    """
    if backend == "numpy":
        return NumpyRayCaster(mesh)
    if backend == "embree":
        return EmbreeRayCaster(mesh)
    if backend != "auto":
        raise ValueError(f"unknown ray-casting backend {backend!r}; use 'auto', 'embree' or 'numpy'")
    if HAVE_EMBREE:
        return EmbreeRayCaster(mesh)
    warnings.warn(  # pragma: no cover - only where embreex is missing
        "embreex is not installed: coverage ray casting falls back to the NumPy Moller-Trumbore "
        "caster (~250x slower); pip install embreex", EmbreeFallbackWarning, stacklevel=2)
    return NumpyRayCaster(mesh)  # pragma: no cover


#: A first hit within this fraction of the target's extent short of a point counts as the point
#: itself in :func:`in_sight` (Embree finds the triangle in single precision; its distance is
#: recomputed in double on the hit triangle's plane).
HIT_TOLERANCE = 1e-6


def in_sight(caster, origin: np.ndarray, points: np.ndarray, owners: np.ndarray, dist: np.ndarray,
             tol: float) -> np.ndarray:
    """(P,) bool: which surface points an eye at ``origin`` sees unoccluded.

    The ray from ``origin`` (3,) [m] toward each of ``points`` (P, 3) [m], at distances ``dist``
    (P,) [m], lying on the triangles ``owners`` (P,), sees its point when its first hit is the
    point's own triangle, or lies no more than ``tol`` [m] short of the point (a coplanar
    neighbour, an edge shared in single precision). A miss (a ray grazing the point's own
    triangle) proves nothing either way and counts as not seen. Used by the visible area
    (:mod:`breve.inspection.visibility`) and by the camera's centroid sightings
    (:meth:`breve.inspection.PinholeCamera.seen_triangles`): one definition of "seen".
    """
    points = np.asarray(points, dtype=float)
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    origin = np.asarray(origin, dtype=float).reshape(3)
    hit_tri, t = caster.first_hit(origin, points - origin)  # one shared origin: transformed once
    return (hit_tri >= 0) & ((hit_tri == owners) | (t >= dist - tol))


def closest_points(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray):
    """Closest point on a triangle mesh to each query point (brute force over triangles).

    Per triangle, the closest point is found by the Voronoi-region test (vertex regions, then
    edge regions, then the interior by barycentric coordinates; Ericson, *Real-Time Collision
    Detection*, sec. 5.1.5), then the nearest triangle wins. O(N T) in chunks: meant for the few
    points where a ray misses and for tests, not for bulk queries.

    Args:
        vertices: (V, 3) [m]; faces: (T, 3) int; points: (N, 3) [m].

    Returns:
        closest: (N, 3) [m]; distance: (N,) [m]; tri: (N,) face index.
    """
    tri_v = np.asarray(vertices, dtype=float)[np.asarray(faces)]
    a, b, c = tri_v[:, 0], tri_v[:, 1], tri_v[:, 2]
    ab, ac = b - a, c - a
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    n, T = len(P), len(a)
    out = np.empty((n, 3))
    dist = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    step = max(1, _PAIRS_PER_CHUNK // 4 // max(T, 1))

    def dot(x, y):
        return np.einsum("...j,...j->...", x, y)

    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(0, n, step):
            p = P[i:i + step, None, :]                     # (k, 1, 3)
            ap, bp, cp = p - a, p - b, p - c               # (k, T, 3)
            d1, d2 = dot(ab, ap), dot(ac, ap)
            d3, d4 = dot(ab, bp), dot(ac, bp)
            d5, d6 = dot(ab, cp), dot(ac, cp)
            va = d3 * d6 - d5 * d4
            vb = d5 * d2 - d1 * d6
            vc = d1 * d4 - d3 * d2
            # Candidate parameters (v along ab, w along ac) for each region, first match wins.
            conds = [
                (d1 <= 0) & (d2 <= 0),                                  # vertex a
                (d3 >= 0) & (d4 <= d3),                                 # vertex b
                (vc <= 0) & (d1 >= 0) & (d3 <= 0),                      # edge ab
                (d6 >= 0) & (d5 <= d6),                                 # vertex c
                (vb <= 0) & (d2 >= 0) & (d6 <= 0),                      # edge ac
                (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),            # edge bc
            ]
            w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            denom = va + vb + vc
            v = np.select(conds, [0.0, 1.0, d1 / (d1 - d3), 0.0, 0.0, 1.0 - w_bc], vb / denom)
            w = np.select(conds, [0.0, 0.0, 0.0, 1.0, d2 / (d2 - d6), w_bc], vc / denom)
            q = a + v[..., None] * ab + w[..., None] * ac   # (k, T, 3)
            d2s = dot(q - p, q - p)
            j = np.argmin(d2s, axis=1)
            r = np.arange(len(j))
            out[i:i + step] = q[r, j]
            dist[i:i + step] = np.sqrt(d2s[r, j])
            idx[i:i + step] = j
    return out, dist, idx
