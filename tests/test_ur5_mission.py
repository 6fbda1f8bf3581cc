"""example-robot-data's UR5 (``ur5_box``): its wrist inertias as loaded, and the reference mission.

The file gives wrist_1/2/3 the inertia of a 0.6 m-radius, 0.12 m cylinder (a decimal slip for the
0.06 m of every other UR5 link; :data:`breve.model.loader._UR5_WRIST_FIX`). The keep-out monitor
sizes each link from its inertia, so as written the wrist was a 0.6 m capsule around the camera
and the reference mission failed its keep-out gate at 0.1286 m (wrist_3's chain capsule, t =
286.5 s); with the wrists corrected it passes at 0.6686 m, 0.54 m = 0.6 - 0.06 m further.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import breve
from breve.inspection.keepout import CAMERA_RADIUS, robot_bodies
from breve.model import load_robot
from breve.model.loader import CYLINDER_FIX_RTOL, CylinderFix, _cylinder_moments
from breve.runlog import open_run
from tolerance import within

SPECS = Path(__file__).resolve().parents[1] / "specs"
WRISTS = ("wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5_box")


def test_the_file_gives_the_wrists_a_0_6_m_cylinder(ur5):
    """The UR5 file as written (loaded by path: no correction), so the correction is not dead code."""
    bare = load_robot(ur5.source)
    for name in WRISTS:
        Y = bare.model.inertias[bare.model.getJointId(name)]
        wrong = _cylinder_moments(Y.mass, 0.6, 0.12)
        within(f"{name} file inertia vs a 0.6 m x 0.12 m cylinder (relative)",
               np.abs(Y.inertia - wrong).max() / np.abs(wrong).max(), CYLINDER_FIX_RTOL, measured=2.0e-7)


def test_ur5_box_wrists_are_0_06_m_cylinders(ur5):
    bare = load_robot(ur5.source)
    for name in WRISTS:
        j = ur5.model.getJointId(name)
        Y, Y0 = ur5.model.inertias[j], bare.model.inertias[bare.model.getJointId(name)]
        assert Y.mass == Y0.mass and np.array_equal(Y.lever, Y0.lever)  # mass and centre kept
        np.testing.assert_allclose(Y.inertia, _cylinder_moments(Y.mass, 0.06, 0.12), rtol=1e-15, atol=0.0)
    wrist_1 = np.diag(ur5.model.inertias[ur5.model.getJointId("wrist_1_joint")].inertia)
    # upstream's corrected UR5 wrist (1.219 kg): ixx 0.0025599, izz 0.0021942 kg m^2
    within("wrist_1 ixx vs 0.0025599 kg m^2", abs(wrist_1[0] - 0.0025599), 1e-7, measured=0.0)
    within("wrist_1 izz vs 0.0021942 kg m^2", abs(wrist_1[2] - 0.0021942), 1e-7, measured=0.0)
    assert "wrist inertias corrected" in ur5.description


def test_ur5_keep_out_wrist_capsules_are_0_06_m(ur5):
    radii = {b.name: b.primitive.radius for b in robot_bodies(ur5)}
    for name in WRISTS:
        for part in ("link", "chain"):
            within(f"{name}:{part} capsule radius vs 0.06 m", abs(radii[f"{name}:{part}"] - 0.06), 1e-12,
                   measured=0.0)
    assert radii["camera"] == CAMERA_RADIUS


def test_cylinder_fix_leaves_other_inertias_alone(ur5):
    """A body that is not the file's cylinder (here: already corrected) is not changed again."""
    model = pin.Model(ur5.model)
    fix = CylinderFix("wrist_1_joint", file_radius=0.6, radius=0.06, length=0.12)
    before = model.inertias[model.getJointId("wrist_1_joint")].inertia.copy()
    assert not fix.apply(model)
    assert not CylinderFix("no_such_joint", 0.6, 0.06, 0.12).apply(model)
    np.testing.assert_array_equal(model.inertias[model.getJointId("wrist_1_joint")].inertia, before)


def test_ur5_reference_mission_passes_its_gates(tmp_path, ur5):
    """`breve run specs/inspection.yaml --set robot.model=ur5_box`: the whole mission (655 s,
    21848 periods, ~19 s here), every gate passed; the nearest body is wrist_3's chain capsule
    (radius 0.06 m, over the camera's 0.04 m sphere) where the reference robot's camera is nearest
    (ur3_box: 0.6887 m at 286.5 s)."""
    res = breve.run(SPECS / "inspection.yaml", out=tmp_path / "ur5", overrides=["robot.model=ur5_box"])
    assert res.status == "complete" and res.outcome.n_steps == 21848
    card = res.scorecard
    assert card.passed, [r.name for r in card.rows if r.status == "fail"]
    keep_out = card.row("keep_out_min").value
    within("UR5 keep-out min vs 0.6686 m [m]", abs(keep_out - 0.6686), 0.01, measured=3.8e-5)
    reader = open_run(res.run_dir)
    t, d, body = reader.signal("t"), reader.signal("keep_out_distance"), reader.signal("keep_out_body")
    k = int(np.argmin(d))
    assert robot_bodies(ur5)[int(body[k])].name == "wrist_3_joint:chain"
    within("UR5 keep-out min time vs 286.5 s [s]", abs(t[k] - 286.5), 1.0, measured=0.0)
    within("camera position error max, whole log [m]", card.row("camera_position_error_max").value, 0.01,
           measured=1.03e-3)
    within("bus pointing error max, whole log [deg]", card.row("bus_pointing_error_max").value, 0.1,
           measured=1.15e-2)
    within("1 - final coverage", 1 - card.row("coverage_final").value, 0.009, measured=2.7e-3)
