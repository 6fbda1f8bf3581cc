"""Plants: how the robot moves over one control period under what the controller decided.

Kept apart from the digital controller (:mod:`breve.control.digital`), as Drake keeps a
continuous system, a discrete controller and an integrator apart:

``multibody`` (:class:`PinocchioPlant`, or :class:`~breve.sim.plants.mujoco_backend.MujocoPlant`
    with ``plant.backend: mujoco``): the robot's free-flying dynamics under the held actuator
    commands, at the plant's own step with the plant's own integrator.
``reduced`` (:class:`ReducedPlant`): the seed system's plant, where the controller's
    discretised closed loop plays the robot; kept to reproduce the seed.

Every plant is a :class:`~breve.sim.plants.record.Plant`: ``advance(q, v, dyn, decision, dt)``
returns a :class:`~breve.sim.plants.record.PlantRecord` (the new state, the force applied, the
actuators at a limit, substeps, joint-stop events, its own diagnostics), and ``name``,
``backend`` and ``integrator_name`` say what it is. The mission loop reads only the record.
"""

from __future__ import annotations

from breve.errors import SpecError
from breve.sim.plants.multibody import (
    DEFAULT_SUBSTEPS,
    MultibodyStep,
    PinocchioPlant,
    default_plant_step,
    substeps_of,
)
from breve.sim.plants.record import Plant, PlantRecord, held_record
from breve.sim.plants.reduced import PlantStep, ReducedPlant


def plant_step(spec) -> float:
    """The plant step [s] of a mission spec (``plant.dt``, or the default for its period)."""
    if spec.plant.model == "reduced":
        return spec.controller.dt
    return spec.plant.dt if spec.plant.dt is not None else default_plant_step(spec.controller.dt)


def make_plant(spec, robot, damping):
    """The plant a mission spec asks for.

    Args:
        spec: the ``MissionSpec``.
        robot: the robot model.
        damping: the controller's damping law (the reduced plant steps with it).

    Raises:
        SpecError: a backend that cannot load this robot (key ``plant.backend``).
    """
    p = spec.plant
    if p.model == "reduced":
        return ReducedPlant(robot, damping, spec.controller, p.momentum_projection)
    h = plant_step(spec)
    integrator = p.integrator or "rk4"
    if p.backend == "pinocchio":
        return PinocchioPlant(robot, h, integrator)
    from breve.hardware.layout import bus_hardware
    from breve.sim.plants.mujoco_backend import MujocoPlant

    try:
        hardware = bus_hardware(spec.bus)   # the wheels are rotor bodies in the MJCF
    except ValueError as exc:
        raise SpecError(str(exc), key="bus") from None
    return MujocoPlant(robot, h, integrator, hardware)


__all__ = [
    "DEFAULT_SUBSTEPS",
    "MultibodyStep",
    "PinocchioPlant",
    "Plant",
    "PlantRecord",
    "PlantStep",
    "ReducedPlant",
    "default_plant_step",
    "held_record",
    "make_plant",
    "plant_step",
    "substeps_of",
]
