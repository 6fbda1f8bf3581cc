"""Inspection: targets (sphere, mesh files, the reference satellite), camera frustum, coverage.

Typical use in a mission (construct once, mark every k steps from the achieved camera pose)::

    target = load_target(spec.target)             # SphereTarget | MeshTarget | SatelliteTarget
    camera = PinholeCamera(60.0, 45.0, 64, 48, near=0.05, far=3.0)
    cover = CoverageMap(target)
    ...
    new = cover.mark(camera, R_W_cam, p_W)        # world-from-camera rotation, optical centre
    cover.coverage, cover.coverage_twice, cover.unique_triangles
"""

from breve.inspection.camera import PinholeCamera
from breve.inspection.coverage import CoverageMap
from breve.inspection.raycast import (
    EmbreeFallbackWarning,
    EmbreeRayCaster,
    NumpyRayCaster,
    closest_points,
    make_ray_caster,
)
from breve.inspection.satellite import make_reference_satellite
from breve.inspection.targets import (
    MeshTarget,
    SatelliteTarget,
    SphereTarget,
    load_target,
    read_mesh_file,
    validate_mesh_arrays,
)

__all__ = [
    "CoverageMap",
    "EmbreeFallbackWarning",
    "EmbreeRayCaster",
    "MeshTarget",
    "NumpyRayCaster",
    "PinholeCamera",
    "SatelliteTarget",
    "SphereTarget",
    "closest_points",
    "load_target",
    "make_ray_caster",
    "make_reference_satellite",
    "read_mesh_file",
    "validate_mesh_arrays",
]
