"""Circumcentroidal dynamics: Gamma, Gamma_dot, M_breve, C_breve, C_c, reconstruction, force map."""

from breve.dynamics.circumcentroidal import (
    Circumcentroidal,
    circumcentroidal,
    generalized_forces,
    joint_acceleration,
    reduced_acceleration,
)
from breve.dynamics.reconstruction import (
    DampingSchedule,
    Reconstruction,
    ReconstructionTier,
    reconstruct_velocity,
)

__all__ = [
    "Circumcentroidal",
    "DampingSchedule",
    "Reconstruction",
    "ReconstructionTier",
    "circumcentroidal",
    "generalized_forces",
    "joint_acceleration",
    "reconstruct_velocity",
    "reduced_acceleration",
]
