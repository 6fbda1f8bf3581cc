"""Guidance: the helix orbit, the bus attitude field, the camera aim path and feed-forward."""

from breve.guidance.frames import RotationField, inward_frames
from breve.guidance.helix import Helix, HelixPoint
from breve.guidance.mission import MissionGuidance, Reference, smoothstep

__all__ = [
    "Helix",
    "HelixPoint",
    "MissionGuidance",
    "Reference",
    "RotationField",
    "inward_frames",
    "smoothstep",
]
