"""R7 of docs/reliability.md: with damping only (no stiffness, no CoM force), kinetic energy never
grows under IMEX, and grows under explicit Euler past dt mu_max = 2 (the negative control). Checked
at every step on the real robot, through the mission's own controller and plant."""

from __future__ import annotations

import numpy as np
from tolerance import within

from breve.control import CoordinatedController
from breve.dynamics import circumcentroidal
from breve.guidance import MissionGuidance
from breve.inspection import SphereTarget
from breve.damping_laws import critical_step, get_damping_law
from breve.model import load_robot
from breve.sim.initial import initial_state
from breve.sim.plants import ReducedPlant
from breve.spec import load_spec


def _passive_energy_history(integrator: str, dt: float | None = 0.03, steps: int = 300) -> np.ndarray:
    """Reduced kinetic energy 0.5 v_breve^T M_breve v_breve over a passive run: mode ``com`` (no
    stiffness, v_des = 0) with zero CoM gains and a reference at rest (so f_c = 0 and the CoM's
    own energy is constant), no wheel limit. ``dt=None`` takes 0.8 of the critical step."""
    spec = load_spec({"controller": {"mode": "com", "com": {"K": 0.0, "D": 0.0},
                                     "base": {"torque_limit": None}},
                      "integrator": {"name": integrator}})
    robot = load_robot("ur3_box")
    guidance = MissionGuidance(SphereTarget(1.0), spec.guidance, samples=2001)
    ref = guidance.start()  # s_dot = 0: v_cd = a_cd = 0 and zero reference rates
    q, v = initial_state(robot, ref, spec.guidance.camera.standoff)
    rng = np.random.default_rng(5)
    v = 0.05 * rng.standard_normal(robot.nv)
    controller = CoordinatedController(spec.controller, spec.guidance.camera.standoff)
    plant = ReducedPlant(robot, get_damping_law(integrator), spec.controller)
    data = robot.create_data()
    if dt is None:
        dyn = circumcentroidal(robot, q, v, data)
        ctrl = controller.compute(dyn, ref, 1.0)
        dt = 0.8 * critical_step(ctrl.reduced.M, ctrl.reduced.D)
        controller.reset()
    energy = []
    for _ in range(steps):
        dyn = circumcentroidal(robot, q, v, data)
        energy.append(0.5 * dyn.v_breve @ dyn.M_breve @ dyn.v_breve)
        ctrl = controller.compute(dyn, ref, dt)
        assert not np.any(ctrl.f_c_W)
        step = plant.step(q, v, dyn, ctrl, dt)
        q, v = step.q, step.v
    return np.array(energy)


def test_imex_never_gains_kinetic_energy_with_damping_only():
    E = _passive_energy_history("imex_euler")
    growth = np.max(np.diff(E) / E[:-1])
    # Measured: every step loses energy (largest relative change -0.058), E(300)/E(0) = 1.5e-10.
    within("max per-step relative KE growth under imex_euler", max(growth, 0.0), 1e-9, measured=0.0)
    assert E[-1] < 0.05 * E[0]


def test_explicit_euler_gains_energy_past_its_limit():
    """Negative control: dt mu_max = 3.86 > 2 (bus mode): the energy must grow."""
    E = _passive_energy_history("explicit_euler", steps=12)  # measured E(12)/E(0) = 7e10
    assert E[-1] > 10 * E[0], f"explicit Euler past its limit should pump energy, got {E[-1] / E[0]:.3g}x"


def test_explicit_euler_below_its_limit_dissipates():
    E = _passive_energy_history("explicit_euler", dt=None, steps=400)  # measured E(400)/E(0) = 0.019
    assert E[-1] < 0.05 * E[0]
    assert np.all(np.diff(E) <= 1e-9 * E[:-1])  # and monotone there too (max change -0.007)
