"""A robot's content fingerprint: what per-process caches key a robot's derived values by."""

from __future__ import annotations

import hashlib
import weakref

#: Each robot's fingerprint, made once: a :class:`~breve.model.loader.RobotModel` is immutable
#: (its Pinocchio model is documented as not to be mutated), and a run asks for it three or four
#: times (the start-of-run record's key, the keep-out bodies, the start's clearance).
_MADE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def robot_fingerprint(robot) -> str:
    """sha256 (hex) of the robot's Pinocchio model as serialised text (joints, placements,
    inertias, limits, frames; ~0.3 ms for the reference robot, once per robot) and the frames
    breve reads."""
    try:
        return _MADE[robot]
    except (KeyError, TypeError):   # TypeError: an object that takes no weak reference
        pass
    h = hashlib.sha256(robot.model.saveToString().encode())
    h.update(repr((robot.name, robot.bus_frame, robot.camera_frame, robot.ee_frame)).encode())
    made = h.hexdigest()
    try:
        _MADE[robot] = made
    except TypeError:
        pass
    return made
