"""Inspection targets. Today: an analytic sphere placeholder; meshes come with coverage."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from breve.errors import SpecError


@dataclass(frozen=True)
class SphereTarget:
    """A sphere of radius ``radius`` [m] centred at the world origin."""

    radius: float

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest origin-centred sphere holding the target [m]."""
        return self.radius

    def aim_points(self, points_W: np.ndarray) -> np.ndarray:
        """Surface points hit by rays cast from ``points_W`` (N, 3) toward the centre, (N, 3) [m]."""
        p = np.asarray(points_W, dtype=float)
        return self.radius * p / np.linalg.norm(p, axis=-1, keepdims=True)


def load_target(spec) -> SphereTarget:
    """The target a ``TargetSpec`` names."""
    if spec.mesh == "sphere":
        return SphereTarget(spec.radius)
    raise SpecError(
        f"mesh targets are not available yet (got {spec.mesh!r}); use 'sphere'",
        key="target.mesh",
    )
