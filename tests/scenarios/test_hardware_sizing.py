"""The bus hardware's sizing, as the README's "Flyable bus hardware" section quotes it (slow: one
whole reference mission per row, ~35 s each).

The wheels' capacity sets the margin and their torque the pointing (they absorb the torque each
minimum thruster pulse leaves about the CoM); heavier arms on the same hardware.
"""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

import breve
from breve.hardware.presets import reference_wheels
from breve.spec import load_spec
from breve.spec.bus_hardware import WheelSpec
from tolerance import within

SPECS = Path(__file__).resolve().parents[2] / "specs"


def _wheels(inertia: float, torque: float) -> list[WheelSpec]:
    out = copy.deepcopy(reference_wheels())
    for w in out:
        w["rotor_inertia"] *= inertia
        w["max_torque"] *= torque
    return [WheelSpec(**w) for w in out]


#: (rotor inertia factor, torque factor) -> measured (momentum / capacity, bus pointing max [deg], passed)
WHEELS = {(1.0, 1.0): (0.159, 0.52, True), (0.25, 1.0): (0.640, 0.52, True),
          (1.0, 0.5): (0.161, 1.21, False), (1.0, 2.0): (0.159, 0.023, True)}


@pytest.mark.slow
@pytest.mark.parametrize("inertia, torque", sorted(WHEELS))
def test_the_wheels_capacity_sets_the_margin_and_their_torque_the_pointing(tmp_path, inertia, torque):
    fraction, pointing, passed = WHEELS[(inertia, torque)]
    spec = load_spec(SPECS / "inspection.yaml")
    spec = spec.model_copy(update={"bus": spec.bus.model_copy(update={"wheels": _wheels(inertia, torque)})})
    res = breve.run(spec, out=tmp_path / "run")
    card = res.scorecard
    assert res.status == "complete" and card.passed is passed, card.render()
    within("wheel momentum / capacity", abs(card.row("wheel_momentum_capacity").value - fraction), 0.005, 4e-4)
    within("bus pointing max [deg], relative", abs(card.row("bus_pointing_error_max").value / pointing - 1), 0.05,
           3e-3)


#: robot -> measured (momentum / capacity, propellant [kg], largest duty, passed)
ARMS = {"ur5_box": (0.54, 0.098, 0.46, True), "ur3_7_box": (0.24, 0.079, 0.38, True),
        "xarm7_box": (0.74, 0.157, 0.70, False)}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ARMS))
def test_heavier_arms_on_the_reference_hardware(tmp_path, name):
    fraction, propellant, duty, passed = ARMS[name]
    res = breve.run(SPECS / "inspection.yaml", out=tmp_path / name, overrides=[f"robot.model={name}"])
    card = res.scorecard
    assert res.status == "complete" and card.passed is passed, card.render()
    if not passed:
        assert [r.name for r in card.rows if r.status == "fail"] == ["thruster_duty_max"]
    within("wheel momentum / capacity", abs(card.row("wheel_momentum_capacity").value - fraction), 0.01, 5e-3)
    within("propellant [kg]", abs(card.row("propellant_total").value - propellant), 0.002, 5e-4)
    within("largest thruster duty", abs(card.row("thruster_duty_max").value - duty), 0.01, 5e-3)


@pytest.mark.slow
def test_the_reference_mission_on_hardware_passes_on_mujoco(tmp_path):
    """`make demo` with `--set plant.backend=mujoco`: the rotors as MuJoCo bodies fly the same
    mission, with the Pinocchio plant's numbers to the digits the README gives (0.159 of the wheels'
    capacity, camera max 0.42 mm, bus max 0.52 deg)."""
    res = breve.run(SPECS / "inspection.yaml", out=tmp_path / "mujoco", overrides=["plant.backend=mujoco"])
    card = res.scorecard
    assert res.status == "complete" and card.passed, card.render()
    within("MuJoCo: wheel momentum / capacity", abs(card.row("wheel_momentum_capacity").value - 0.159), 0.005,
           2e-4)
    within("MuJoCo: camera position max [m]", abs(card.row("camera_position_error_max").value - 4.22e-4), 2e-5,
           4e-8)
    within("MuJoCo: bus pointing max [deg], relative", abs(card.row("bus_pointing_error_max").value / 0.521 - 1),
           0.05, 3e-4)
