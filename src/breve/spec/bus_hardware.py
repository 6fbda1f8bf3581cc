"""The bus's actuator hardware in the spec (``bus``): thrusters, reaction wheels, propellant,
and the flight software that drives them (allocation, pulse modulation, momentum management).

With ``bus.thrusters`` and ``bus.wheels`` null (the default) the bus flies the idealised
actuators of :mod:`breve.control.digital`: a force per bus axis either way and a torque limit
per bus axis, with no wheel state. With both given the plant carries the wheels' momentum as
state and fires the thrusters in pulses (:mod:`breve.hardware`).

The shipped layout ``reference`` is for the reference robot's 0.115 m bus; where each number
comes from is in :mod:`breve.hardware.presets`.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, field_validator, model_serializer, model_validator

from breve.spec.schema_base import NonNegFloat, PositiveFloat, StrictModel, Vec3, nonzero_vector


class ThrusterSpec(StrictModel):
    """One thruster: it pushes the bus along ``direction`` at ``position``, one way only."""

    position: Vec3 = Field(..., description="where the thrust acts, bus frame [m]")
    direction: Vec3 = Field(..., description="direction of the force on the bus, bus frame (normalised)")
    max_force: PositiveFloat = Field(..., description="thrust while firing [N]")
    min_on_time: NonNegFloat = Field(..., description="shortest pulse the valve can fire [s]")
    isp: PositiveFloat = Field(..., description="specific impulse [s]")

    @field_validator("direction")
    @classmethod
    def _nonzero(cls, v):
        return nonzero_vector(v, "direction")


class WheelSpec(StrictModel):
    """One reaction wheel: a rotor spinning about ``axis`` (bus frame) driven by its motor."""

    axis: Vec3 = Field(..., description="spin axis, bus frame (normalised)")
    rotor_inertia: PositiveFloat = Field(..., description="rotor inertia about the spin axis [kg m^2]")
    max_speed_rpm: PositiveFloat = Field(..., description="rotor speed limit relative to the bus [rpm]")
    max_torque: PositiveFloat = Field(..., description="motor torque limit [N m]")

    @field_validator("axis")
    @classmethod
    def _nonzero(cls, v):
        return nonzero_vector(v, "axis")

    @property
    def capacity(self) -> float:
        """Momentum at the speed limit, ``J Omega_max`` [N m s]."""
        return self.rotor_inertia * self.max_speed_rpm * math.pi / 30.0


class AllocationSpec(StrictModel):
    """How the law's bus wrench becomes thruster on-times and wheel torques (breve.hardware.allocation)."""

    modulation: Literal["remainder", "none"] = Field(
        "remainder", description="pulses below a thruster's min_on_time: 'remainder' carries the on-time not "
        "fired to the next period (the mean impulse is kept); 'none' fires whatever the allocation asks")
    force_weight: PositiveFloat = Field(1.0e4, description="weight of the force residual [1/N^2]")
    torque_weight: PositiveFloat = Field(1.0e6, description="weight of the bus torque residual [1/(N m)^2]")
    thruster_torque_weight: PositiveFloat = Field(
        1.0, description="weight of the thrusters' torque against its target (the force's moment about the "
        "system CoM and the momentum dump) [1/(N m)^2]; well below torque_weight, so the wheels take the rest")
    propellant_weight: PositiveFloat = Field(1.0e-6, description="weight of the thruster forces [1/N^2]")


class MomentumSpec(StrictModel):
    """Momentum management: thruster torque against the wheels' stored momentum."""

    gain: NonNegFloat = Field(0.2, description="dump rate [1/s]: the thrusters' torque -gain (h - set_point) "
                              "in bus axes; 0 = no dumping")
    set_point: Vec3 = Field([0.0, 0.0, 0.0], description="wheel momentum held, bus axes [N m s]; the wheels "
                            "start there")


class BusHardwareSpec(StrictModel):
    thrusters: Literal["reference"] | list[ThrusterSpec] | None = Field(
        None, description="the thruster set: 'reference' (the shipped 12-thruster layout) or a list; null = the "
        "idealised per-axis force of controller.base.thrust_limit")
    wheels: Literal["reference"] | list[WheelSpec] | None = Field(
        None, description="the reaction wheels: 'reference' (three orthogonal wheels) or a list; null = the "
        "idealised per-axis torque of controller.base.torque_limit")
    propellant_mass: PositiveFloat = Field(
        0.2, description="propellant budget on board [kg] (gated; our default: twice the 98 g the UR5 burns on "
        "the reference mission, the reference UR3 56 g)")
    allocation: AllocationSpec = AllocationSpec()
    momentum: MomentumSpec = MomentumSpec()

    @model_validator(mode="after")
    def _both_or_neither(self):
        if (self.thrusters is None) != (self.wheels is None):
            given, missing = ("thrusters", "wheels") if self.wheels is None else ("wheels", "thrusters")
            raise ValueError(f"bus.{given} needs bus.{missing} as well (the allocation drives both): give both, "
                             f"e.g. bus.{missing}: reference, or neither")
        return self

    @property
    def enabled(self) -> bool:
        """Whether the bus flies its hardware (thrusters and wheels) rather than ideal actuators."""
        return self.thrusters is not None

    @model_serializer(mode="wrap")
    def _omit_ideal(self, handler):
        # An idealised bus dumps (and hashes) as before the section existed.
        data = handler(self)
        return data if self.enabled else {}
