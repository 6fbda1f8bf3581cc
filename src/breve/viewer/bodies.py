"""The robot as the viewer draws it, and its pose at a logged configuration.

The shipped robot files carry inertials only (no visual meshes), so the viewer draws the same
convex bodies the keep-out distance uses (:func:`breve.inspection.keepout.robot_bodies`): the
bus as its inertia box, each arm link as two capsules (over its inertia cylinder and along the
kinematic chain), the camera as a sphere. What you see is what the keep-out check measures.

Frames: every pose here is world-from-body (``pin.SE3``), the world being the orbit frame the run
logs in (target at the origin) [m]. Quaternions handed to viser are ``wxyz``; Pinocchio's
configuration stores ``xyzw`` (``q[3:7]``).
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
import trimesh

from breve.inspection.keepout import Primitive, mesh_bvh, robot_bodies


@dataclass(frozen=True)
class BodyMesh:
    """One drawn body: its triangle mesh in the body frame and where that frame sits.

    Attributes:
        name: the keep-out body name (``bus``, ``<joint>:link``, ``<joint>:chain``, ``camera``).
        joint: Pinocchio joint index the body is fixed to.
        local: joint-from-body placement (``pin.SE3``).
        vertices: (V, 3) [m] in the body frame; faces: (F, 3) vertex indices.
        primitive: the keep-out primitive it draws.
    """

    name: str
    joint: int
    local: pin.SE3
    vertices: np.ndarray
    faces: np.ndarray
    primitive: Primitive


def _primitive_mesh(p: Primitive) -> trimesh.Trimesh:
    if p.kind == "box":
        return trimesh.creation.box(extents=2.0 * np.asarray(p.half))
    if p.kind == "capsule":   # trimesh's capsule: along z, centred, height = distance between cap centres
        return trimesh.creation.capsule(height=p.length, radius=p.radius, count=[16, 8])
    if p.kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=p.radius)
    raise ValueError(f"unknown primitive kind {p.kind!r}")


def robot_meshes(robot) -> list[BodyMesh]:
    """The drawn bodies of ``robot`` (a :class:`~breve.model.RobotModel`), keep-out order."""
    out = []
    for b in robot_bodies(robot):
        m = _primitive_mesh(b.primitive)
        out.append(BodyMesh(b.name, b.joint, b.primitive.pose, np.asarray(m.vertices, dtype=float),
                            np.asarray(m.faces, dtype=np.int64), b.primitive))
    return out


def wxyz(R: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion ``(w, x, y, z)`` of the rotation matrix ``R`` (3, 3)."""
    x, y, z, w = pin.Quaternion(np.asarray(R, dtype=float)).coeffs()
    return np.array([w, x, y, z])


@dataclass(frozen=True)
class Pose:
    """The robot's drawn poses at one configuration.

    Attributes:
        bodies: world-from-body ``pin.SE3`` per :class:`BodyMesh`, same order.
        camera: world-from-camera ``pin.SE3`` (OpenCV axes: +z optical axis, +x right, +y down).
        bus: world-from-bus-frame ``pin.SE3``.
    """

    bodies: list[pin.SE3]
    camera: pin.SE3
    bus: pin.SE3


class RobotPoser:
    """Forward kinematics of logged configurations into drawn poses.

    Args:
        robot: the run's :class:`~breve.model.RobotModel`.
    """

    def __init__(self, robot):
        self.robot = robot
        self.meshes = robot_meshes(robot)
        self._data = robot.create_data()

    def pose(self, q: np.ndarray) -> Pose:
        """Poses at the configuration ``q`` (nq,) (free-flyer xyz, quaternion xyzw, joints [rad])."""
        model, data = self.robot.model, self._data
        pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
        bodies = [data.oMi[m.joint] * m.local for m in self.meshes]
        return Pose(bodies, data.oMf[self.robot.camera_frame_id].copy(), data.oMf[self.robot.bus_frame_id].copy())


class ClosestPoints:
    """The nearest points between one drawn body and the target surface (for the keep-out line).

    The run logs the keep-out distance and which body was nearest (``keep_out_body``, an index
    into :func:`robot_bodies`), not where; the points are found again here by coal's distance
    query between that body's primitive at its pose and the target's BVH.

    Args:
        target_mesh: the target's ``trimesh.Trimesh`` in world coordinates.
    """

    def __init__(self, target_mesh: trimesh.Trimesh):
        self._bvh = mesh_bvh(target_mesh)
        self._request = coal.DistanceRequest()
        self._result = coal.DistanceResult()

    def between(self, primitive: Primitive, M: pin.SE3) -> tuple[float, np.ndarray, np.ndarray]:
        """(distance [m], (3,) point on the body, (3,) point on the target), world frame, for
        ``primitive`` placed at world-from-body ``M`` (unsigned: the logged value carries the sign)."""
        shape = primitive.shape()   # coal's functor only refers to the shape: keep it alive here
        res = self._result
        res.clear()
        d = coal.distance(shape, coal.Transform3s(M.rotation, M.translation), self._bvh, coal.Transform3s(),
                          self._request, res)
        return float(d), np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
