"""Keep-out: the minimum distance between the robot's bodies and the target mesh, by coal.

The robot is represented by simple, conservative convex primitives derived from its Pinocchio
model (the shipped URDF has inertials only, no collision geometry):

* the bus: the box of the bus joint's inertia (a uniform box with the same principal moments,
  centred on its CoM: the 0.115 m cube of the reference robot, exactly);
* per arm link, two capsules with the radius of the link's inertia cylinder (a solid cylinder
  with the link's axial and transverse moments, as :mod:`breve.model.reference_robot` sized
  them): one over that cylinder (where the link's mass is; the caps add a radius past each end),
  one between consecutive joint origins (the kinematic chain, on which UR-type links are offset
  from their mass: the covered union holds both the joint housings' line and the link tube);
* the camera: a sphere of :data:`CAMERA_RADIUS` at the camera frame.

The target is a coal ``BVHModelOBBRSS`` of the mesh (built once; the target does not move). Each
primitive's distance to it is coal's shape-to-BVH distance (GJK/EPA per triangle: negative when
a primitive crosses the surface). A primitive wholly inside a closed, consistently wound mesh
touches no triangle, so the distance is negated when the body's nearest point is inside (the
nearest triangle's outward normal points away from it and the mesh's ray-parity test agrees).

Per step (:class:`KeepOut`) the exact minimum is found without computing every body: a body's
distance can shrink at most by the largest displacement of its points since its last exact
distance (the largest displacement of a rigid segment or box is at a vertex), so a body whose
bound is above the current minimum cannot be the nearest and is skipped. The value logged is
the exact minimum over all bodies every step; typically one or two coal calls are made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin
import trimesh

from breve._kept import Kept
from breve.carried import Carries
from breve.inspection import _keepout
from breve.model.fingerprint import robot_fingerprint

#: Radius of the camera's sphere at the camera frame [m] (a small inspection camera's housing).
CAMERA_RADIUS = 0.04


@dataclass(frozen=True)
class Primitive:
    """A convex body: ``kind`` ``"sphere"`` (``radius``), ``"capsule"`` (``radius``, ``length``:
    the segment along local z, centred), or ``"box"`` (``half``: (3,) half extents), at ``pose``
    (world-from-body ``pin.SE3``, or relative to its joint in a :class:`RobotBody`)."""

    kind: str
    pose: pin.SE3
    radius: float = 0.0
    length: float = 0.0
    half: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def shape(self):
        if self.kind == "sphere":
            return coal.Sphere(self.radius)
        if self.kind == "capsule":
            return coal.Capsule(self.radius, self.length)
        if self.kind == "box":
            return coal.Box(*(2.0 * np.asarray(self.half)))
        raise ValueError(f"unknown primitive kind {self.kind!r}")

    def vertices(self) -> np.ndarray:
        """(k, 3) points, in the body frame, whose largest displacement bounds any point's."""
        if self.kind == "sphere":
            return np.zeros((1, 3))
        if self.kind == "capsule":
            return np.array([[0.0, 0.0, -self.length / 2], [0.0, 0.0, self.length / 2]])
        h = np.asarray(self.half)
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h


#: The BVHs of the last few meshes this process built one for, by content (a campaign worker's
#: cases share their target's: ~6 ms a build on the reference satellite). coal's distance
#: queries only read a finished BVH.
_BVHS: Kept[coal.BVHModelOBBRSS] = Kept(4)


def mesh_bvh(mesh: trimesh.Trimesh) -> coal.BVHModelOBBRSS:
    """coal BVH of a triangle mesh, in the mesh's coordinates; built once per mesh content in a
    process (trimesh's hash of its vertices and faces, which an edit of either changes)."""
    key = (hash(mesh), np.shape(mesh.vertices), np.shape(mesh.faces))
    return _BVHS.get(key, lambda: _build_bvh(mesh))


def _build_bvh(mesh: trimesh.Trimesh) -> coal.BVHModelOBBRSS:
    V = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    F = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(F), len(V))
    bvh.addVertices(V)
    bvh.addTriangles(F)
    bvh.endModel()
    return bvh


class _Target:
    """A mesh with its BVH, face normals and whether inside-ness can be told (closed, wound)."""

    def __init__(self, mesh: trimesh.Trimesh):
        self.mesh = mesh
        self.bvh = mesh_bvh(mesh)
        self.normals = np.asarray(mesh.face_normals, dtype=np.float64)
        self.closed = bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0)
        # No point inside is farther from the surface than from its bounding box's faces: a body
        # farther than this from the surface is outside (no inside test needed).
        self.max_depth = 0.5 * float(np.min(mesh.extents))
        self.request = coal.DistanceRequest()
        self.request.enable_signed_distance = True
        self.result = coal.DistanceResult()

    def distance(self, compute: coal.ComputeDistance, M: pin.SE3, below: float = math.inf) -> float:
        """The body's signed distance [m] at world pose ``M``; with ``below`` (> 0, and only for a
        body known to be outside the mesh) either that exact distance when it is below ``below``,
        or ``below`` itself, meaning "at least ``below``".

        ``below`` is coal's running minimum preset: the BVH traversal then prunes every node whose
        bound is not below it and keeps only triangles nearer than it, so the triangles it does
        test, their distances and the minimum are those of the full traversal (the same bits,
        checked in the tests) at a fraction of the cost when the body is farther. A body inside a
        closed mesh is why ``below`` needs "outside": its signed distance is minus its distance to
        the surface, which a preset cut at a positive ``below`` would miss.
        """
        res = self.result
        res.clear()
        if below < math.inf:
            res.min_distance = below  # coal's traversal starts from this minimum (see above)
        d = compute(coal.Transform3s(M.rotation, M.translation), _IDENTITY, self.request, res)
        if d >= below:
            return below
        if 0.0 < d <= self.max_depth and self.closed:  # no triangle touched: outside, or wholly inside the volume
            gap = res.getNearestPoint1() - res.getNearestPoint2()
            tri = res.b2 if res.b2 >= 0 else res.b1  # coal may swap the pair (BVH first)
            # the nearest face's normal says "inside" wrongly near edges (a thin shell's rim):
            # then ask the mesh (ray parity) whether the body's nearest point is inside
            if float(gap @ self.normals[tri]) < 0.0 and bool(self.mesh.contains(res.getNearestPoint1()[None])[0]):
                d = -d
        return float(d)


_IDENTITY = coal.Transform3s()


def _as_target(target) -> _Target:
    if isinstance(target, _Target):
        return target
    return _Target(getattr(target, "mesh", target))


def distance(primitives, target) -> tuple[float, int]:
    """Minimum signed distance [m] between world-placed primitives and a mesh, and the index of
    the nearest primitive.

    Args:
        primitives: :class:`Primitive` s with world poses.
        target: a ``trimesh.Trimesh`` (or anything with a ``mesh``), in world coordinates.

    Returns:
        ``(d, i)``: ``d`` > 0 clear of the surface, <= 0 crossing it or inside a closed mesh.
    """
    tgt = _as_target(target)
    best, arg = math.inf, -1
    for i, p in enumerate(primitives):
        shape = p.shape()  # coal's functor holds a reference only: keep the shape alive
        d = tgt.distance(coal.ComputeDistance(shape, tgt.bvh), p.pose)
        if d < best:
            best, arg = d, i
    return best, arg


@dataclass(frozen=True)
class RobotBody:
    """A primitive fixed to a Pinocchio joint (``primitive.pose``: joint-from-body)."""

    name: str
    joint: int
    primitive: Primitive


def _z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit ``axis``."""
    z = axis / np.linalg.norm(axis)
    x = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _inertia_cylinder(inertia: pin.Inertia) -> tuple[float, float, np.ndarray]:
    """(radius, length, axis) of the solid cylinder with this inertia's mass and moments."""
    m = inertia.mass
    w, U = np.linalg.eigh(inertia.inertia)
    # the axial moment is the one apart from the other two
    k = 0 if abs(w[0] - w[1]) >= abs(w[1] - w[2]) else 2
    others = [w[j] for j in range(3) if j != k]
    r = math.sqrt(2.0 * w[k] / m)
    length = math.sqrt(max(0.0, 12.0 * float(np.mean(others)) / m - 3.0 * r * r))
    return r, length, U[:, k]


def _inertia_box(inertia: pin.Inertia) -> np.ndarray:
    """(3,) half extents of the uniform box with this inertia's mass and moments (its axes)."""
    m, (Ix, Iy, Iz) = inertia.mass, np.diag(inertia.inertia)
    sq = 6.0 / m * np.array([Iy + Iz - Ix, Ix + Iz - Iy, Ix + Iy - Iz])
    return np.sqrt(np.maximum(sq, 0.0)) / 2.0


def _segment_capsule(a: np.ndarray, b: np.ndarray, radius: float) -> Primitive:
    d = b - a
    L = float(np.linalg.norm(d))
    if L < 1e-9:
        return Primitive("sphere", pin.SE3(np.eye(3), a), radius=radius)
    return Primitive("capsule", pin.SE3(_z_to(d), (a + b) / 2.0), radius=radius, length=L)


#: :func:`robot_bodies` by the robot's fingerprint, the last few in this process (a run builds
#: them two or three times: the preflight's reach, the keep-out, the estimate's keep-out).
_BODIES: Kept[tuple] = Kept(4)


def robot_bodies(robot) -> list[RobotBody]:
    """The robot's keep-out bodies (see the module docstring), each fixed to its joint (frozen
    values, shared between the calls on one robot)."""
    return list(_BODIES.get(robot_fingerprint(robot), lambda: tuple(_robot_bodies(robot))))


def _robot_bodies(robot) -> list[RobotBody]:
    model = robot.model
    bodies: list[RobotBody] = []
    bus_joint = model.frames[robot.bus_frame_id].parentJoint
    Y = model.inertias[bus_joint]
    half = _inertia_box(Y)
    bodies.append(RobotBody("bus", bus_joint, Primitive("box", pin.SE3(np.eye(3), Y.lever.copy()),
                                                        half=tuple(float(h) for h in half))))
    arm = [j for j in range(1, model.njoints) if j != bus_joint]
    cam = model.frames[robot.camera_frame_id]
    for n, j in enumerate(arm):
        Y = model.inertias[j]
        name = model.names[j]
        r, L, axis = _inertia_cylinder(Y)
        R = _z_to(axis)
        bodies.append(RobotBody(f"{name}:link", j, Primitive("capsule", pin.SE3(R, Y.lever.copy()), radius=r, length=L)))
        if n + 1 < len(arm):  # segment to the next joint's origin, in this joint's frame
            b = model.jointPlacements[arm[n + 1]].translation
        else:  # the last link: to the camera frame
            b = cam.placement.translation if cam.parentJoint == j else np.zeros(3)
        bodies.append(RobotBody(f"{name}:chain", j, _segment_capsule(np.zeros(3), np.array(b, dtype=float), r)))
    bodies.append(RobotBody("camera", cam.parentJoint,
                            Primitive("sphere", pin.SE3(cam.placement), radius=CAMERA_RADIUS)))
    return bodies


def robot_reach(robot, q: np.ndarray) -> tuple[float, str]:
    """How far the robot's keep-out bodies (:func:`robot_bodies`) reach from its system CoM at the
    configuration ``q`` (nq,): ``(reach [m], the farthest body's name)``. Every point of the robot
    lies within ``reach`` of the CoM, so a CoM ``d`` from the target keeps the robot ``d - reach``
    from it (:func:`ball_distances`)."""
    data = robot.create_data()
    com = pin.centerOfMass(robot.model, data, q)  # also places data.oMi
    best, name = 0.0, ""
    for body in robot_bodies(robot):
        M = data.oMi[body.joint] * body.primitive.pose
        V = body.primitive.vertices() @ M.rotation.T + M.translation
        r = float(np.max(np.linalg.norm(V - com, axis=1))) + body.primitive.radius
        if r > best:
            best, name = r, body.name
    return best, name


def ball_distances(target, centres_W: np.ndarray, radius: float) -> np.ndarray:
    """(N,) signed distance [m] from the target to a ball of ``radius`` [m] at each of
    ``centres_W`` (N, 3): the surface's distance from each centre minus the radius, by coal
    (negative where the ball crosses the surface). ``target``: a mesh target, its mesh, or a
    :class:`KeepOut`'s target."""
    tgt = _as_target(target)
    shape = coal.Sphere(float(radius))
    compute = coal.ComputeDistance(shape, tgt.bvh)
    R = np.eye(3)
    return np.array([tgt.distance(compute, pin.SE3(R, np.asarray(c, dtype=float))) for c in centres_W])


def nearest_ball(target, centres_W: np.ndarray, radius: float, coarse: int = 32) -> tuple[float, int, int]:
    """The least of :func:`ball_distances` over a sequence of centres (a sampled path), and where,
    with fewer and cheaper coal calls: ``(d, i, calls)``, ``d`` [m] the least signed distance,
    ``i`` its centre's index (the first on a tie), ``calls`` how many centres were computed.

    Branch and bound on the distance's 1-Lipschitz continuity in the centre:

    1. every ``coarse``-th centre (and the last) in full;
    2. every other centre ``c`` is at least ``max(d_a - |c - a|, d_b - |c - b|)`` from the surface,
       ``a`` and ``b`` the computed centres either side; the centres are visited in the order of
       that bound and the search stops at the first whose bound, less :data:`BOUND_SLACK`
       (coal's own error), is above the least found: none after it can be the least;
    3. a visited centre inside the clear ball of a computed neighbour (``|c - a| < d_a + radius``,
       ``d_a > 0``) is outside the target, so coal's traversal is cut just above the least
       (:meth:`_Target.distance`'s ``below``): only whether it is below matters.

    The cut keeps coal's bits, so ``d`` and ``i`` are those of the full sequence bit for bit
    (tested)."""
    tgt = _as_target(target)
    shape = coal.Sphere(float(radius))
    compute = coal.ComputeDistance(shape, tgt.bvh)
    R = np.eye(3)
    C = np.asarray(centres_W, dtype=float)
    n = len(C)
    if n == 0:
        raise ValueError("nearest_ball needs at least one centre")
    knots = np.unique(np.r_[np.arange(0, n, max(1, int(coarse))), n - 1])
    d_knot = np.array([tgt.distance(compute, pin.SE3(R, C[k])) for k in knots])
    calls = len(knots)
    j = int(np.argmin(d_knot))
    best, arg = float(d_knot[j]), int(knots[j])
    # each centre's bound from the knots either side of it
    right = np.searchsorted(knots, np.arange(n))          # first knot >= i
    left = np.maximum(right - 1, 0)
    right = np.minimum(right, len(knots) - 1)
    ia, ib = knots[left], knots[right]
    ga = np.linalg.norm(C - C[ia], axis=1)
    gb = np.linalg.norm(C - C[ib], axis=1)
    bound = np.maximum(d_knot[left] - ga, d_knot[right] - gb)
    outside = ((d_knot[left] > 0.0) & (ga < d_knot[left] + radius)) | ((d_knot[right] > 0.0) & (gb < d_knot[right] + radius))
    is_knot = np.zeros(n, dtype=bool)
    is_knot[knots] = True
    for i in np.argsort(bound, kind="stable"):
        if bound[i] - BOUND_SLACK > best:
            break
        if is_knot[i]:
            continue
        # just above the least: a tie at a lower index is returned exactly, and wins
        cut = math.nextafter(best, math.inf) if outside[i] else math.inf
        d = tgt.distance(compute, pin.SE3(R, C[i]), below=cut)
        calls += 1
        if d < best or (d == best and i < arg):
            best, arg = d, int(i)
    return best, arg, calls


@dataclass
class KeepOutResult:
    distance: float  # [m], min over bodies
    body: int        # index into KeepOut.names
    n_exact: int     # coal calls made this step
    n_cut: int = 0   # of which answered "not below the running minimum" only (KeepOut.update)


#: Slack [m] subtracted from every pruning bound: it covers coal's own error, which the bounds'
#: geometry does not see (its GJK stops at a relative gap of ``gjk_tolerance`` = 1e-6, 2e-6 m at
#: the reference mission's 2 m), 50 times over; the gaps the bounds separate are millimetres.
BOUND_SLACK = 1e-4


@dataclass
class KeepOut(Carries):
    """Per-step minimum distance of a robot's bodies to a target mesh (exact, pruned).

    ``update(data)`` after the step's forward kinematics (``data.oMi`` at ``q``). The value is
    the minimum of every body's coal distance, bit for bit :meth:`brute`'s (the lowest index on a
    tie), with far fewer and cheaper coal calls:

    * **Bound.** Each body keeps a floor ``f_i`` of its signed distance at the world pose it had
      when last computed: its distance, or a level it was shown not to be below. The distance is
      1-Lipschitz in the body's displacement, and the largest displacement of a rigid box or
      segment (a capsule's or sphere's core: their distance is the core's minus the radius) is at
      a vertex, so at the new pose ``d_i >= f_i - delta_i - BOUND_SLACK`` (eq. 1), ``delta_i`` the
      largest displacement of body ``i``'s vertices, placed from ``data.oMi``: the displacement
      itself, not a bound of it from ``q``. A body whose bound is not below the running minimum
      ``m`` is skipped.
    * **Cut calls.** The body with the lowest last distance is computed first, in full; every
      later one with coal's traversal cut at a level ``c >= m`` (:meth:`_Target.distance`'s
      ``below``), which returns the body's distance when it is below ``c`` and otherwise only "not
      below ``c``" (then ``f_i = c``) for a fraction of a full call. ``c = m`` for a body last
      within ``near_margin`` of ``m`` (it is visited at every update anyway: only certify it),
      ``m + cut_margin`` for a farther one (its floor then lasts a few updates). A body whose
      bound is not positive (it may be inside the mesh) is always computed in full.
    """

    CARRIED = ("_floor", "_last", "_W")   # each body's distance bound and last exact distance (the visit order)

    robot: object
    target: object
    bodies: list[RobotBody] = field(default=None)
    near_margin: float = 0.01  # [m] cut a body last this near the minimum at the minimum (class doc)
    cut_margin: float = 0.1    # [m] and a farther one this far above it

    def __post_init__(self):
        self.bodies = self.bodies if self.bodies is not None else robot_bodies(self.robot)
        self._tgt = _as_target(self.target)
        self.names = [b.name for b in self.bodies]
        self._shapes = [b.primitive.shape() for b in self.bodies]  # coal's functors only refer to them
        self._compute = [coal.ComputeDistance(s, self._tgt.bvh) for s in self._shapes]
        self._joints = [b.joint for b in self.bodies]
        self._local = [b.primitive.pose for b in self.bodies]
        # every body's bound vertices in its joint's frame, stacked: body i owns rows
        # _starts[i]:_starts[i + 1], placed by joint _uj[_vj[row]]
        self._uj = sorted(set(self._joints))
        verts, vj, starts = [], [], []
        for b in self.bodies:
            starts.append(sum(len(v) for v in verts))
            v = b.primitive.vertices() @ b.primitive.pose.rotation.T + b.primitive.pose.translation
            verts.append(v)
            vj += [self._uj.index(b.joint)] * len(v)
        self._V = np.concatenate(verts)       # (K, 3) [m], joint frames
        self._vj = np.array(vj, dtype=int)    # (K,)
        self._starts = np.array(starts, dtype=int)
        ends = list(starts[1:]) + [len(self._V)]
        self._rows = [slice(a, b) for a, b in zip(starts, ends)]
        self._floor = np.full(len(self.bodies), -np.inf)  # f_i [m]: every body is computed on the first call
        self._last = np.full(len(self.bodies), np.inf)  # [m] each body's last exact distance (visit order)
        self._W = np.zeros_like(self._V)      # (K, 3) [m] vertices in the world where f_i holds

    def exact(self, i: int, data) -> float:
        """Body ``i``'s signed distance [m] at ``data.oMi``."""
        return self._tgt.distance(self._compute[i], data.oMi[self._joints[i]] * self._local[i])

    def _placed(self, data) -> tuple[np.ndarray, np.ndarray]:
        """``(W (K, 3) [m], bound (n,) [m])``: every body's bound vertices in the world at
        ``data.oMi`` and each body's lower bound from its floor (eq. 1; compiled,
        :func:`breve.inspection._keepout.vertex_bounds`)."""
        H = np.array([data.oMi[j].homogeneous for j in self._uj])  # (J, 4, 4) world-from-joint
        return _keepout.vertex_bounds(H, self._V, self._vj, self._W, self._floor, self._starts, BOUND_SLACK)

    def bound(self, data) -> np.ndarray:
        """(n,) lower bound [m] of each body's signed distance at ``data.oMi`` (from its floor)."""
        return self._placed(data)[1]

    def update(self, data) -> KeepOutResult:
        """The minimum over bodies placed at ``data.oMi``, with the coal calls it took.

        Args:
            data: the robot's ``pinocchio.Data`` with its joint placements ``oMi`` at the
                configuration to check (nothing here places them: call after the forward
                kinematics of that configuration, as the loop does after its dynamics pass).
        """
        W, bound = self._placed(data)
        bound = bound.tolist()
        oMi, tgt, last, floor, Wl = data.oMi, self._tgt, self._last, self._floor, self._W
        best, arg, n, n_cut = math.inf, -1, 0, 0
        for i in np.argsort(last, kind="stable").tolist():  # likeliest nearest first (the full call)
            b = bound[i]
            if b > best or (b == best and i > arg):
                continue
            if b <= 0.0 or best == math.inf:  # may be inside, or nothing to cut at: in full
                below = math.inf
            elif last[i] - best < self.near_margin:
                # only certify "not below m"; a lower index must also show a tie with m (brute's argmin)
                below = best if i > arg else math.nextafter(best, math.inf)
            else:
                below = best + self.cut_margin
            d = tgt.distance(self._compute[i], oMi[self._joints[i]] * self._local[i], below)
            n += 1
            s = self._rows[i]
            Wl[s] = W[s]
            floor[i] = d  # its distance, or the level it is not below (d == below)
            if d < below:
                last[i] = d
            else:
                n_cut += 1
            if d < best or (d == best and i < arg):
                best, arg = d, i
        return KeepOutResult(best, arg, n, n_cut)

    def brute(self, data) -> KeepOutResult:
        """Every body's exact distance (no pruning): the reference of :meth:`update`."""
        d = [self.exact(i, data) for i in range(len(self.bodies))]
        i = int(np.argmin(d))
        return KeepOutResult(float(d[i]), i, len(d))

    def world_primitives(self, data) -> list[Primitive]:
        """The bodies placed in the world at ``data.oMi`` (for :func:`distance`)."""
        return [Primitive(b.primitive.kind, data.oMi[b.joint] * b.primitive.pose, b.primitive.radius,
                          b.primitive.length, b.primitive.half) for b in self.bodies]
