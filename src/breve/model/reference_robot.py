"""Generator of the reference robot: a UR3 arm on a compact box bus.

The shipped files ``robots/ur3_box.urdf`` and ``robots/ur3_box.xml`` (MJCF) are written by
this module and must never be edited by hand; a test regenerates them and compares bytes.
Regenerate with::

    python -m breve.model.reference_robot

Sources of the numbers
----------------------
* Kinematics: Universal Robots' published standard DH parameters of the UR3
  (d1 0.1519, a2 -0.24365, a3 -0.21325, d4 0.11235, d5 0.08535, d6 0.0819 m;
  alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]).
* Link masses (2.0, 3.42, 1.26, 0.8, 0.8, 0.35 kg) and centres of mass (in the DH frame of
  each link) from the same publication.
* Link rotational inertias are *not* published. Each link is approximated as a solid
  cylinder about its centre of mass, with the radius and length below (our choice, sized
  from the arm's outline). This is the one modelling assumption of the arm.
* Joint torque limits 56, 56, 28, 12, 12, 12 N m and speed limits 180 deg/s (joints 1-3) and
  360 deg/s (wrist) from the UR3 datasheet; position limits +-2 pi.
* Bus: a 0.115 m cube of 7.05 kg, so that the total mass is 15.68 kg and the principal bus
  inertia is m s^2 / 6 = 0.01554 kg m^2 (the value that reproduces the seed diagnosis's
  ``dt * mu_max`` (docs/seed_diagnosis.md) with bus gains K = D = 2).
* Mount: the arm base sits at the centre of the bus's +x face, arm base z along bus +x. The
  mission needs the camera on the line through the system CoM along bus z (the pointing axis),
  looking along bus z, at the 0.275 m standoff; with a top-face mount (arm base z along bus z)
  the UR wrist offsets make that pose unreachable (an IK search from 300 random starts found no
  solution), while the side mount reaches it with s_min(J_e) of about 0.10.

Frames: ``bus`` (bus geometric centre = bus CoM), ``flange`` (the tool flange, DH frame 6),
``camera`` (coincident with the flange; optical axis = flange z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROBOT_NAME = "ur3_box"
ROBOTS_DIR = Path(__file__).resolve().parent / "robots"

#: Standard DH parameters per joint: (d [m], a [m], alpha [rad]).
UR3_DH: tuple[tuple[float, float, float], ...] = (
    (0.1519, 0.0, math.pi / 2),
    (0.0, -0.24365, 0.0),
    (0.0, -0.21325, 0.0),
    (0.11235, 0.0, math.pi / 2),
    (0.08535, 0.0, -math.pi / 2),
    (0.0819, 0.0, 0.0),
)
UR3_LINK_MASS = (2.0, 3.42, 1.26, 0.8, 0.8, 0.35)  # [kg]
#: Centre of mass of each link in its own DH frame [m] (UR's published table).
UR3_LINK_COM_DH = (
    (0.0, -0.02, 0.0),
    (0.13, 0.0, 0.1157),
    (0.05, 0.0, 0.0238),
    (0.0, 0.0, 0.01),
    (0.0, 0.0, 0.01),
    (0.0, 0.0, -0.02),
)
#: Cylinder approximation of each link: (radius [m], length [m], axis in the DH frame).
UR3_LINK_CYLINDER = (
    (0.045, 0.150, "y"),
    (0.045, 0.244, "x"),
    (0.035, 0.213, "x"),
    (0.032, 0.090, "y"),
    (0.032, 0.090, "y"),
    (0.032, 0.040, "z"),
)
UR3_JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
UR3_LINK_NAMES = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
UR3_EFFORT_LIMIT = (56.0, 56.0, 28.0, 12.0, 12.0, 12.0)  # [N m]
UR3_VELOCITY_LIMIT = (math.pi, math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)  # [rad/s]
UR3_POSITION_LIMIT = 2 * math.pi  # [rad], symmetric


@dataclass(frozen=True)
class ArmLayout:
    """One generated arm: standard DH chain, link inertials (cylinders), limits, names.

    Attributes:
        robot_name: file stem of the generated robot (``ur3_box``).
        dh: per joint (d [m], a [m], alpha [rad]); the last joint's (d, a) place the flange.
        link_mass: per link [kg]; link_com_dh: per link CoM in its DH frame [m];
        link_cylinder: per link (radius [m], length [m], axis in the DH frame).
        joint_names, link_names: per joint / link.
        effort_limit [N m], velocity_limit [rad/s], position_limit [rad] (symmetric).
    """

    robot_name: str
    dh: tuple[tuple[float, float, float], ...]
    link_mass: tuple[float, ...]
    link_com_dh: tuple[tuple[float, float, float], ...]
    link_cylinder: tuple[tuple[float, float, str], ...]
    joint_names: tuple[str, ...]
    link_names: tuple[str, ...]
    effort_limit: tuple[float, ...]
    velocity_limit: tuple[float, ...]
    position_limit: float

    @property
    def n(self) -> int:
        """Number of arm joints."""
        return len(self.dh)


UR3 = ArmLayout(ROBOT_NAME, UR3_DH, UR3_LINK_MASS, UR3_LINK_COM_DH, UR3_LINK_CYLINDER, UR3_JOINT_NAMES,
                UR3_LINK_NAMES, UR3_EFFORT_LIMIT, UR3_VELOCITY_LIMIT, UR3_POSITION_LIMIT)


def _srs_link_com_dh(dh) -> tuple[tuple[float, float, float], ...]:
    """CoM of each S-R-S link at the middle of its segment (body-frame (0, 0, d / 2)), in its DH
    frame: ``Rx(alpha)^T ((0, 0, d / 2) - (0, 0, d))``."""
    out = []
    for d, _, alpha in dh:
        c, s = math.cos(alpha), math.sin(alpha)
        # Rx(alpha)^T (0, 0, -d/2) = (0, -d/2 sin(alpha), -d/2 cos(alpha))
        out.append((0.0, -0.5 * d * s, -0.5 * d * c))
    return tuple(out)


#: The seed system's 7-DoF variant ``UR3_7``: an S-R-S arm (spherical shoulder, revolute elbow,
#: spherical wrist, all offsets zero) on the UR3's links. What we assumed (the seed documents
#: only "S-R-S, sharing the UR3 body inertia"): the UR3's segment lengths as the S-R-S's
#: (base to shoulder d1 0.1519, shoulder to elbow |a2| 0.24365, elbow to wrist |a3| 0.21325,
#: wrist to flange d6 0.0819 m), with the UR3's wrist offsets d4, d5 dropped so that the wrist
#: axes intersect; standard DH alpha (-pi/2, pi/2, pi/2, -pi/2, -pi/2, pi/2, 0) (the layout of
#: the common 7-DoF S-R-S arms); the UR3's six link masses on the seven bodies with the 2.0 kg
#: shoulder split into two 1.0 kg housings (base link and the shoulder-pitch housing), the
#: upper arm, wrist_1 (as the elbow housing), the forearm, wrist_2 (the wrist housing) and
#: wrist_3, so the arm weighs the UR3's 8.63 kg; each CoM at the middle of its segment (a
#: housing of zero length at its joint) and cylinder inertias as for the UR3; UR3 torque limits
#: with the upper-arm roll at the shoulder's 56 N m, speed limits 180 deg/s up to the elbow and
#: 360 deg/s on the wrist.
UR3_7_DH: tuple[tuple[float, float, float], ...] = (
    (0.1519, 0.0, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.24365, 0.0, math.pi / 2),
    (0.0, 0.0, -math.pi / 2),
    (0.21325, 0.0, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.0819, 0.0, 0.0),
)
UR3_7 = ArmLayout(
    robot_name="ur3_7_box",
    dh=UR3_7_DH,
    link_mass=(1.0, 1.0, 3.42, 0.8, 1.26, 0.8, 0.35),
    link_com_dh=_srs_link_com_dh(UR3_7_DH),
    link_cylinder=(
        # Along the segment in the body frame (a housing: along its joint axis), which is DH y
        # for alpha = +-pi/2 and DH z for the last link.
        (0.045, 0.150, "y"),
        (0.045, 0.090, "y"),
        (0.045, 0.244, "y"),
        (0.032, 0.090, "y"),
        (0.035, 0.213, "y"),
        (0.032, 0.090, "y"),
        (0.032, 0.040, "z"),
    ),
    joint_names=("shoulder_yaw_joint", "shoulder_pitch_joint", "upper_arm_roll_joint", "elbow_joint",
                 "forearm_roll_joint", "wrist_pitch_joint", "wrist_roll_joint"),
    link_names=("shoulder_link", "shoulder_pitch_link", "upper_arm_link", "elbow_link", "forearm_link",
                "wrist_link", "wrist_roll_link"),
    effort_limit=(56.0, 56.0, 56.0, 28.0, 12.0, 12.0, 12.0),
    velocity_limit=(math.pi,) * 4 + (2 * math.pi,) * 3,
    position_limit=2 * math.pi,
)
#: Every generated robot, written by :func:`write_reference_robot`.
ARMS = (UR3, UR3_7)

BUS_SIDE = 0.115  # [m]
BUS_MASS = 7.05  # [kg]
#: Arm base placement in the bus frame: translation [m] and rotation about bus y [rad].
MOUNT_XYZ = (BUS_SIDE / 2.0, 0.0, 0.0)
MOUNT_PITCH = math.pi / 2


@dataclass(frozen=True)
class LinkInertial:
    """Inertial of one body in its own body frame.

    Attributes:
        mass: [kg].
        com_B: (3,) centre of mass in the body frame [m].
        I_com_B: (3, 3) rotational inertia about the CoM, body-frame axes [kg m^2].
    """

    mass: float
    com_B: np.ndarray
    I_com_B: np.ndarray


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _cylinder_inertia(mass: float, radius: float, length: float, axis: str) -> np.ndarray:
    """Solid cylinder about its centroid, (3, 3) [kg m^2], symmetry axis along ``axis``."""
    i_axial = 0.5 * mass * radius**2
    i_trans = mass * (3.0 * radius**2 + length**2) / 12.0
    diag = {"x": (i_axial, i_trans, i_trans), "y": (i_trans, i_axial, i_trans), "z": (i_trans, i_trans, i_axial)}
    return np.diag(diag[axis])


def dh_offset(i: int, arm: ArmLayout = UR3) -> tuple[np.ndarray, np.ndarray]:
    """Constant part ``Tz(d) Tx(a) Rx(alpha)`` of DH link ``i`` (0-based).

    Returns:
        (R (3, 3), p (3,)): the DH frame ``i`` expressed in link ``i``'s body frame, which is
        DH frame ``i-1`` rotated by the joint angle.
    """
    d, a, alpha = arm.dh[i]
    return _rot_x(alpha), np.array([a, 0.0, d])


def link_inertials(arm: ArmLayout = UR3) -> list[LinkInertial]:
    """The arm links' inertials, expressed in each link's body frame."""
    out = []
    for i in range(arm.n):
        R_BD, p_BD = dh_offset(i, arm)  # body-from-DH
        com_D = np.array(arm.link_com_dh[i])
        radius, length, axis = arm.link_cylinder[i]
        I_D = _cylinder_inertia(arm.link_mass[i], radius, length, axis)
        out.append(LinkInertial(arm.link_mass[i], p_BD + R_BD @ com_D, R_BD @ I_D @ R_BD.T))
    return out


def bus_inertial() -> LinkInertial:
    """The bus: a uniform cube centred on the bus frame."""
    i = BUS_MASS * BUS_SIDE**2 / 6.0
    return LinkInertial(BUS_MASS, np.zeros(3), np.diag([i, i, i]))


def _f(x: float) -> str:
    """Format a float reproducibly (repr round-trips exactly; -0.0 is written as 0)."""
    x = float(x)
    if abs(x) < 1e-15:  # cos(pi/2) residue: write exact zeros
        return "0"
    return repr(x)


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _joint_origins(arm: ArmLayout) -> list[tuple[np.ndarray, tuple[float, float, float]]]:
    """Origin of each arm joint in its parent body: (xyz (3,), rpy [rad])."""
    origins = [(np.array(MOUNT_XYZ), (0.0, MOUNT_PITCH, 0.0))]
    for i in range(arm.n - 1):
        d, a, alpha = arm.dh[i]
        origins.append((np.array([a, 0.0, d]), (alpha, 0.0, 0.0)))
    return origins


def _quat_wxyz(rpy: tuple[float, float, float]) -> tuple[float, float, float, float]:
    """MuJoCo's w-first quaternion of a roll-pitch-yaw with at most one non-zero angle."""
    axis = [i for i, a in enumerate(rpy) if a != 0.0]
    if not axis:
        return (1.0, 0.0, 0.0, 0.0)
    (i,) = axis
    half = rpy[i] / 2.0
    quat = [math.cos(half), 0.0, 0.0, 0.0]
    quat[1 + i] = math.sin(half)
    return tuple(quat)


def urdf_text(arm: ArmLayout = UR3) -> str:
    """A reference robot as URDF (fixed base: the loader adds the free-flyer root)."""
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by breve.model.reference_robot; do not edit by hand. -->",
        f'<robot name="{arm.robot_name}">',
    ]

    def inertial(li: LinkInertial) -> list[str]:
        I = li.I_com_B
        return [
            "    <inertial>",
            f'      <origin xyz="{_vec(li.com_B)}" rpy="0 0 0"/>',
            f'      <mass value="{_f(li.mass)}"/>',
            f'      <inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
            f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>',
            "    </inertial>",
        ]

    lines += ['  <link name="bus">', *inertial(bus_inertial()), "  </link>"]
    parents = ("bus", *arm.link_names[:-1])
    for i, ((xyz, rpy), li) in enumerate(zip(_joint_origins(arm), link_inertials(arm))):
        lim = arm.position_limit
        lines += [
            f'  <joint name="{arm.joint_names[i]}" type="revolute">',
            f'    <parent link="{parents[i]}"/>',
            f'    <child link="{arm.link_names[i]}"/>',
            f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{_f(-lim)}" upper="{_f(lim)}" effort="{_f(arm.effort_limit[i])}" '
            f'velocity="{_f(arm.velocity_limit[i])}"/>',
            "  </joint>",
            f'  <link name="{arm.link_names[i]}">',
            *inertial(li),
            "  </link>",
        ]
    _, p_flange = dh_offset(arm.n - 1, arm)
    lines += [
        '  <joint name="flange_joint" type="fixed">',
        f'    <parent link="{arm.link_names[-1]}"/>',
        '    <child link="flange"/>',
        f'    <origin xyz="{_vec(p_flange)}" rpy="0 0 0"/>',
        "  </joint>",
        '  <link name="flange"/>',
        '  <joint name="camera_joint" type="fixed">',
        '    <parent link="flange"/>',
        '    <child link="camera"/>',
        '    <origin xyz="0 0 0" rpy="0 0 0"/>',
        "  </joint>",
        '  <link name="camera"/>',
        "</robot>",
    ]
    return "\n".join(lines) + "\n"


def mjcf_text(arm: ArmLayout = UR3) -> str:
    """A reference robot as MJCF, root body with a free joint (for Pinocchio and MuJoCo)."""

    def inertial(li: LinkInertial, indent: str) -> str:
        I = li.I_com_B
        full = (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
        return f'{indent}<inertial pos="{_vec(li.com_B)}" mass="{_f(li.mass)}" fullinertia="{_vec(full)}"/>'

    lines = [
        "<!-- Generated by breve.model.reference_robot; do not edit by hand. -->",
        f'<mujoco model="{arm.robot_name}">',
        # No gravity, no implicit inertia from geoms: the explicit inertials are the model.
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        '  <option gravity="0 0 0"/>',
        "  <worldbody>",
        '    <body name="bus" pos="0 0 0">',
        '      <freejoint name="root_joint"/>',
        inertial(bus_inertial(), "      "),
        f'      <geom type="box" size="{_vec([BUS_SIDE / 2] * 3)}" contype="0" conaffinity="0"/>',
    ]
    indent = "      "
    for i, ((xyz, rpy), li) in enumerate(zip(_joint_origins(arm), link_inertials(arm))):
        quat = _quat_wxyz(rpy)
        lim = arm.position_limit
        lines += [
            f'{indent}<body name="{arm.link_names[i]}" pos="{_vec(xyz)}" quat="{_vec(quat)}">',
            f'{indent}  <joint name="{arm.joint_names[i]}" type="hinge" axis="0 0 1" '
            f'range="{_f(-lim)} {_f(lim)}" actuatorfrcrange="{_f(-arm.effort_limit[i])} {_f(arm.effort_limit[i])}"/>',
            inertial(li, indent + "  "),
        ]
        indent += "  "
    _, p_flange = dh_offset(arm.n - 1, arm)
    lines += [
        f'{indent}<site name="flange" pos="{_vec(p_flange)}"/>',
        f'{indent}<site name="camera" pos="{_vec(p_flange)}"/>',
    ]
    for _ in range(arm.n):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ["    </body>", "  </worldbody>"]
    # MJCF has no joint speed limit: carry the URDF's as custom numerics (see
    # breve.model.loader.MJCF_SPEED_LIMIT_PREFIX) so both files describe the same robot.
    lines.append("  <custom>")
    lines += [f'    <numeric name="velocity_limit/{arm.joint_names[i]}" data="{_f(arm.velocity_limit[i])}"/>'
              for i in range(arm.n)]
    lines += ["  </custom>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def write_reference_robot(out_dir: Path = ROBOTS_DIR) -> list[Path]:
    """Write each generated robot's URDF and MJCF (``ur3_box.urdf``, ``ur3_box.xml``,
    ``ur3_7_box.urdf``, ...) into ``out_dir``; returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for arm in ARMS:
        for suffix, text in ((".urdf", urdf_text(arm)), (".xml", mjcf_text(arm))):
            path = out_dir / f"{arm.robot_name}{suffix}"
            path.write_text(text)
            paths.append(path)
    return paths


if __name__ == "__main__":
    for p in write_reference_robot():
        print(f"wrote {p.name}")
