"""Control: the CoM law, bus and camera impedance in breve coordinates, the conditioning ramp."""

from breve.control.coordinated import ControlOutput, CoordinatedController
from breve.control.laws import angle_between_deg, attitude_error, com_force, conditioning_ramp, quaternion_error, skew

__all__ = [
    "ControlOutput",
    "CoordinatedController",
    "angle_between_deg",
    "attitude_error",
    "com_force",
    "conditioning_ramp",
    "quaternion_error",
    "skew",
]
