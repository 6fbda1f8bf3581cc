"""Repairs a real mesh file needs before it can be inspected, each counted.

Satellite models as users download them (NASA 3D Resources, CAD exports) are triangle soups:
every STL triangle stores its own corners, some triangles have collapsed to a segment or a point,
some are stored twice, and none of these models is watertight. Coverage scores triangle areas
hit by camera rays, and the ray caster recomputes each hit's distance on the hit triangle's plane:
a zero-area triangle has no plane (its normal is zero, the distance 0/0), which is how the TDRS
model's two collapsed triangles once stopped a mission before its first step. So:

1. duplicate vertices are merged (exactly equal coordinates: STL's shared corners);
2. degenerate faces are dropped: two equal vertex indices, or an area below
   :data:`DEGENERATE_AREA_RTOL` times the square of the mesh's longest extent;
3. duplicate faces (the same three vertices in any order) are dropped, the first kept;
4. vertices no face uses are dropped.

Face winding is reported (``winding_consistent``), not changed: neither the ray caster nor the
coverage depends on which side a triangle faces. Nothing else is changed: open edges, gaps and
inner surfaces are the model's geometry.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

#: A face whose area is below this fraction of the mesh's longest extent squared is degenerate:
#: 1e-12 is round-off of three float64 corners (the Juno model's 49 zero-area faces are exactly
#: 0; its smallest kept face is 4e-9 of the extent squared).
DEGENERATE_AREA_RTOL = 1e-12


@dataclass(frozen=True)
class MeshRepairs:
    """What :func:`repair_mesh` changed in one mesh, in counts.

    Attributes:
        merged_vertices: vertices removed by merging exact duplicates.
        degenerate_faces: faces dropped for two equal corners or a (near-)zero area.
        duplicate_faces: faces dropped as repeats of an earlier face (same three vertices).
        unreferenced_vertices: vertices dropped because no face used them.
        winding_consistent: faces sharing an edge traverse it in opposite directions (normals
            consistent; trimesh's ``is_winding_consistent``); reported only.
        watertight: every edge is shared by exactly two faces; reported only.
    """

    merged_vertices: int
    degenerate_faces: int
    duplicate_faces: int
    unreferenced_vertices: int
    winding_consistent: bool
    watertight: bool

    @property
    def changed(self) -> bool:
        return bool(self.merged_vertices or self.degenerate_faces or self.duplicate_faces
                    or self.unreferenced_vertices)

    def as_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        """One line, e.g. ``"merged 60076 duplicate vertices; dropped 2 degenerate faces"``."""
        parts = []
        if self.merged_vertices:
            parts.append(f"merged {self.merged_vertices} duplicate vertices")
        dropped = [f"{n} {what}" for n, what in ((self.degenerate_faces, "degenerate"),
                                                 (self.duplicate_faces, "duplicate")) if n]
        if dropped:
            parts.append("dropped " + " and ".join(dropped) + " faces")
        if self.unreferenced_vertices:
            parts.append(f"dropped {self.unreferenced_vertices} unused vertices")
        text = "; ".join(parts) if parts else "no repair needed"
        shape = [] if self.watertight else ["not watertight"]
        if not self.winding_consistent:
            shape.append("normals not consistent")
        return text + (f" ({', '.join(shape)})" if shape else "")


def repair_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, MeshRepairs]:
    """Apply the repairs of the module docstring to validated arrays.

    Args:
        vertices: (V, 3) finite float64 [any length unit].
        faces: (T, 3) int64 indices into ``vertices``.

    Returns:
        ``(vertices (V', 3), faces (T', 3), MeshRepairs)``; the order of the kept faces is kept.
    """
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    unique, first, inverse = np.unique(V, axis=0, return_index=True, return_inverse=True)
    # keep the vertices in their first-seen order, so that a clean mesh comes back unchanged
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    V1 = unique[order]
    F1 = rank[inverse.reshape(-1)][F]
    merged = len(V) - len(V1)

    collapsed = (F1[:, 0] == F1[:, 1]) | (F1[:, 1] == F1[:, 2]) | (F1[:, 0] == F1[:, 2])
    tri = V1[F1]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    extent = float(np.ptp(V1, axis=0).max()) if len(V1) else 0.0
    degenerate = collapsed | (area <= DEGENERATE_AREA_RTOL * extent * extent)
    F2 = F1[~degenerate]

    _, keep = np.unique(np.sort(F2, axis=1), axis=0, return_index=True)
    keep = np.sort(keep)
    duplicates = len(F2) - len(keep)
    F3 = F2[keep]

    used = np.zeros(len(V1), dtype=bool)
    used[F3.reshape(-1)] = True
    new_index = np.cumsum(used) - 1
    V4, F4 = V1[used], new_index[F3]

    import trimesh  # its edge tables: the same judgement as MeshTarget.watertight

    shape = trimesh.Trimesh(V4, F4, process=False)
    watertight, winding = bool(shape.is_watertight), bool(shape.is_winding_consistent)
    repairs = MeshRepairs(merged, int(degenerate.sum()), int(duplicates), int((~used).sum()), winding, watertight)
    return V4, F4, repairs
