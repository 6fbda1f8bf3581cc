"""The robots breve ships, on the reference mission at the diagonal gains (``controller.gains:
spec``, the seed's; the automatic ones are tests/scenarios/test_any_arm.py's): the period map before
the flight and the gates after it (the README's table under "The loop as flown").

Before: the closed-loop period map at the start and at 24 points along the path; on every robot the
largest multiplier is the CoM channel's, whose zero-order hold depends only on the robot's mass.
After: every default gate passes. About 2.5 minutes (five missions of 655 s).
"""

from __future__ import annotations

import numpy as np
import pytest

import breve
from breve.diagnostics.period_map import path_period_maps, start_period_map
from breve.inspection import load_target
from breve.model import robot_from_spec
from breve.sim.loop import prepare
from breve.spec import load_spec

from conftest import DIAGONAL, SPECS
from ideal_bus import failed_besides_the_wheels
from tolerance import within

ROBOTS = ("ur3_box", "ur3_7_box", "ur5_box", "ur10_box", "xarm7_box")
#: (camera position max [mm], keep-out min [m]) measured on the reference mission (README).
MEASURED = {"ur3_box": (0.47, 0.689), "ur3_7_box": (0.47, 0.689), "ur5_box": (1.02, 0.669),
            "ur10_box": (1.99, 0.654), "xarm7_box": (0.81, 0.687)}


def _com_zoh(spec, mass: float) -> float:
    dt, K, D = spec.controller.dt, spec.controller.com.K, spec.controller.com.D
    A = np.array([[1 - dt * dt * K / (2 * mass), dt - dt * dt * D / (2 * mass)], [-dt * K / mass, 1 - dt * D / mass]])
    return float(np.abs(np.linalg.eigvals(A)).max())


@pytest.mark.parametrize("name", ROBOTS)
def test_the_period_map_before_the_flight_is_the_com_channels(name):
    """Fast: no flight. Measured radii at the start: 0.99809 (ur3_box, ur3_7_box), 0.99927 (ur5_box),
    0.99959 (ur10_box), 0.99905 (xarm7_box)."""
    spec = load_spec(SPECS / "inspection_ideal.yaml", [f"robot.model={name}", "inspection.enabled=false", *DIAGONAL])
    robot = robot_from_spec(spec.robot)
    setup = prepare(spec, robot, load_target(spec.target))
    start = start_period_map(spec, setup, robot)
    assert start.task(0) == "CoM"
    within(f"{name}: start radius - the CoM's zero-order hold", abs(start.radius - _com_zoh(spec, robot.mass)), 1e-8,
           1.3e-10)


@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_each_shipped_robot_flies_the_reference_mission_to_its_gates(name, tmp_path):
    spec = load_spec(SPECS / "inspection_ideal.yaml", [f"robot.model={name}", *DIAGONAL])
    robot = robot_from_spec(spec.robot)
    along = path_period_maps(spec, prepare(spec, robot, load_target(spec.target)), robot)
    assert set(along.task) == {"CoM"} and along.radius.max() < 1.0  # measured 0.99809-0.99959
    res = breve.run(spec, out=tmp_path / name)
    assert res.status == "complete" and not failed_besides_the_wheels(res.scorecard), res.scorecard.render()
    # the README's table: camera position max [mm] and keep-out min [m], as measured
    cam_mm, keep_out = MEASURED[name]
    card = res.scorecard
    within(f"{name}: camera position max [mm]", abs(1000 * card.row("camera_position_error_max").value - cam_mm), 0.05,
           2.4e-3)  # the table's rounding
    within(f"{name}: keep-out min [m]", abs(card.row("keep_out_min").value - keep_out), 0.005, 3.5e-4)
