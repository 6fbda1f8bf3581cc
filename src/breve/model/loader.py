"""Loading a free-flying robot from a shipped name or any URDF/MJCF file.

The result is an immutable :class:`RobotModel` (Pinocchio's ``Model`` plus the frames breve
needs); per-run scratch space is a ``pinocchio.Data`` made by :meth:`RobotModel.create_data`
(Pinocchio's Model/Data split).

Conventions (Pinocchio's free-flyer):
    q = [p_WB (3), quat_WB (4, x y z w), theta (n)]    configuration, nq = 7 + n
    v = [v_B (3), omega_B (3), theta_dot (n)]          base twist in the bus (LOCAL) frame, nv = 6 + n
Gravity is set to zero.
"""

from __future__ import annotations

import dataclasses

import difflib
import json
import math
import site
import sys
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from breve.errors import ModelError
from breve.model.reference_robot import ROBOTS_DIR

#: Arm size the dynamics support today. A redundant arm (n > 6) needs null-space rows in
#: Gamma and a live posture term; both are planned, so the limit is checked in one place.
SUPPORTED_ARM_DOF = (6, 7)  # n = 7: one null-space velocity (breve.dynamics.circumcentroidal)


@dataclass(frozen=True)
class BusBox:
    """A uniform box bus added to the root body of a fixed-base arm description.

    The ``bus`` frame is added at the box centre. With ``mount="top"`` the arm's root link frame
    sits at the centre of the bus's +z face, arm base z along bus z; with ``mount="side"`` it sits
    at the centre of the bus's +x face, arm base z along bus +x (as the reference robot: the
    pointing axis, bus z, is then across the arm's base axis, which a UR-type arm needs to put
    its camera on that axis).

    Attributes:
        mass: [kg].
        size: (3,) edge lengths along bus x, y, z [m].
        mount: ``"top"`` or ``"side"``.
    """

    mass: float
    size: tuple[float, float, float]
    mount: str = "top"
    #: (3,) where on the mount face the arm's root sits, from the face's centre, bus axes [m]
    #: (in the face's plane: its normal component must be 0). An arm whose camera would
    #: otherwise sit on its own first joint's axis (the Unitree Z1 on the top face: a singular
    #: start) is mounted off centre.
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.mount not in ("top", "side"):
            raise ModelError(f"BusBox.mount must be 'top' or 'side', got {self.mount!r}")
        from breve.spec.schema import mount_offset_problem

        problem = mount_offset_problem(self.mount, self.size, self.offset)
        if problem:
            raise ModelError(f"BusBox: {problem}")

    def mount_placement(self) -> pin.SE3:
        """Placement of the arm's root link frame in the bus frame (centre of the mount face)."""
        a, _, c = self.size
        off = np.asarray(self.offset, dtype=float)
        if self.mount == "top":
            return pin.SE3(np.eye(3), np.array([0.0, 0.0, c / 2.0]) + off)
        R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # Ry(pi/2): arm z = bus x
        return pin.SE3(R, np.array([a / 2.0, 0.0, 0.0]) + off)

    def inertia(self) -> pin.Inertia:
        """Box inertia about its centre, in the bus frame [kg, m, kg m^2]."""
        a, b, c = self.size
        return pin.Inertia(self.mass, np.zeros(3), self.mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b]))


def _mount_on_bus(model: pin.Model, bus: BusBox) -> None:
    """Re-express everything on the free-flyer body in the bus frame and add the box (in place).

    The free-flyer body frame becomes the bus frame (box centre, bus axes): the bus rate
    ``omega_B = v[3:6]`` is then expressed in the bus's own axes, as the controller assumes.
    """
    M = bus.mount_placement()
    model.inertias[1] = M.act(model.inertias[1])
    for j in range(2, model.njoints):
        if model.parents[j] == 1:
            model.jointPlacements[j] = M * model.jointPlacements[j]
    for i in range(len(model.frames)):
        f = model.frames[i]
        if f.parentJoint == 1 and f.type != pin.FrameType.JOINT:
            f.placement = M * f.placement
            model.frames[i] = f
    model.appendBodyToJoint(1, bus.inertia(), pin.SE3.Identity())
    joint_frame = next(i for i, f in enumerate(model.frames) if f.parentJoint == 1 and f.type == pin.FrameType.JOINT)
    model.addFrame(pin.Frame("bus", 1, joint_frame, pin.SE3.Identity(), pin.FrameType.OP_FRAME))


#: Relative tolerance of "the file's moments are this cylinder's" (:class:`CylinderFix`): the
#: xacro that wrote example-robot-data's UR files uses 0.0833333 for 1/12, 4.0e-7 relative.
CYLINDER_FIX_RTOL = 1e-6


def _cylinder_moments(mass: float, radius: float, length: float) -> np.ndarray:
    """(3, 3) inertia [kg m^2] of a solid cylinder along z about its centre."""
    t = mass * (3.0 * radius * radius + length * length) / 12.0
    return np.diag([t, t, mass * radius * radius / 2.0])


@dataclass(frozen=True)
class CylinderFix:
    """A link inertia a third-party file gets wrong, corrected when the named robot is loaded.

    The file's inertial of the body of joint ``joint`` is a solid cylinder along its link's z
    (centred on the joint origin) of radius ``file_radius`` and length ``length``; it is replaced
    by the cylinder of the same mass, centre and length with radius ``radius``. Only a body whose
    moments are the file's cylinder to :data:`CYLINDER_FIX_RTOL` is changed: a file corrected
    upstream is left as it is.
    """

    joint: str
    file_radius: float
    radius: float
    length: float

    def apply(self, model: pin.Model) -> bool:
        """Correct ``model`` in place; True if the body had the file's cylinder (and was corrected)."""
        if not model.existJointName(self.joint):
            return False
        j = model.getJointId(self.joint)
        Y = model.inertias[j]
        wrong = _cylinder_moments(Y.mass, self.file_radius, self.length)
        if np.linalg.norm(Y.lever) > 1e-12 or not np.allclose(Y.inertia, wrong, rtol=CYLINDER_FIX_RTOL, atol=0.0):
            return False
        model.inertias[j] = pin.Inertia(Y.mass, Y.lever.copy(), _cylinder_moments(Y.mass, self.radius, self.length))
        return True


@dataclass(frozen=True)
class RobotSpec:
    """How to build a named robot: its file, frames, optional bus and nominal arm angles, and
    corrections of the file's inertias (:class:`CylinderFix`)."""

    path: Path
    bus_frame: str
    ee_frame: str
    camera_frame: str
    nominal_arm: tuple[float, ...] | None = None
    bus: BusBox | None = None
    description: str = ""
    inertia_fixes: tuple[CylinderFix, ...] = ()


@dataclass(frozen=True, eq=False)
class RobotModel:
    """An immutable free-flying robot: Pinocchio model, resolved frames and limits.

    Attributes:
        name: shipped name or file stem.
        source: the URDF/MJCF file it was built from.
        model: the ``pinocchio.Model`` (free-flyer root, zero gravity). Do not mutate.
        bus_frame, ee_frame, camera_frame: frame names.
        bus_frame_id, ee_frame_id, camera_frame_id: Pinocchio frame indices.
        n_arm: number of arm joints n (nv = 6 + n).
        mass: total mass [kg].
        q_nominal: (nq,) nominal configuration (bus at the origin, identity attitude).
        effort_limit: (n,) joint torque limits [N m] (inf where the file gives none).
        velocity_limit: (n,) joint speed limits [rad/s] (inf where the file gives none).
        lower_limit, upper_limit: (n,) joint position limits [rad].
    """

    name: str
    source: Path
    model: pin.Model
    bus_frame: str
    ee_frame: str
    camera_frame: str
    bus_frame_id: int
    ee_frame_id: int
    camera_frame_id: int
    n_arm: int
    mass: float
    q_nominal: np.ndarray
    effort_limit: np.ndarray
    velocity_limit: np.ndarray
    lower_limit: np.ndarray
    upper_limit: np.ndarray
    description: str = ""
    _arm_joint_names: tuple[str, ...] = field(default=(), repr=False)

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        return self._arm_joint_names

    def create_data(self) -> pin.Data:
        """Fresh per-run Pinocchio scratch data for this model."""
        return self.model.createData()

    def summary(self) -> str:
        """A human-readable multi-line description."""
        lines = [
            f"robot {self.name}  ({self.source.name})",
            f"  {self.description}" if self.description else None,
            f"  nq = {self.nq}, nv = {self.nv}, arm joints n = {self.n_arm}",
            f"  total mass = {self.mass:.4f} kg",
            f"  frames: bus '{self.bus_frame}', end effector '{self.ee_frame}', camera '{self.camera_frame}'",
            "  joint                effort [N m]  speed [rad/s]  range [rad]",
        ]
        for i, name in enumerate(self.arm_joint_names):
            lines.append(
                f"  {name:<20} {self.effort_limit[i]:>12.4g}  {self.velocity_limit[i]:>13.4g}"
                f"  [{self.lower_limit[i]:.3f}, {self.upper_limit[i]:.3f}]"
            )
        return "\n".join(line for line in lines if line is not None)


def _example_robot_data_dir() -> Path | None:
    """The ``robots`` folder of the ``example-robot-data`` package, if installed."""
    roots = list(sys.path)
    try:
        roots += site.getsitepackages()
    except AttributeError:  # pragma: no cover - virtualenvs without site.getsitepackages
        pass
    for root in roots:
        candidate = Path(root) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if candidate.is_dir():
            return candidate
    return None


def _from_erd(name: str, relpath: str, ee_frame: str, bus: BusBox, nominal: tuple[float, ...], text: str,
              fixes: tuple[CylinderFix, ...] = ()):
    """Factory of an example-robot-data arm (``relpath`` under its ``robots`` folder) on a bus."""

    def make() -> RobotSpec:
        erd = _example_robot_data_dir()
        if erd is None:
            raise ModelError(
                f"robot '{name}' needs the example-robot-data package: "
                "pip install 'breve[robots]' (or pip install example-robot-data)"
            )
        return RobotSpec(
            path=erd / relpath,
            bus_frame="bus",
            ee_frame=ee_frame,
            camera_frame=ee_frame,
            nominal_arm=nominal,
            bus=bus,
            description=text,
            inertia_fixes=fixes,
        )

    return make


def _ur_from_erd(model: str, bus: BusBox, nominal: tuple[float, ...], text: str,
                 fixes: tuple[CylinderFix, ...] = ()):
    return _from_erd(f"{model}_box", f"ur_description/urdf/{model}_robot.urdf", "tool0", bus, nominal, text, fixes)


def _shipped(name: str):
    """Factory of a generated robot from its ``robots/<name>.json`` (file, frames, nominal arm)."""

    def make() -> RobotSpec:
        meta = json.loads((ROBOTS_DIR / f"{name}.json").read_text())
        return RobotSpec(
            path=ROBOTS_DIR / meta["file"],
            bus_frame=meta["frames"]["bus"],
            ee_frame=meta["frames"]["ee"],
            camera_frame=meta["frames"]["camera"],
            nominal_arm=tuple(meta["nominal_arm"]),
            description=meta["description"],
        )

    return make


_UR_NOMINAL = (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)
#: example-robot-data's UR5 (ur_description's pre-2019 ur5.urdf.xacro) gives its three wrist links
#: the inertia of a 0.6 m-radius, 0.12 m cylinder (ixx 0.1112, izz 0.2194 kg m^2 for 1.219 kg): a
#: decimal slip for 0.06 m, the radius of every other UR5 link in the same file (its UR3 and UR10
#: use 0.075 m throughout). Upstream's later files (after ros-industrial/universal_robot #426, "wrist
#: dimensions of ur5 were completely off") give the 1.219 kg wrist_1/2 ixx 0.0025599, izz 0.0021942
#: kg m^2: the 0.06 m cylinder's. A 1.2 m-wide wrist is 43 (ixx) to 100 (izz) times the rotational
#: inertia and, to the keep-out monitor (which sizes a link from its inertia), a 0.6 m capsule
#: around the camera: the reference mission's keep-out gate failed at 0.1286 m for it.
_UR5_WRIST_FIX = tuple(CylinderFix(f"wrist_{k}_joint", file_radius=0.6, radius=0.06, length=0.12) for k in (1, 2, 3))
#: xArm7 nominal arm: camera 0.275 m from the system CoM along bus z, the best-conditioned of 400
#: IK starts inside the joint limits (s_min_J 0.159); the mission refines it for its own standoff.
_XARM7_NOMINAL = (1.5635, -1.5002, 2.4648, 0.7226, -2.1181, 1.1495, -2.2415)

#: Named robots. Values are factories so that optional packages are only needed on use.
NAMED_ROBOTS = {
    "ur3_box": _shipped("ur3_box"),
    "ur3_7_box": _shipped("ur3_7_box"),
    "ur5_box": _ur_from_erd(
        "ur5", BusBox(20.0, (0.3, 0.3, 0.3), mount="side"), _UR_NOMINAL,
        "UR5 (example-robot-data; wrist inertias corrected to 0.06 m-radius cylinders) on the +x "
        "face of a 20 kg, 0.3 m cube bus",
        _UR5_WRIST_FIX,
    ),
    "xarm7_box": _from_erd(
        "xarm7_box", "xarm_description/urdf/xarm7.urdf", "link_eef",
        BusBox(20.0, (0.3, 0.3, 0.3), mount="side"), _XARM7_NOMINAL,
        "xArm7 (example-robot-data, 7-DoF, 11.3 kg) on the +x face of a 20 kg, 0.3 m cube bus",
    ),
    "ur10_box": _ur_from_erd(
        "ur10", BusBox(40.0, (0.4, 0.4, 0.4), mount="side"), _UR_NOMINAL,
        "UR10 (example-robot-data) on the +x face of a 40 kg, 0.4 m cube bus",
    ),
}


def _parse_xml(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        line, col = exc.position
        raise ModelError(f"{path}:{line}:{col}: malformed XML ({exc.msg if hasattr(exc, 'msg') else exc})") from None


def _float(text: str, key: str, path: Path, where: str) -> float:
    """One number from an XML attribute; a ModelError naming the attribute if it is not one."""
    try:
        return float(text)
    except ValueError:
        raise ModelError(f"{where}: '{key}' is not a number: {text!r}", str(path)) from None


def _floats(text: str | None, key: str, path: Path, where: str) -> np.ndarray:
    try:
        return np.array([float(x) for x in (text or "").split()])
    except ValueError:
        raise ModelError(f"{where}: '{key}' is not a list of numbers: {text!r}", str(path)) from None


#: Relative slack of the triangle inequality on principal moments (``I_1 + I_2 >= I_3``): the
#: round-off of a tensor written to five significant digits (each moment within 5e-5 of its value,
#: so the sum within 1e-4 of the largest at the bound). The shipped robots' closest link is 1.3 %
#: inside it (ur5_box's wrist).
TRIANGLE_RTOL = 1e-4


def _check_inertia(mass: float, I: np.ndarray, path: Path, where: str) -> None:
    """Validate one declared inertial.

    A zero mass with a zero tensor is a massless marker link (common in ROS descriptions: its
    inertial merges into the parent as nothing) and is accepted; whether every *moving* body
    still has mass is checked on the assembled mass matrix.
    """
    if not math.isfinite(mass) or mass < 0.0:
        raise ModelError(
            f"{where} has negative or non-finite mass {mass}; a body's mass must be > 0 "
            "(or 0 with a zero inertia tensor for a massless marker link)",
            str(path),
        )
    if not np.all(np.isfinite(I)):
        raise ModelError(f"{where} has a non-finite inertia tensor", str(path))
    if mass == 0.0:
        if np.any(I != 0.0):
            raise ModelError(
                f"{where} has zero mass but a non-zero inertia tensor; give it a positive mass "
                "or make the link massless (zero mass and inertia)",
                str(path),
            )
        return
    eig = np.linalg.eigvalsh(0.5 * (I + I.T))
    if eig[0] <= 0.0:
        raise ModelError(
            f"{where} has an inertia tensor that is not positive definite "
            f"(eigenvalues {np.array2string(eig, precision=4)} kg m^2)",
            str(path),
        )
    # Each principal moment is an integral of m (r^2 - x_i^2): no mass distribution has one larger
    # than the sum of the other two (equal: a flat body). Past that the file is wrong (a typo, a
    # moment in other units), and the dynamics would be those of no physical body.
    if eig[0] + eig[1] < eig[2] * (1.0 - TRIANGLE_RTOL):
        raise ModelError(
            f"{where} has principal moments of inertia {np.array2string(eig, precision=4)} kg m^2 that break "
            f"the triangle inequality: the largest, {eig[2]:.4g}, exceeds the sum of the other two, "
            f"{eig[0] + eig[1]:.4g}, which no body can (at most equal, for a flat one); check the link's "
            "ixx, iyy, izz (and their units)",
            str(path),
        )


def _validate_urdf(root: ET.Element, path: Path) -> bool:
    """Check inertials and the root joint. Returns True when the file has a floating root."""
    if root.tag != "robot":
        raise ModelError(f"not a URDF: the root element is <{root.tag}>, expected <robot>", str(path))
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"link '{link.get('name')}'"
        mass_el = inertial.find("mass")
        mass = _float(mass_el.get("value", "nan"), "mass", path, where) if mass_el is not None else float("nan")
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            raise ModelError(f"{where}: <inertial> has no <inertia> element", str(path))
        g = {k: _float(inertia_el.get(k, "0"), k, path, where) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        I = np.array(
            [[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]], [g["ixz"], g["iyz"], g["izz"]]]
        )
        _check_inertia(mass, I, path, where)
    children = {j.find("child").get("link") for j in root.iter("joint") if j.find("child") is not None}
    roots = [link.get("name") for link in root.iter("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise ModelError(f"the URDF must have exactly one root link, found {roots}", str(path))
    root_joints = [
        j for j in root.iter("joint") if j.find("parent") is not None and j.find("parent").get("link") == roots[0]
    ]
    floating = [j for j in root_joints if j.get("type") == "floating"]
    if floating:
        if len(root_joints) != 1:
            raise ModelError(
                f"root link '{roots[0]}' has a floating joint and {len(root_joints) - 1} other joint(s); "
                "the root must carry a single free joint or none",
                str(path),
            )
        return True
    massless_root = all(link.find("inertial") is None for link in root.iter("link") if link.get("name") == roots[0])
    if massless_root and any(j.get("type") not in ("fixed",) for j in root_joints):
        bad = [f"{j.get('name')} ({j.get('type')})" for j in root_joints if j.get("type") != "fixed"]
        raise ModelError(
            f"the massless root link '{roots[0]}' is attached by {', '.join(bad)}: a root joint must be "
            "absent (breve adds the free flyer) or a single floating joint",
            str(path),
        )
    return False


def _validate_mjcf(root: ET.Element, path: Path) -> bool:
    """Check inertials and the root joint. Returns True when the root body has a free joint."""
    if root.tag != "mujoco":
        raise ModelError(f"not an MJCF: the root element is <{root.tag}>, expected <mujoco>", str(path))
    for body in root.iter("body"):
        inertial = body.find("inertial")
        if inertial is None:
            continue
        where = f"body '{body.get('name')}'"
        mass = _float(inertial.get("mass", "nan"), "mass", path, where)
        if inertial.get("fullinertia") is not None:
            f = _floats(inertial.get("fullinertia"), "fullinertia", path, where)
            if f.size != 6:
                raise ModelError(f"{where}: fullinertia needs 6 numbers, got {f.size}", str(path))
            I = np.array([[f[0], f[3], f[4]], [f[3], f[1], f[5]], [f[4], f[5], f[2]]])
        elif inertial.get("diaginertia") is not None:
            d = _floats(inertial.get("diaginertia"), "diaginertia", path, where)
            if d.size != 3:
                raise ModelError(f"{where}: diaginertia needs 3 numbers, got {d.size}", str(path))
            I = np.diag(d)
        else:
            raise ModelError(f"{where}: <inertial> needs fullinertia or diaginertia", str(path))
        _check_inertia(mass, I, path, where)
    worldbody = root.find("worldbody")
    bodies = [] if worldbody is None else worldbody.findall("body")
    if len(bodies) != 1:
        raise ModelError(f"the MJCF worldbody must hold exactly one root body, found {len(bodies)}", str(path))
    joints = bodies[0].findall("joint") + bodies[0].findall("freejoint")
    free = [j for j in joints if j.tag == "freejoint" or j.get("type") == "free"]
    if joints and not (len(joints) == 1 and free):
        kinds = [j.tag if j.tag == "freejoint" else f"joint type={j.get('type', 'hinge')}" for j in joints]
        raise ModelError(
            f"root body '{bodies[0].get('name')}' has {', '.join(kinds)}: a root joint must be absent "
            "(breve adds the free flyer) or a single free joint",
            str(path),
        )
    return bool(free)


#: Prefix of the MJCF ``<custom><numeric>`` elements that carry joint speed limits. MJCF has no
#: speed limit of its own (MuJoCo models none and Pinocchio's MJCF parser leaves them infinite), so
#: a URDF's ``<limit velocity=...>`` would be lost in the MJCF twin; breve writes and reads
#: ``<numeric name="velocity_limit/JOINT" data="RAD_PER_S"/>``, which MuJoCo accepts and ignores.
MJCF_SPEED_LIMIT_PREFIX = "velocity_limit/"


def _apply_mjcf_speed_limits(model: pin.Model, root: ET.Element, path: Path) -> None:
    """Set ``model.velocityLimit`` from the MJCF's ``velocity_limit/JOINT`` custom numerics."""
    limits = model.velocityLimit.copy()
    for numeric in root.iterfind("custom/numeric"):
        name = numeric.get("name", "")
        if not name.startswith(MJCF_SPEED_LIMIT_PREFIX):
            continue
        joint = name[len(MJCF_SPEED_LIMIT_PREFIX):]
        where = f"<numeric name='{name}'>"
        if not model.existJointName(joint):
            arm = [model.names[j] for j in range(2, model.njoints)]
            close = difflib.get_close_matches(joint, arm, n=1)
            hint = f" Did you mean '{close[0]}'?" if close else ""
            raise ModelError(f"{where} names no joint of the model.{hint} Joints: {', '.join(arm)}", str(path))
        values = _floats(numeric.get("data", ""), "data", path, where)
        jmodel = model.joints[model.getJointId(joint)]
        if values.size != jmodel.nv or not np.all(values > 0.0):
            raise ModelError(
                f"{where}: data must hold {jmodel.nv} positive speed limit(s) [rad/s], got {numeric.get('data')!r}",
                str(path),
            )
        limits[jmodel.idx_v:jmodel.idx_v + jmodel.nv] = values
    model.velocityLimit = limits


def _build_pinocchio_model(path: Path) -> pin.Model:
    suffix = path.suffix.lower()
    if suffix not in (".urdf", ".xml", ".mjcf"):
        raise ModelError("unknown robot file type; use .urdf, or .xml/.mjcf for MJCF", str(path))
    root = _parse_xml(path)
    try:
        if suffix == ".urdf":
            floating = _validate_urdf(root, path)
            continuous = [j for j in root.iter("joint") if j.get("type") == "continuous"]
            if not continuous:
                return (pin.buildModelFromUrdf(str(path)) if floating
                        else pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer()))
            return _with_unbounded_revolutes(root, continuous, floating)
        free = _validate_mjcf(root, path)
        if free:
            model = pin.buildModelFromMJCF(str(path))
        else:
            model = pin.buildModelFromMJCFAndRootJoint(str(path), pin.JointModelFreeFlyer(), "root_joint")
        _apply_mjcf_speed_limits(model, root, path)
        return model
    except ModelError:
        raise
    except Exception as exc:  # Pinocchio raises RuntimeError/ValueError with C++ messages
        raise ModelError(f"Pinocchio could not build the model: {exc}", str(path)) from None


def _with_unbounded_revolutes(root: ET.Element, continuous: list, floating: bool) -> pin.Model:
    """The URDF ``root`` built with its ``continuous`` joints as revolute joints without a position
    range (one angle each, where Pinocchio would give a continuous joint two coordinates,
    ``cos`` and ``sin``; breve's arms take one coordinate per joint). URDF ignores a continuous
    joint's ``lower``/``upper``: the range is made infinite; its effort and velocity limits are kept."""
    names = []
    for joint in continuous:
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit", {"effort": "0", "velocity": "0"})
        limit.set("lower", "-1")  # placeholders the parser needs; replaced by +-inf below
        limit.set("upper", "1")
        names.append(joint.get("name"))
    xml = ET.tostring(root, encoding="unicode")
    model = pin.buildModelFromXML(xml) if floating else pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
    for name in names:
        i = model.joints[model.getJointId(name)].idx_q
        model.lowerPositionLimit[i] = -np.inf
        model.upperPositionLimit[i] = np.inf
    return model


def _shipped_name(path: Path) -> str | None:
    """The shipped robot whose file (URDF or its MJCF twin) ``path`` is, if any."""
    try:
        resolved = path.resolve()
    except OSError:
        return None
    if resolved.parent != ROBOTS_DIR.resolve() or not resolved.is_file():
        return None
    meta = ROBOTS_DIR / f"{resolved.stem}.json"
    return resolved.stem if meta.is_file() and resolved.stem in NAMED_ROBOTS else None


def _resolve_frame(model: pin.Model, name: str, role: str, path: Path) -> int:
    if not model.existFrame(name):
        names = [f.name for f in model.frames]
        close = difflib.get_close_matches(name, names, n=3)
        hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise ModelError(
            f"{role} frame '{name}' does not exist in the model.{hint} Frames: {', '.join(names)}",
            str(path),
        )
    return model.getFrameId(name)


def _locked(model: pin.Model, lock: Mapping[str, float | None], path: Path) -> pin.Model:
    """``model`` with the joints named in ``lock`` made rigid at their values (see
    :func:`load_robot`)."""
    names = list(model.names)
    unknown = [n for n in lock if n not in names]
    if unknown:
        arm = ", ".join(names[2:])
        raise ModelError(f"robot.lock_joints names joints the description does not have: {', '.join(unknown)} "
                         f"(its joints: {arm})", str(path))
    if "root_joint" in lock or any(names.index(n) == 1 for n in lock):
        raise ModelError("robot.lock_joints cannot lock the free-flyer root", str(path))
    q_ref = pin.neutral(model)
    ids = []
    for name, value in lock.items():
        jid = names.index(name)
        j = model.joints[jid]
        if j.nq != 1 and value is not None:
            raise ModelError(f"robot.lock_joints.{name}: a {j.shortname()} joint takes no single value; give null "
                             "to lock it at its neutral configuration", str(path))
        if value is not None:
            q_ref[j.idx_q] = float(value)
        ids.append(jid)
    return pin.buildReducedModel(model, sorted(ids), q_ref)


#: Rotation (columns: the new frame's axes in the old one's) whose +z is the named axis.
CAMERA_AXES = {
    "+z": np.eye(3),
    "-z": np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]),
    "+x": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "-x": np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "+y": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
    "-y": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]]),
}


def _optical_frame(model: pin.Model, frame_id: int, axis: str, path: Path) -> str:
    """Add ``<frame>_optical`` at the frame ``frame_id``, its +z along ``axis`` of that frame; its name."""
    if axis not in CAMERA_AXES:
        raise ModelError(f"robot.camera_axis must be one of {', '.join(CAMERA_AXES)}, got {axis!r}", str(path))
    f = model.frames[frame_id]
    name = f"{f.name}_optical"
    placement = f.placement * pin.SE3(CAMERA_AXES[axis], np.zeros(3))
    model.addFrame(pin.Frame(name, f.parentJoint, frame_id, placement, pin.FrameType.OP_FRAME))
    return name


def robot_from_spec(robot_spec, **kwargs) -> RobotModel:
    """The robot of a mission spec's ``robot`` block (model, frames, locked joints, bus): what
    every command loads. ``kwargs`` go to :func:`load_robot`."""
    b = getattr(robot_spec, "bus", None)
    bus = None if b is None else BusBox(float(b.mass), tuple(float(x) for x in b.size), b.mount,
                                        tuple(float(x) for x in b.mount_offset))
    return load_robot(robot_spec.model, bus_frame=robot_spec.bus_frame, ee_frame=robot_spec.ee_frame,
                      camera_frame=robot_spec.camera_frame, lock_joints=robot_spec.lock_joints, bus=bus,
                      camera_axis=robot_spec.camera_axis, **kwargs)


def load_robot(
    source: str | Path,
    *,
    bus_frame: str | None = None,
    ee_frame: str | None = None,
    camera_frame: str | None = None,
    bus: BusBox | None = None,
    nominal_arm: np.ndarray | None = None,
    lock_joints: Mapping[str, float | None] | None = None,
    camera_axis: str | None = None,
) -> RobotModel:
    """Load a free-flying robot.

    Args:
        source: a shipped name (``"ur3_box"``, ``"ur3_7_box"``, ``"ur5_box"``, ``"ur10_box"``,
            ``"xarm7_box"``) or the path of
            a URDF (``.urdf``) or MJCF (``.xml``/``.mjcf``) file. A fixed-base description
            gets a free-flyer root; an MJCF root body with a single free joint keeps it.
        bus_frame, ee_frame, camera_frame: frame names; default to the named robot's, or for
            a file to the root body frame (bus) and the last frame of the model (ee, camera).
        bus: a box bus to add to the root body (for fixed-base arm descriptions).
        nominal_arm: (n,) nominal joint angles [rad]; default the named robot's, else zeros.
        lock_joints: joints of the description to make rigid, by name, each at the value given
            [rad or m] (None: the joint's neutral value, 0 for a revolute or prismatic joint):
            a gripper's fingers, a jaw, an arm's spare joint. Their bodies stay, welded to
            their parents (``pinocchio.buildReducedModel``: the total mass and inertia are kept).
        camera_axis: the camera frame's axis the camera looks along (``"+z"``, the default and
            the optical convention, ``"-z"``, ``"+x"``, ``"-x"``, ``"+y"``, ``"-y"``): a frame
            ``<camera frame>_optical`` is added whose +z is that axis, and it is the camera.

    Raises:
        ModelError: missing or malformed file, invalid inertia, unknown frame, bad root joint,
            unsupported arm size. The message names the file and the problem.
    """
    name = str(source)
    spec: RobotSpec | None = None
    if name in NAMED_ROBOTS:
        spec = NAMED_ROBOTS[name]()
    else:
        path = Path(source)
        shipped = _shipped_name(path)
        if shipped is not None:
            # A shipped robot's own file (URDF or MJCF twin) describes the same robot as its
            # name: its frames, nominal arm and description, from the file the user gave.
            spec = dataclasses.replace(NAMED_ROBOTS[shipped](), path=path)
            name = shipped
        elif not path.is_file():
            close = difflib.get_close_matches(name, list(NAMED_ROBOTS), n=1)
            hint = f" Did you mean '{close[0]}'?" if close else ""
            raise ModelError(
                f"robot file not found: {path}.{hint} Give a URDF/MJCF path or a shipped name "
                f"({', '.join(sorted(NAMED_ROBOTS))})"
            )
        if spec is None:
            spec = RobotSpec(path=path, bus_frame="", ee_frame="", camera_frame="")
            name = path.stem
    path = spec.path
    if not path.is_file():
        raise ModelError(f"robot file not found: {path}")
    model = _build_pinocchio_model(path)
    for fix in spec.inertia_fixes:
        fix.apply(model)
    if lock_joints:
        model = _locked(model, lock_joints, path)

    if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
        raise ModelError("the first joint is not a free flyer after loading", str(path))
    for jid in range(2, model.njoints):
        j = model.joints[jid]
        if j.nq != 1 or j.nv != 1:
            raise ModelError(
                f"joint '{model.names[jid]}' is a {j.shortname()} (nq={j.nq}, nv={j.nv}); breve arms use "
                "1-DoF revolute or prismatic joints (URDF continuous joints load as revolute joints without a "
                "range; lock others with robot.lock_joints)",
                str(path),
            )
    n_arm = model.nv - 6
    if n_arm not in SUPPORTED_ARM_DOF:
        joints = ", ".join(model.names[j] for j in range(2, model.njoints))
        raise ModelError(
            f"the arm has n = {n_arm} joints ({joints}); breve supports n = {SUPPORTED_ARM_DOF} today "
            "(6: Gamma square as it is; 7: one null-space row; more needs a multi-dimensional "
            "null-space basis, not built yet)"
            + (": lock the ones that are not the arm's (a gripper's fingers, a jaw) with robot.lock_joints, "
               "e.g. robot.lock_joints={" + f"{model.names[model.njoints - 1]}: 0" + "}" if n_arm > 7 else ""),
            str(path),
        )

    model.gravity.linear = np.zeros(3)
    if bus is not None and spec.bus is None and _shipped_name(path) is not None:
        raise ModelError(f"{name} carries its bus in its own description; a bus (robot.bus) is for a fixed-base "
                         "arm description", str(path))
    bus = bus if bus is not None else spec.bus
    bus_frame = bus_frame or spec.bus_frame
    # The description's own last frame (the arm's tip), taken before a bus adds its frame: with
    # the bus's frame last, a bare arm on robot.bus had its camera at the bus centre.
    last = model.frames[len(model.frames) - 1].name
    if bus is not None:
        if bus.mass <= 0 or min(bus.size) <= 0:
            raise ModelError(f"bus box needs positive mass and size, got {bus}", str(path))
        _mount_on_bus(model, bus)
        bus_frame = bus_frame or "bus"
    if not bus_frame:
        bus_frame = next(f.name for f in model.frames if f.parentJoint == 1 and f.type == pin.FrameType.BODY)
    ee_frame = ee_frame or spec.ee_frame or last
    camera_frame = camera_frame or spec.camera_frame or ee_frame
    if camera_axis not in (None, "+z"):
        camera_frame = _optical_frame(model, _resolve_frame(model, camera_frame, "camera", path), camera_axis, path)

    ids = {role: _resolve_frame(model, fname, role, path) for role, fname in
           (("bus", bus_frame), ("end-effector", ee_frame), ("camera", camera_frame))}
    if model.frames[ids["bus"]].parentJoint != 1:
        raise ModelError(f"bus frame '{bus_frame}' is not attached to the free-flyer body", str(path))
    if not np.allclose(model.frames[ids["bus"]].placement.rotation, np.eye(3), atol=1e-12):
        # The bus rate omega_B = v[3:6] is in the free-flyer body's axes; a rotated bus frame
        # would silently mix two frames in the attitude law.
        raise ModelError(
            f"bus frame '{bus_frame}' is rotated relative to the free-flyer body; breve needs them "
            "aligned (mount the arm with BusBox(..., mount=...) or choose an aligned frame)",
            str(path),
        )

    q_nominal = pin.neutral(model)
    nominal = nominal_arm if nominal_arm is not None else spec.nominal_arm
    if nominal is not None:
        nominal = np.asarray(nominal, dtype=float)
        if nominal.shape != (n_arm,):
            raise ModelError(f"nominal arm configuration needs {n_arm} angles, got {nominal.shape}", str(path))
        q_nominal[7:] = nominal

    data = model.createData()
    M = pin.crba(model, data, q_nominal)
    M = np.triu(M) + np.triu(M, 1).T
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ModelError(
            "the mass matrix is not positive definite at the nominal configuration: "
            "a moving body has no mass or inertia",
            str(path),
        ) from None

    return RobotModel(
        name=name,
        source=path,
        model=model,
        bus_frame=bus_frame,
        ee_frame=ee_frame,
        camera_frame=camera_frame,
        bus_frame_id=ids["bus"],
        ee_frame_id=ids["end-effector"],
        camera_frame_id=ids["camera"],
        n_arm=n_arm,
        mass=float(sum(model.inertias[i].mass for i in range(model.njoints))),
        q_nominal=q_nominal,
        effort_limit=np.array(model.effortLimit[6:], dtype=float),
        velocity_limit=np.array(model.velocityLimit[6:], dtype=float),
        lower_limit=np.array(model.lowerPositionLimit[7:], dtype=float),
        upper_limit=np.array(model.upperPositionLimit[7:], dtype=float),
        description=spec.description,
        _arm_joint_names=tuple(model.names[j] for j in range(2, model.njoints)),
    )
