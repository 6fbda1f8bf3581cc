"""Inspection targets (and, later, camera frustum and coverage)."""

from breve.inspection.targets import SphereTarget, load_target

__all__ = ["SphereTarget", "load_target"]
