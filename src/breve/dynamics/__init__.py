"""Circumcentroidal dynamics: Gamma, Gamma_dot, M_breve, C_breve, C_c, reconstruction, force map."""

from breve.dynamics.circumcentroidal import (
    Circumcentroidal,
    circumcentroidal,
    gamma_rate_corrected,
    generalized_forces,
    joint_acceleration,
    reduced_acceleration,
)
from breve.dynamics.reconstruction import (
    DampingSchedule,
    Reconstruction,
    ReconstructionTier,
    project_momentum,
    reconstruct_velocity,
)

__all__ = [
    "Circumcentroidal",
    "DampingSchedule",
    "Reconstruction",
    "ReconstructionTier",
    "circumcentroidal",
    "gamma_rate_corrected",
    "generalized_forces",
    "joint_acceleration",
    "project_momentum",
    "reconstruct_velocity",
    "reduced_acceleration",
]
