"""The plant interface (breve.sim.plants.record): every plant returns the same record, and the
mission loop flies any plant that keeps the interface, one it has never seen included."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import DIAGONAL, SPECS, short

from breve.dynamics import circumcentroidal
from breve.inspection import load_target
from breve.model import load_robot
from breve.sim.loop import prepare, simulate
from breve.sim.plants import PlantRecord
from breve.spec import load_spec


def _mission(*overrides):
    spec = load_spec(SPECS / "inspection_ideal.yaml", ["inspection.enabled=false", *short(2), *overrides])
    robot = load_robot(spec.robot.model)
    return spec, robot, load_target(spec.target)


@pytest.mark.parametrize("overrides", [[], ["plant.backend=mujoco"], ["plant.model=reduced", *DIAGONAL]],
                         ids=["pinocchio", "mujoco", "reduced"])
def test_every_plant_returns_the_same_record(overrides):
    """One period from the start on each plant: a PlantRecord with the state's and the robot's
    shapes, boolean limit flags, and the seed's plant's reconstruction under its own keys."""
    spec, robot, target = _mission(*overrides)
    setup = prepare(spec, robot, target)
    dyn = circumcentroidal(robot, setup.q0, setup.v0)
    decision = setup.controller.decide(dyn, setup.guidance.start(), dyn.com, dyn.v_c)
    rec = setup.plant.advance(setup.q0, setup.v0, dyn, decision, spec.controller.dt)
    assert isinstance(rec, PlantRecord)
    n = robot.n_arm
    assert rec.q.shape == (robot.nq,) and rec.v.shape == (robot.nv,) and rec.tau_applied.shape == (robot.nv,)
    assert rec.F_applied.shape == (9 + n - 6,)
    for flags, size in ((rec.thrust_saturated, 3), (rec.wheel_saturated, 3), (rec.joint_saturated, n),
                        (rec.speed_limited, n)):
        assert flags.shape == (size,) and flags.dtype == bool
    assert rec.substeps >= 1 and rec.limit_stopped == 0
    assert set(rec.diagnostics) == ({"recon_tier", "recon_damping", "rate_clipped"} if setup.plant.name == "reduced"
                                    else set())


class _Counting:
    """A plant the loop has never seen: Pinocchio's, counting its periods in a diagnostic."""

    name, backend, integrator_name = "counting", "pinocchio", "rk4"

    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def advance(self, q, v, dyn, decision, dt):
        self.calls += 1
        return dataclasses.replace(self.inner.advance(q, v, dyn, decision, dt), diagnostics={"periods": self.calls})


def test_the_loop_flies_a_plant_it_has_never_seen_through_the_interface():
    """The loop branches on no plant's kind: a wrapped plant flies the same states, bit for bit,
    and its own diagnostic reaches the run's records."""
    spec, robot, target = _mission()
    plain, wrapped = [], []
    simulate(spec, robot, target, sink=plain.append)
    setup = prepare(spec, robot, target)
    setup = dataclasses.replace(setup, plant=_Counting(setup.plant))
    out = simulate(spec, robot, target, sink=wrapped.append, setup=setup)
    assert out.status == "complete" and len(wrapped) == len(plain) == out.n_steps
    for a, b in zip(plain, wrapped):
        np.testing.assert_array_equal(a["q"], b["q"])
        np.testing.assert_array_equal(a["tau_held"], b["tau_held"])
    assert [r["periods"] for r in wrapped] == list(range(1, out.n_steps + 1))


def test_a_plant_that_declares_no_carried_state_flies_without_checkpoints():
    """A plant of one's own without ``carried_state()``: the mission flies it, writes no mission
    state (``checkpoint()`` is None, so a resume would say there is no checkpoint), and asking for
    the state names the part."""
    from breve.sim.loop import Mission

    spec, robot, target = _mission()
    setup = prepare(spec, robot, target)
    setup = dataclasses.replace(setup, plant=_Counting(setup.plant))
    mission = Mission(spec, robot, setup)
    assert mission.step() is not None and mission.k == 1
    assert not mission.checkpointable and mission.checkpoint() is None
    with pytest.raises(TypeError, match="the mission's plant does not declare its carried state"):
        mission.state()
