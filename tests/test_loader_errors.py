"""Bad input to ``load_robot``: each case breaks one precondition and must raise a ModelError.

The bad files are made in ``tmp_path`` by editing the text of the shipped reference robot
(``reference_robot.urdf_text()`` / ``mjcf_text()``), so that the cases follow the shipped
robot, or are tiny hand-written files. Every edit asserts that it matched exactly once: if
the reference robot changes shape, the edit fails loudly instead of testing a valid file.
Each error case checks the message text and that the offending file's path is in it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from breve.errors import ModelError
from breve.model import NAMED_ROBOTS, ROBOTS_DIR, BusBox, load_robot
from breve.model.reference_robot import mjcf_text, urdf_text

# --------------------------------------------------------------------------- helpers


def _sub_once(text: str, pattern: str, repl: str) -> str:
    """``re.sub`` that must match exactly once."""
    new, n = re.subn(pattern, repl, text, flags=re.S)
    assert n == 1, f"pattern {pattern!r} matched {n} times in the reference robot, expected once"
    return new


def _edit_span(text: str, span: str, pattern: str, repl: str) -> str:
    """Apply ``_sub_once(pattern, repl)`` inside the one region of ``text`` matching ``span``."""
    found = list(re.finditer(span, text, flags=re.S))
    assert len(found) == 1, f"region {span!r} found {len(found)} times in the reference robot"
    m = found[0]
    return text[: m.start()] + _sub_once(m.group(0), pattern, repl) + text[m.end() :]


def _edit_urdf_link(text: str, link: str, pattern: str, repl: str) -> str:
    """Edit inside ``<link name="link"> ... </link>`` of a URDF."""
    return _edit_span(text, rf'<link name="{link}">.*?</link>', pattern, repl)


def _edit_mjcf_inertial(text: str, body: str, pattern: str, repl: str) -> str:
    """Edit the ``<inertial .../>`` of MJCF body ``body``.

    The region edited is the body's opening tag, its joints and its inertial; only the
    inertial carries ``mass``/``*inertia`` attributes, so those patterns hit it alone.
    """
    span = rf'<body name="{body}"[^>]*>\s*(?:<(?:joint|freejoint)\b[^>]*/>\s*)*<inertial [^>]*/>'
    return _edit_span(text, span, pattern, repl)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _load_error(source, match: str, path: Path | str, **kw) -> ModelError:
    """``load_robot(source, **kw)`` must raise ModelError matching ``match`` and naming ``path``."""
    with pytest.raises(ModelError, match=match) as info:
        load_robot(source, **kw)
    assert str(path) in str(info.value), f"the message does not name {path}: {info.value}"
    return info.value


def _chain_urdf(n: int) -> str:
    """A tiny fixed-base arm: a base box and ``n`` revolute box links stacked along z."""
    inertial = (
        '<inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="1.0"/>'
        '<inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>'
    )
    lines = ['<?xml version="1.0"?>', '<robot name="chain">', f'  <link name="base">{inertial}</link>']
    parent = "base"
    for i in range(1, n + 1):
        lines += [
            f'  <joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            '<origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>'
            '<limit lower="-3" upper="3" effort="10" velocity="3"/></joint>',
            f'  <link name="l{i}">{inertial}</link>',
        ]
        parent = f"l{i}"
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


MASS = r'<mass value="[^"]*"/>'

# --------------------------------------------------------------------------- files and XML


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.urdf"
    _load_error(path, r"robot file not found", path)


def test_unknown_suffix(tmp_path):
    path = _write(tmp_path, "ur3_box.txt", urdf_text())
    _load_error(path, r"unknown robot file type; use \.urdf, or \.xml/\.mjcf", path)


def test_shipped_name_typo_lists_shipped_names():
    exc = _load_error("ur3_bx", r"robot file not found: ur3_bx\b", "ur3_bx")
    for name in NAMED_ROBOTS:
        assert name in str(exc), f"shipped name {name!r} not listed in: {exc}"


def test_malformed_xml_gives_file_line_col(tmp_path):
    text = _sub_once(urdf_text(), r'<link name="camera"/>', '<link name="camera">')  # never closed
    path = _write(tmp_path, "ur3_box.urdf", text)
    line = text.splitlines().index("</robot>") + 1  # the parser notices at the mismatched close tag
    _load_error(path, rf"{re.escape(str(path))}:{line}:\d+: malformed XML", path)


def test_empty_file(tmp_path):
    path = _write(tmp_path, "empty.urdf", "")
    _load_error(path, rf"{re.escape(str(path))}:1:\d+: malformed XML", path)


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("ur3_box.urdf", mjcf_text(), r"not a URDF: the root element is <mujoco>, expected <robot>"),
        ("ur3_box.xml", urdf_text(), r"not an MJCF: the root element is <robot>, expected <mujoco>"),
    ],
    ids=["mjcf-as-urdf", "urdf-as-mjcf"],
)
def test_wrong_root_element(tmp_path, name, text, match):
    path = _write(tmp_path, name, text)
    _load_error(path, match, path)


# --------------------------------------------------------------------------- URDF inertials


@pytest.mark.parametrize(
    ("pattern", "repl", "match"),
    [
        (MASS, '<mass value="-2.0"/>', r"link 'shoulder_link' has negative or non-finite mass -2\.0"),
        (r'ixx="[^"]*"', 'ixx="-0.01"', r"link 'shoulder_link' has an inertia tensor that is not positive definite"),
        (MASS, '<mass value="0"/>', r"link 'shoulder_link' has zero mass but a non-zero inertia tensor"),
        (MASS, '<mass value="heavy"/>', r"link 'shoulder_link': 'mass' is not a number: 'heavy'"),
        (r'iyy="[^"]*"', 'iyy="0.0o2"', r"link 'shoulder_link': 'iyy' is not a number: '0\.0o2'"),
    ],
    ids=["negative-mass", "negative-ixx", "zero-mass-nonzero-inertia", "non-numeric-mass", "non-numeric-iyy"],
)
def test_urdf_bad_inertial(tmp_path, pattern, repl, match):
    path = _write(tmp_path, "ur3_box.urdf", _edit_urdf_link(urdf_text(), "shoulder_link", pattern, repl))
    _load_error(path, match, path)


# --------------------------------------------------------------------------- MJCF inertials and root


@pytest.mark.parametrize(
    ("body", "pattern", "repl", "match"),
    [
        ("bus", r'mass="[^"]*"', 'mass="-7.05"', r"body 'bus' has negative or non-finite mass -7\.05"),
        (
            "bus",
            r'fullinertia="[^"]*"',
            'fullinertia="0.01 0.01 0.01 0.02 0 0"',  # positive diagonal, eigenvalues -0.01, 0.01, 0.03
            r"body 'bus' has an inertia tensor that is not positive definite",
        ),
        (
            "shoulder_link",
            r'fullinertia="[^"]*"',
            'diaginertia="0.004 0.002"',
            r"body 'shoulder_link': diaginertia needs 3 numbers, got 2",
        ),
        ("shoulder_link", r'mass="[^"]*"', 'mass="2 kg"', r"body 'shoulder_link': 'mass' is not a number: '2 kg'"),
    ],
    ids=["negative-mass", "non-pd-fullinertia", "diaginertia-count", "non-numeric-mass"],
)
def test_mjcf_bad_inertial(tmp_path, body, pattern, repl, match):
    path = _write(tmp_path, "ur3_box.xml", _edit_mjcf_inertial(mjcf_text(), body, pattern, repl))
    _load_error(path, match, path)


FREEJOINT = r'<freejoint name="root_joint"/>'


@pytest.mark.parametrize(
    ("pattern", "repl", "match"),
    [
        (
            FREEJOINT,
            '<joint name="root_joint" type="hinge" axis="0 0 1"/>',
            r"root body 'bus' has joint type=hinge: a root joint must be absent .* or a single free joint",
        ),
        (
            FREEJOINT,
            '<freejoint name="root_joint"/><freejoint name="second_free"/>',
            r"root body 'bus' has freejoint, freejoint: a root joint must be absent",
        ),
        (
            r"  </worldbody>",
            '    <body name="debris" pos="1 0 0"/>\n  </worldbody>',
            r"the MJCF worldbody must hold exactly one root body, found 2",
        ),
    ],
    ids=["hinge-root", "two-free-joints", "two-root-bodies"],
)
def test_mjcf_bad_root(tmp_path, pattern, repl, match):
    path = _write(tmp_path, "ur3_box.xml", _sub_once(mjcf_text(), pattern, repl))
    _load_error(path, match, path)


# --------------------------------------------------------------------------- URDF root joint


def _urdf_with_world(joint_type: str) -> str:
    """The reference URDF under a massless ``world`` link joined to the bus by ``joint_type``."""
    world = (
        '  <link name="world"/>\n'
        f'  <joint name="world_joint" type="{joint_type}"><parent link="world"/><child link="bus"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>\n'
    )
    return _sub_once(urdf_text(), r'(<robot name="[^"]*">\n)', lambda m: m.group(1) + world)


def test_urdf_massless_root_on_a_revolute_joint(tmp_path):
    path = _write(tmp_path, "ur3_box.urdf", _urdf_with_world("revolute"))
    _load_error(
        path,
        r"the massless root link 'world' is attached by world_joint \(revolute\): a root joint must be absent",
        path,
    )


def test_urdf_massless_root_on_a_fixed_joint_loads(tmp_path):
    """Control for the case above: the same file with a fixed world joint is valid."""
    robot = load_robot(_write(tmp_path, "ur3_box.urdf", _urdf_with_world("fixed")))
    assert robot.n_arm == 6
    assert robot.mass == pytest.approx(15.68, abs=1e-12)


# --------------------------------------------------------------------------- model-level checks


def test_unknown_frame_suggests_the_close_name():
    path = NAMED_ROBOTS["ur3_box"]().path
    _load_error("ur3_box", r"end-effector frame 'flang' does not exist in the model\. Did you mean 'flange'\?",
                path, ee_frame="flang")


def test_massless_moving_tip_gives_singular_mass_matrix(tmp_path):
    text = _edit_urdf_link(urdf_text(), "wrist_3_link", MASS, '<mass value="0"/>')
    text = _edit_span(text, r'<link name="wrist_3_link">.*?</link>', r"<inertia [^>]*/>",
                      '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>')
    path = _write(tmp_path, "ur3_box.urdf", text)
    _load_error(path, r"the mass matrix is not positive definite at the nominal configuration", path)


def test_continuous_joint_loads_as_a_revolute_joint_without_a_range(tmp_path):
    """URDF ignores a continuous joint's lower/upper: one angle, an infinite range, the file's
    effort and velocity limits kept, the other joints as they were."""
    text = _sub_once(urdf_text(), r'<joint name="wrist_3_joint" type="revolute">',
                     '<joint name="wrist_3_joint" type="continuous">')
    path = _write(tmp_path, "ur3_box.urdf", text)
    robot, plain = load_robot(path), load_robot("ur3_box")
    assert robot.nq == plain.nq and robot.n_arm == 6
    assert np.isinf(robot.lower_limit[5]) and np.isinf(robot.upper_limit[5])
    assert np.array_equal(robot.lower_limit[:5], plain.lower_limit[:5])
    assert robot.effort_limit[5] == plain.effort_limit[5] and robot.velocity_limit[5] == plain.velocity_limit[5]


def test_hand_written_six_joint_chain_loads(tmp_path):
    """Control for the arm-size case: the hand-written chain itself is valid at n = 6."""
    robot = load_robot(_write(tmp_path, "chain6.urdf", _chain_urdf(6)))
    assert robot.n_arm == 6 and robot.nq == 13


def test_eight_joint_arm_is_unsupported(tmp_path):
    path = _write(tmp_path, "chain8.urdf", _chain_urdf(8))
    _load_error(path, r"the arm has n = 8 joints \(j1, j2, .*, j8\); breve supports n = \(6, 7\) today.*"
                      r"robot\.lock_joints", path)


def test_five_joint_arm_is_unsupported(tmp_path):
    path = _write(tmp_path, "chain5.urdf", _chain_urdf(5))
    _load_error(path, r"the arm has n = 5 joints \(j1, j2, j3, j4, j5\); breve supports n = \(6, 7\) today", path)


# --------------------------------------------------------------------------- positive controls


@pytest.mark.parametrize("file", ["ur3_box.urdf", "ur3_box.xml"])
def test_shipped_files_load(file):
    robot = load_robot(ROBOTS_DIR / file)
    assert robot.source == ROBOTS_DIR / file
    assert robot.model.joints[1].shortname() == "JointModelFreeFlyer"
    assert (robot.nq, robot.nv, robot.n_arm) == (13, 12, 6)
    assert robot.mass == pytest.approx(15.68, abs=1e-12)


def test_mjcf_twin_keeps_the_urdf_limits(tmp_path):
    """MJCF has no speed limit; the twin carries the URDF's as ``velocity_limit/JOINT`` numerics."""
    urdf, mjcf = load_robot(ROBOTS_DIR / "ur3_box.urdf"), load_robot(ROBOTS_DIR / "ur3_box.xml")
    assert np.all(np.isfinite(urdf.velocity_limit))
    for key in ("velocity_limit", "effort_limit", "lower_limit", "upper_limit"):
        np.testing.assert_array_equal(getattr(mjcf, key), getattr(urdf, key), err_msg=key)
    bare = _write(tmp_path, "nolimits.xml", _sub_once(mjcf_text(), r"\s*<custom>.*</custom>", ""))
    assert np.all(np.isinf(load_robot(bare).velocity_limit))  # a file without them: inf, as Pinocchio


@pytest.mark.parametrize(
    "numeric, message",
    [
        ('<numeric name="velocity_limit/elbow" data="3"/>', r"names no joint of the model\. Did you mean 'elbow_joint'\?"),
        ('<numeric name="velocity_limit/elbow_joint" data="-1"/>', r"data must hold 1 positive speed limit"),
        ('<numeric name="velocity_limit/elbow_joint" data="1 2"/>', r"data must hold 1 positive speed limit"),
        ('<numeric name="velocity_limit/elbow_joint" data="fast"/>', r"'data' is not a list of numbers"),
    ],
    ids=["unknown-joint", "negative", "two-values", "not-a-number"],
)
def test_bad_mjcf_speed_limit_names_the_element(tmp_path, numeric, message):
    path = _write(tmp_path, "arm.xml", _sub_once(mjcf_text(), r"<custom>", "<custom>\n    " + numeric))
    _load_error(path, message, path)


def test_mjcf_without_root_joint_gets_a_free_flyer(tmp_path):
    path = _write(tmp_path, "ur3_box.xml", _sub_once(mjcf_text(), r"\s*" + FREEJOINT, ""))
    robot = load_robot(path)
    assert robot.model.joints[1].shortname() == "JointModelFreeFlyer"
    assert robot.nq == 7 + 6
    assert robot.model.names[1] == "root_joint"


@pytest.mark.parametrize(
    "free", ['<freejoint name="bus_free"/>', '<joint name="bus_free" type="free"/>'], ids=["freejoint", "type-free"]
)
def test_mjcf_free_joint_is_kept(tmp_path, free):
    path = _write(tmp_path, "ur3_box.xml", _sub_once(mjcf_text(), FREEJOINT, free))
    robot = load_robot(path)
    assert robot.model.joints[1].shortname() == "JointModelFreeFlyer"
    assert robot.model.names[1] == "bus_free"  # the file's own joint, not one added by the loader
    assert robot.nq == 13


@pytest.mark.parametrize("file", ["ur3_box.urdf", "ur3_box.xml"])
def test_gravity_is_zero(file):
    robot = load_robot(ROBOTS_DIR / file)
    np.testing.assert_array_equal(robot.model.gravity.linear, np.zeros(3))
    np.testing.assert_array_equal(robot.model.gravity.angular, np.zeros(3))


def test_ur5_box_loads_with_its_bus():
    robot = load_robot("ur5_box")
    assert robot.n_arm == 6
    assert robot.mass > 20.0
    bare = load_robot(robot.source)  # the same UR5 file without the bus box
    assert robot.mass - bare.mass == pytest.approx(20.0, abs=1e-12)
    assert robot.model.existFrame("bus")


@pytest.mark.parametrize(
    "bus", [BusBox(0.0, (0.3, 0.3, 0.3)), BusBox(-5.0, (0.3, 0.3, 0.3)), BusBox(20.0, (0.3, 0.0, 0.3))],
    ids=["zero-mass", "negative-mass", "zero-size"],
)
def test_bus_box_must_be_positive(bus):
    path = NAMED_ROBOTS["ur5_box"]().path
    _load_error("ur5_box", r"bus box needs positive mass and size", path, bus=bus)


def test_rotated_bus_frame_is_rejected():
    """omega_B = v[3:6] lives in the free-flyer body's axes: a rotated bus frame would mix frames."""
    with pytest.raises(ModelError, match="rotated relative to the free-flyer body"):
        load_robot("ur5_box", bus_frame="base_link")  # the arm's root link, turned by the side mount


def test_side_mount_puts_the_arm_base_axis_along_bus_x():
    robot = load_robot("ur5_box")
    data = robot.create_data()
    q = pin.neutral(robot.model)
    pin.framesForwardKinematics(robot.model, data, q)
    base = data.oMf[robot.model.getFrameId("base_link")]
    np.testing.assert_allclose(base.rotation[:, 2], [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(base.translation, [0.15, 0.0, 0.0], atol=1e-15)
    np.testing.assert_array_equal(data.oMf[robot.bus_frame_id].homogeneous, np.eye(4))
