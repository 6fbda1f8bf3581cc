"""Inspection targets: an analytic sphere, any triangle mesh file, the reference satellite.

Every target is centred at the world origin (the orbit's centre) and offers

* ``bounding_radius`` [m]: radius of the smallest origin-centred sphere holding it (the helix radius
  is this plus the clearance);
* ``aim_points(points_W)``: the camera aim point on the surface for each path point;
* the triangle tables coverage needs: ``mesh`` (``trimesh.Trimesh``), ``triangle_areas`` (T,)
  [m^2], ``triangle_centroids`` (T, 3) [m], ``total_area`` [m^2], ``n_triangles``, and
  ``ray_caster`` (see :mod:`breve.inspection.raycast`).

Aim points on a mesh (:meth:`MeshTarget.aim_points`): from each path point ``p_i`` cast a ray
toward the origin, along the bus's inward axis, which is the inward aim's optical axis; the aim is
its first hit. Where the ray misses (it passes through a gap between panels, or the target's
centre is empty) the aim is the point on the ray at the distance of the surface point closest to
``p_i``: on the axis, so the camera's attitude never depends on it, and as far away as the
nearest surface, so the distance it reports is still the camera's nearest approach.

Choice: the aim never bends the optical axis. Earlier versions moved the camera toward the
surface point nearest ``p_i`` where the ray missed, and smoothed hit points along the path; on
real models (the TDRS, Juno) a miss region's fallback points jump from one part to another
between neighbouring path samples, so the camera reference turned by up to 38 deg within one
sample (82 rad/m of path), the desired twist stepped, the coordinated controller's bus wrench
saturated the wheels and the bus flipped. Looking elsewhere than inward is the scan aim's job
(:mod:`breve.guidance.scan`), whose swing is rate- and cone-limited.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import trimesh

from breve._kept import Kept
from breve.errors import SpecError
from breve.inspection.raycast import HIT_TOLERANCE, closest_points, make_ray_caster
from breve.inspection.satellite import make_reference_satellite

MESH_KEY = "target.mesh"
SPHERE_SUBDIVISIONS = 4          # icosphere of 5120 triangles for coverage on the sphere
MESH_SUFFIXES = (".stl", ".obj", ".glb", ".gltf", ".ply", ".off")


class _TriangleTables:
    """Triangle attributes derived from ``self.mesh`` (cached; the mesh is never modified)."""

    @cached_property
    def triangle_areas(self) -> np.ndarray:
        """(T,) triangle areas [m^2]."""
        tri = self.mesh.triangles
        return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)

    @cached_property
    def triangle_centroids(self) -> np.ndarray:
        """(T, 3) triangle centroids [m]."""
        return self.mesh.triangles.mean(axis=1)

    @cached_property
    def total_area(self) -> float:
        """Surface area [m^2]."""
        return float(self.triangle_areas.sum())

    @cached_property
    def sight_tolerance(self) -> float:
        """How far short of a surface point a first hit may land and still be that point [m]
        (:data:`~breve.inspection.raycast.HIT_TOLERANCE` of the longest extent; see
        :func:`~breve.inspection.raycast.in_sight`)."""
        return HIT_TOLERANCE * float(np.ptp(self.mesh.triangles.reshape(-1, 3), axis=0).max())

    @property
    def n_triangles(self) -> int:
        return int(len(self.mesh.faces))

    @cached_property
    def ray_caster(self):
        """First-hit ray caster on the mesh (Embree; NumPy with a warning if embreex is missing)."""
        return make_ray_caster(self.mesh)


@dataclass(frozen=True)
class SphereTarget(_TriangleTables):
    """A sphere of radius ``radius`` [m] centred at the world origin.

    Guidance uses the analytic sphere (``aim_points``); coverage uses an icosphere of 5120
    triangles whose vertices lie on it (``mesh``; its area is 0.12 % below ``4 pi r^2``).
    """

    radius: float

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest origin-centred sphere holding the target [m]."""
        return self.radius

    def fingerprint(self) -> tuple:
        """What guidance's path tables depend on (:func:`breve.guidance.mission.path_tables`)."""
        return ("sphere", float(self.radius))

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        """The tessellated sphere used for coverage."""
        return trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=self.radius)

    @property
    def watertight(self) -> bool:
        return True

    def record(self) -> dict:
        """What a run's manifest says of the target (as :meth:`MeshTarget.record`)."""
        return {"name": "sphere", "radius_m": self.radius, "triangles": self.n_triangles,
                "total_area_m2": self.total_area, "bounding_radius_m": self.radius}

    def aim_points(self, points_W: np.ndarray) -> np.ndarray:
        """Surface points hit by rays cast from ``points_W`` (N, 3) toward the centre, (N, 3) [m]."""
        p = np.asarray(points_W, dtype=float)
        return self.radius * p / np.linalg.norm(p, axis=-1, keepdims=True)


def _fail(source: str, what: str) -> SpecError:
    return SpecError(f"target mesh {source!r} {what}", key=MESH_KEY)


def validate_mesh_arrays(vertices, faces, source: str) -> tuple[np.ndarray, np.ndarray]:
    """Check raw mesh arrays; return them as (V, 3) float64 and (T, 3) int64.

    Raises:
        SpecError (key ``target.mesh``), naming ``source``, if there are no vertices or faces,
        a vertex is not finite, a face index is out of range, or the total area is degenerate.
    """
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
        raise _fail(source, f"has no vertices (vertex array of shape {V.shape}); is it a triangle mesh?")
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise _fail(source, f"has no triangles (face array of shape {F.shape}); export a triangle mesh")
    if not np.issubdtype(F.dtype, np.integer):
        raise _fail(source, f"has non-integer face indices (dtype {F.dtype})")
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _fail(source, f"has {int(bad.sum())} non-finite vertices (first: index {i}, {V[i].tolist()}); "
                            "repair or re-export the mesh")
    if F.min() < 0 or F.max() >= len(V):
        raise _fail(source, f"has face indices outside [0, {len(V) - 1}] (min {int(F.min())}, "
                            f"max {int(F.max())}); the file is corrupt")
    tri = V[F]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    extent = float(np.ptp(V, axis=0).max())
    if not area > 1e-12 * max(extent, 1e-300) ** 2 or not area > 0.0:
        raise _fail(source, f"has a degenerate surface (total area {area:.3e} m^2 for a {extent:.3e} m "
                            "extent): every triangle is flat or collapsed")
    return V, F.astype(np.int64)


def _concatenate_scene(scene: trimesh.Scene) -> tuple[np.ndarray, np.ndarray]:
    """All triangle geometry of a scene in world placement, as one (V, F) pair."""
    verts, faces, offset = [], [], 0
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        geom = scene.geometry.get(name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue  # point clouds, paths: not surfaces
        V = np.asarray(geom.vertices, dtype=float)
        V = V @ np.asarray(transform)[:3, :3].T + np.asarray(transform)[:3, 3]
        verts.append(V)
        faces.append(np.asarray(geom.faces, dtype=np.int64) + offset)
        offset += len(V)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(verts), np.concatenate(faces)


#: Length units a mesh file may be in (``target.units``), as metres per unit.
UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


def read_mesh_file(path: str | Path, with_repairs: bool = False):
    """Load, validate and repair a mesh file (STL, OBJ, GLB/glTF, PLY, OFF); a scene's
    geometries are placed by their transforms and concatenated.

    The repairs of :mod:`breve.inspection.repair` are applied (duplicate vertices merged,
    degenerate and duplicate faces and unused vertices dropped) and counted.

    Returns:
        the ``trimesh.Trimesh`` in the file's units; with ``with_repairs`` the pair
        ``(mesh, MeshRepairs)``.

    Raises:
        SpecError (key ``target.mesh``) naming the file: missing, unreadable, empty or invalid.
    """
    from breve.inspection.repair import repair_mesh

    path = Path(path)
    source = str(path)
    if not path.is_file():
        what = "is a directory, not a mesh file" if path.is_dir() else "does not exist"
        raise _fail(source, f"{what} (resolved to {path.resolve()}); give an STL, OBJ or GLB file, "
                            "or 'sphere' or 'satellite'")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise _fail(source, f"has an unsupported extension {suffix!r}; use one of {', '.join(MESH_SUFFIXES)}")
    if path.stat().st_size == 0:
        raise _fail(source, "is empty (0 bytes)")
    try:
        loaded = trimesh.load(source, file_type=suffix[1:], process=False)
    except Exception as exc:  # trimesh raises many types (ValueError, IndexError, KeyError, ...)
        raise _fail(source, f"cannot be read as {suffix[1:].upper()}: {type(exc).__name__}: {exc}") from exc
    if isinstance(loaded, trimesh.Scene):
        V, F = _concatenate_scene(loaded)
    elif isinstance(loaded, trimesh.Trimesh):
        V, F = loaded.vertices, loaded.faces
    else:
        raise _fail(source, f"holds a {type(loaded).__name__}, not a triangle mesh")
    V, F = validate_mesh_arrays(V, F, source)
    V, F, repairs = repair_mesh(V, F)
    V, F = validate_mesh_arrays(V, F, source)  # what is left after the repairs must be a surface
    mesh = trimesh.Trimesh(V, F, process=False)
    return (mesh, repairs) if with_repairs else mesh


def mesh_scale(spec_scale: float | None, size: float | None, units: str, extent: float) -> float:
    """Metres per file unit for a mesh of longest extent ``extent`` [file units]: ``size / extent``
    with ``target.size`` [m], else ``UNITS_M[units] * scale`` (``target.scale`` default 1)."""
    if size is not None:
        return float(size) / extent
    return UNITS_M[units] * (1.0 if spec_scale is None else float(spec_scale))


class MeshTarget(_TriangleTables):
    """A triangle-mesh target centred at the world origin.

    Args:
        mesh: a ``trimesh.Trimesh`` (validated; not modified: a re-centred copy is made if asked).
        name: label for messages and logs (a file name, ``"satellite"``).
        recentre: translate the mesh so that its bounding-box centre is the origin.
        backend: ray-casting backend, ``"auto"``, ``"embree"`` or ``"numpy"``.

        scale: metres per unit of ``mesh`` (applied before the re-centring).
        repairs: the :class:`~breve.inspection.repair.MeshRepairs` the file needed, if it came
            from a file.

    Attributes:
        mesh: the (scaled, possibly re-centred) mesh [m]; offset_W: (3,) translation applied [m].
        scale: metres per file unit applied; repairs: as given (None for a generated mesh).
        watertight: whether every edge is shared by exactly two faces (reported, not required).
    """

    def __init__(self, mesh: trimesh.Trimesh, name: str = "mesh", recentre: bool = False,
                 backend: str = "auto", scale: float = 1.0, repairs=None):
        V, F = validate_mesh_arrays(mesh.vertices, mesh.faces, name)
        if not (math.isfinite(scale) and scale > 0.0):
            raise SpecError(f"the target's scale must be finite and > 0, got {scale!r}", key="target.scale")
        offset = np.zeros(3)
        if scale != 1.0:
            V = V * scale
            mesh = trimesh.Trimesh(V, F, process=False)
        if recentre:
            offset = -0.5 * (V.min(axis=0) + V.max(axis=0))
            mesh = trimesh.Trimesh(V + offset, F, process=False)
        self.mesh = mesh
        self.name = name
        self.offset_W = offset
        self.scale = float(scale)
        self.repairs = repairs
        self.watertight = bool(mesh.is_watertight)
        self._backend = backend
        self.n_aim_misses = 0          # rays toward the origin that missed in the last aim_points call
        self._fingerprint_of = self._fingerprint = None   # fingerprint(): trimesh's hashes it was made at

    @classmethod
    def from_file(cls, path: str | Path, recentre: bool = False, scale: float | None = None,
                  size: float | None = None, units: str = "m", **kwargs) -> MeshTarget:
        """Load a target from a mesh file (see :func:`read_mesh_file`), repaired and scaled to
        metres (:func:`mesh_scale`: ``size`` [m] longest extent, or ``units`` and ``scale``)."""
        mesh, repairs = read_mesh_file(path, with_repairs=True)
        extent = float(np.ptp(mesh.vertices, axis=0).max())
        return cls(mesh, name=str(path), recentre=recentre, scale=mesh_scale(scale, size, units, extent),
                   repairs=repairs, **kwargs)

    @cached_property
    def ray_caster(self):
        return make_ray_caster(self.mesh, self._backend)

    def fingerprint(self) -> tuple:
        """What guidance's path tables depend on (:func:`breve.guidance.mission.path_tables`):
        the mesh's vertices and faces and the ray-casting backend.

        The sha256 is made again only when trimesh's own hash of the vertices or faces changed
        (tracked arrays: it is kept until they are written): a run asks five times, and a NASA
        model's arrays are megabytes."""
        try:
            changed = (hash(self.mesh.vertices), hash(self.mesh.faces))
        except TypeError:   # plain arrays (not trimesh's tracked ones): no way to tell, hash them
            changed = None
        if changed is None or self._fingerprint_of != changed:
            h = hashlib.sha256(np.ascontiguousarray(self.mesh.vertices, dtype=float).tobytes())
            h.update(np.ascontiguousarray(self.mesh.faces, dtype=np.int64).tobytes())
            self._fingerprint_of, self._fingerprint = changed, h.hexdigest()
        return ("mesh", self._fingerprint, self._backend)

    @cached_property
    def bounding_radius(self) -> float:
        """Largest vertex distance from the origin [m]."""
        return float(np.linalg.norm(self.mesh.vertices, axis=1).max())

    def record(self) -> dict:
        """What a run's manifest says of the target: its name, size and what was done to it."""
        V = np.asarray(self.mesh.vertices)
        return {"name": self.name, "triangles": self.n_triangles, "total_area_m2": self.total_area,
                "bounding_radius_m": self.bounding_radius, "extent_m": np.ptp(V, axis=0).tolist(),
                "scale_m_per_unit": self.scale, "offset_W_m": self.offset_W.tolist(),
                "watertight": self.watertight,
                "repairs": None if self.repairs is None else self.repairs.as_dict()}

    def closest_points(self, points_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(closest surface points (N, 3) [m], distances (N,) [m]) for points (N, 3)."""
        q, d, _ = closest_points(self.mesh.vertices, self.mesh.faces, points_W)
        return q, d

    def aim_points(self, points_W: np.ndarray) -> np.ndarray:
        """Camera aim points for path points ``points_W`` (N, 3), (N, 3) [m]: the first hit of the
        ray from each point toward the origin, or, where it misses, the point on that ray at the
        distance of the surface point closest to the path point (see the module docstring).
        ``n_aim_misses`` counts the misses of the last call."""
        p = np.asarray(points_W, dtype=float).reshape(-1, 3)
        r = np.linalg.norm(p, axis=1)
        if not np.all(r > 0):
            raise ValueError("aim_points: a path point is at the target centre (no direction toward it)")
        inward = -p / r[:, None]
        tri, t = self.ray_caster.first_hit(p, inward)
        miss = (tri < 0) | ~np.isfinite(t)  # a hit without a finite distance (a plane-less face) is no aim
        depth = np.where(miss, 0.0, t)
        if miss.any():
            depth[miss] = self.closest_points(p[miss])[1]
        self.n_aim_misses = int(miss.sum())
        return p + depth[:, None] * inward


class SatelliteTarget(MeshTarget):
    """The procedural reference satellite (:func:`make_reference_satellite`), bus at the origin."""

    def __init__(self, backend: str = "auto"):
        super().__init__(make_reference_satellite(), name="satellite", backend=backend)


def load_target(spec) -> SphereTarget | MeshTarget:
    """The target a ``TargetSpec`` names.

    Args:
        spec: an object with ``mesh`` (str): ``"sphere"`` (analytic, radius ``spec.radius`` [m]),
            ``"satellite"`` (the reference satellite; ``radius`` is ignored) or a mesh file path
            (relative paths resolve against the working directory); and optionally, for mesh
            files only, ``recentre`` (bool: move the bounding-box centre to the origin), ``units``
            (``m``, ``cm``, ``mm``, ``in``: the file's length unit), ``scale`` (a factor on top) or
            ``size`` (the longest extent [m]; exclusive with ``scale``; ``units`` then only names
            the file's unit).

    Raises:
        SpecError (key ``target.mesh``) for a missing, unreadable, empty or invalid mesh file.
    """
    name = spec.mesh
    scale, size, units = getattr(spec, "scale", None), getattr(spec, "size", None), getattr(spec, "units", "m")
    if name in ("sphere", "satellite") and (scale is not None or size is not None or units != "m"):
        key = "target.scale" if scale is not None else ("target.size" if size is not None else "target.units")
        what = "target.radius sets its size" if name == "sphere" else "it is built in metres at its own size"
        raise SpecError(f"applies to mesh files only: the {name!r} target is not scaled ({what})", key=key)
    if name == "sphere":
        return SphereTarget(spec.radius)
    recentre = bool(getattr(spec, "recentre", False))
    if name == "satellite":
        return _TARGETS.get(("satellite",), SatelliteTarget)
    return _TARGETS.get(_file_key(name, recentre, scale, size, units),
                        lambda: MeshTarget.from_file(name, recentre=recentre, scale=scale, size=size, units=units))


#: The mesh targets this process loaded, by what they are made of (the procedural satellite; a
#: file's bytes and how it is scaled): a campaign's cases mostly share one, whose mesh, ray caster
#: and area tables then load once (the reference satellite: ~5 ms a case). A target is not
#: changed by a run (its cached properties are functions of its mesh).
_TARGETS: Kept[MeshTarget] = Kept(2)


def _file_key(name: str, recentre: bool, scale, size, units) -> tuple | None:
    """A mesh file's content and scaling, or None where it is not kept: a file that cannot be
    read (its load raises the error) or a ``.gltf``, whose geometry may live in other files."""
    path = Path(name)
    if path.suffix.lower() == ".gltf":
        return None
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None
    return ("file", name, str(path.resolve()), digest, recentre, scale, size, units)   # name: the manifest says it
