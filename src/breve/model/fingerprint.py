"""A robot's content fingerprint: what per-process caches key a robot's derived values by."""

from __future__ import annotations

import hashlib


def robot_fingerprint(robot) -> str:
    """sha256 (hex) of the robot's Pinocchio model as serialised text (joints, placements,
    inertias, limits, frames; ~0.3 ms for the reference robot) and the frames breve reads."""
    h = hashlib.sha256(robot.model.saveToString().encode())
    h.update(repr((robot.name, robot.bus_frame, robot.camera_frame, robot.ee_frame)).encode())
    return h.hexdigest()
