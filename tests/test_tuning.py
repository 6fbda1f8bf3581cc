"""``controller.gains: auto`` (breve.control.tuning): inertia-shaped gains from asked rates.

The claims measured here: the rate cap is the damping law's own closed form; on the true loop
(the closed-loop period map of the flown code, the multibody plant under the held command) each
task's velocity modes are multiplied per period by the law's multiplier at exactly the asked
rate, whatever the robot's inertia; ``breve tune`` reports the rates as delivered on the
reference mission; a bare arm on ``robot.bus`` keeps its own tip as the camera.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from breve.control.tuning import RATE_TOLERANCE, rate_cap
from breve.diagnostics.period_map import PeriodMap
from breve.inspection import load_target
from breve.damping_laws import get_damping_law
from breve.model import load_robot
from breve.sim.loop import prepare
from breve.spec import load_spec
from conftest import SPECS
from test_period_map import _matched_gap
from tolerance import within

#: Distinct rates per task [1/s], a damping ratio so large that the stiffness is nil
#: (omega^2 = (mu / 2 zeta)^2 < 1e-11 1/s^2), actuators unlimited: the damping-only loop.
RATES = {"com": 0.5, "bus": 3.0, "camera_position": 5.0, "camera_rotation": 7.0}
DAMPING_ONLY_AUTO = (["inspection.enabled=false", "controller.gains=auto", "controller.rates.damping_ratio=1e6",
                      "controller.base.torque_limit=null", "controller.base.thrust_limit=null"]
                     + [f"controller.rates.{k}={v}" for k, v in RATES.items()])


@pytest.mark.parametrize("law, relation, measured", [
    ("imex_euler", lambda x: math.log1p(x) / x - (1.0 - RATE_TOLERANCE), 2.5e-16),       # ln(1 + x) / x = 0.9
    ("explicit_euler", lambda x: -math.log1p(-x) / x - (1.0 + RATE_TOLERANCE), 1.7e-16),  # -ln(1 - x) / x = 1.1
])
def test_the_rate_cap_is_the_laws_closed_form(law, relation, measured):
    dt = 0.03
    x = brentq(relation, 1e-6, 0.99, xtol=1e-15)
    cap = rate_cap(get_damping_law(law), dt)
    within(f"{law}: dt * cap vs the closed form's root {x:.6f}", abs(dt * cap - x), 1e-12, measured)


@pytest.mark.parametrize("name, measured", [("ur3_box", 7.2e-11), ("ur3_7_box", 7.2e-11)])
def test_on_the_true_loop_every_task_decays_at_its_asked_rate(name, measured):
    """ur3_box at rest, stiffness nil: the period map's eigenvalues are 1/(1 + dt mu) for each task's
    three velocity modes at its own asked rate (implicit damping), 1 - dt mu_com for the CoM
    channel (its force is held), 1 for the positions and 0 for the last desired velocity. The
    diagonal gains give 9 different rates on this robot (1.0 to 1116 1/s at the shipped ones);
    the shaped ones give exactly the four asked. On the 7-joint arm (shaped on the task inertia
    with the null coordinate free) the same, and the posture's explicit 1 - dt mu_null."""
    robot = load_robot(name)
    spec = load_spec(SPECS / "inspection_ideal.yaml", DAMPING_ONLY_AUTO)
    setup = prepare(spec, robot, load_target(spec.target))
    pm = PeriodMap(setup, robot, setup.guidance.reference_at(0.0, 0.0, 0.0, 0.0))
    res = pm.at(pm.state(setup.q0, setup.v0))
    dt = spec.controller.dt
    task = [RATES[t] for t in ("bus", "camera_position", "camera_rotation") for _ in range(3)]
    n_null = robot.n_arm - 6
    null = [1.0 - dt * spec.controller.rates.null] * n_null
    expected = np.concatenate([1.0 / (1.0 + dt * np.array(task)), null, np.full(3, 1.0 - dt * RATES["com"]),
                               np.ones(robot.nv), np.zeros(9 + n_null)]).astype(complex)
    within(f"{name}, auto gains: period map eigenvalues vs the asked rates' multipliers",
           _matched_gap(res.eigenvalues, expected), 1e-8, measured)


def test_breve_tune_reports_the_reference_mission_as_delivered(tmp_path, capsys):
    """``breve tune`` on specs/inspection_ideal.yaml: the spec's own gains span 1.02-1116 1/s (6 of 9 modes
    past the 7.67 1/s the 33 Hz period delivers); the automatic ones are delivered on the true loop
    within 10 % (4.565 1/s for 5 asked: the implicit law's ln(1 + dt mu) / dt is 4.659), the
    loop is stable along the path, nothing saturates; the written spec flies the same rates."""
    from breve.cli import tune_command

    out = tmp_path / "tuned.yaml"
    assert tune_command(str(SPECS / "inspection_ideal.yaml"), ["controller.gains=spec"], str(out)) == 0
    text = capsys.readouterr().out
    assert "from 1.024 to 1116 1/s" in text and "6 of 9 past the 7.672 1/s" in text, text
    wheels = float(text.split("wheels ")[1].split(",")[0])
    within("tune: wheel demand over limit, bus turned 1 deg - 0.519", abs(wheels - 0.519), 0.005, 0.0)
    row = next(line for line in text.splitlines() if line.strip().startswith("camera rotation"))
    asked, flown, per_period, true_loop = (float(x) for x in row.split()[2:6])
    within("tune: camera rotation delivered on the true loop vs asked", abs(true_loop / asked - 1.0),
           RATE_TOLERANCE, 0.087)
    # the table prints 4 significant digits
    within("tune: per period vs ln(1 + dt mu) / dt", abs(per_period - math.log1p(0.03 * flown) / 0.03), 1e-3, 2.7e-4)
    assert "stable along the path" in text
    tuned = load_spec(out)
    assert tuned.controller.gains == "auto" and tuned.controller.rates.camera_rotation == flown


def test_a_redundant_arms_tasks_and_posture_are_delivered(capsys):
    """ur3_7_box: the task gains shaped on the task inertia seen with the null coordinate free (the
    Schur complement of M_breve's null block) deliver the tasks as on the 6-joint arm (4.565 1/s
    for 5), and the posture its own 2 1/s (2.047 on the true loop, by participation factors)."""
    from breve.cli import tune_command

    assert tune_command(str(SPECS / "inspection_ideal.yaml"), ["robot.model=ur3_7_box", "inspection.enabled=false"]) == 0
    rows = {line.split()[0] + (line.split()[1] if line.split()[0] == "camera" else ""): line.split()
            for line in capsys.readouterr().out.splitlines() if line.startswith("  ")}
    within("ur3_7_box: camera rotation on the true loop / 5 - 1", abs(float(rows["camerarotation"][5]) / 5.0 - 1.0),
           RATE_TOLERANCE, 0.087)
    within("ur3_7_box: null on the true loop / 2 - 1", abs(float(rows["null"][4]) / 2.0 - 1.0), RATE_TOLERANCE, 0.024)


def test_an_asked_rate_past_what_the_period_resolves_is_lowered_and_said(capsys):
    from breve.cli import tune_command

    tune_command(str(SPECS / "inspection_ideal.yaml"), ["inspection.enabled=false", "controller.rates.camera_rotation=1116"])
    text = " ".join(capsys.readouterr().out.split())
    assert ("camera rotation asked at 1116 1/s: at 33.3 Hz the fastest this loop can be within 10 % is 7.672 1/s "
            "(implicit damping); flying 7.672 1/s") in text, text


def test_a_bare_arm_on_a_bus_keeps_its_own_tip_as_the_camera():
    """A fixed-base description on ``robot.bus``: the camera defaults to the description's last
    frame, not to the bus frame the box adds (it did: the UR3 of example-robot-data on a bus had
    its camera at the bus centre, and no camera pose could be reached)."""
    from breve.model import BusBox
    from test_lock_joints import ERD

    path = ERD / "ur_description" / "urdf" / "ur3_robot.urdf"
    bare = load_robot(path)
    on_bus = load_robot(path, bus=BusBox(12.0, (0.25, 0.25, 0.25), mount="side"))
    assert on_bus.camera_frame == bare.camera_frame == "tool0"


def test_check_and_the_manifest_say_what_the_automatic_gains_fly(tmp_path, capsys):
    """A rate asked past the period's: ``breve check`` warns (exit 0: the mission is valid, it flies
    7.672 1/s); a run's manifest records the rates asked and flown."""
    import json

    import breve
    from breve.cli import check_command

    over = ["controller.gains=auto", "controller.rates.bus=50", "inspection.enabled=false"]
    assert check_command(str(SPECS / "inspection_ideal.yaml"), over, quiet=True) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "warning: bus asked at 50 1/s: at 33.3 Hz the fastest this loop can be within 10 % is 7.672 1/s" in err
    from breve.sim.preflight import PreflightWarning

    with pytest.warns(PreflightWarning, match="bus asked at 50 1/s"):  # breve run warns the same line
        breve.run(load_spec(SPECS / "inspection_ideal.yaml", over + ["simulation.duration=1",
                                                               "simulation.termination=duration"]), out=tmp_path / "run")
    gains = json.loads((tmp_path / "run" / "manifest.json").read_text())["controller"]["gains"]
    assert gains["mode"] == "auto" and gains["asked"]["bus"] == 50.0 and gains["delivered"]["bus"] == gains["cap"]
    within("manifest: the cap - 7.672 1/s", abs(gains["cap"] - 7.672), 1e-3, 9.3e-5)
