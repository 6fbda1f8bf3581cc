"""The shipped hardware of the reference bus (``bus.thrusters: reference``, ``bus.wheels: reference``).

The reference robot's bus is a 0.115 m cube of 7.05 kg carrying a UR3 (15.68 kg in all,
:mod:`breve.model.reference_robot`): CubeSat-class, so its hardware is CubeSat-class.

Thrusters: twelve 0.25 N ADN-monopropellant thrusters. The specific impulse (230 s) is the
NanoAvionics EPSS C2's (its datasheet's figure 5, as Basilisk's ``simIncludeThruster`` records
it) and the minimum on-time (10 ms) Basilisk's estimate for that class; the thrust is our
sizing, a quarter of the EPSS C2's 1.0 N, measured on the reference mission
(``specs/inspection.yaml``): at 1.0 N the minimum impulse bit (10 mN s), fired 0.3 m
from the system's CoM, kicks the bus by 2 deg within 40 s; at 0.1 N the thrusters run out
(the CoM error reaches 0.2 m) while they also make the torque the 0.004 N m wheels cannot; at
0.25 N the mission passes with the bus within 0.52 deg and the camera within 0.42 mm. The
layout is ours: for each bus axis and sign, two thrusters push along it,
mounted on the opposite face 40 mm either side of its centre along the next axis, so that each
pair gives a pure force when fired together and a pure torque about the third axis when fired
one against its opposite (x pairs offset along y turn about z, y pairs offset along z turn about
x, z pairs offset along x turn about y). Every wrench is reachable with non-negative thrusts.

Wheels: three of the Blue Canyon Technologies RWP015 class on the bus axes (0.015 N m s at
6000 rpm, 0.004 N m: BCT's reaction-wheel datasheet as Basilisk's ``simIncludeRW`` records it),
so a rotor inertia of 0.015 / (6000 rpm) = 2.387e-5 kg m^2. The wheels' mass (0.130 kg each) is
counted in the bus's 7.05 kg; the rotors' spin-axis inertia is carried by the wheel state, not
by the bus body (breve.hardware's docstring).
"""

from __future__ import annotations

import math

#: Half the reference bus's edge [m]: thrusters sit on its faces.
HALF_SIDE = 0.115 / 2.0
#: Offset of each thruster from its face's centre [m] (the torque arm of a pair).
ARM = 0.04

THRUSTER = {"max_force": 0.25, "min_on_time": 0.010, "isp": 230.0}
WHEEL = {"rotor_inertia": 0.015 / (6000.0 * math.pi / 30.0), "max_speed_rpm": 6000.0, "max_torque": 0.004}


def reference_thrusters() -> list[dict]:
    """The twelve thrusters of the reference bus, as ``bus.thrusters`` entries."""
    out = []
    for axis in range(3):
        offset_axis = (axis + 1) % 3
        for sign in (1.0, -1.0):
            for side in (1.0, -1.0):
                position = [0.0, 0.0, 0.0]
                position[axis] = -sign * HALF_SIDE      # on the face opposite to the push
                position[offset_axis] = side * ARM
                direction = [0.0, 0.0, 0.0]
                direction[axis] = sign
                out.append({"position": position, "direction": direction, **THRUSTER})
    return out


def reference_wheels() -> list[dict]:
    """The three wheels of the reference bus, on the bus axes, as ``bus.wheels`` entries."""
    return [{"axis": [1.0 if i == j else 0.0 for j in range(3)], **WHEEL} for i in range(3)]
