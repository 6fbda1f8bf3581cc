"""Diagnostics: prove or refute a numerical ripple from a run directory (the seed's evidence)."""

from breve.diagnostics.causal import CausalResult, Experiment, causal, causal_step
from breve.diagnostics.diagnose import (
    SIGNALS,
    VERDICTS,
    Diagnosis,
    DiagnosisError,
    check_window,
    classify,
    diagnose,
    parse_window,
    window_end,
)
from breve.diagnostics.signals import (
    DirectionEvidence,
    JumpDirection,
    JumpStats,
    direction_evidence,
    jump_directions,
    jump_stats,
    lag1,
)
from breve.diagnostics.theory import (
    MapEigen,
    StepTheory,
    dominant_eigen,
    linear_stiffness,
    theory_at,
    theory_from_matrices,
)

__all__ = [
    "CausalResult",
    "causal",
    "causal_step",
    "check_window",
    "classify",
    "SIGNALS",
    "VERDICTS",
    "Diagnosis",
    "DiagnosisError",
    "DirectionEvidence",
    "Experiment",
    "JumpDirection",
    "JumpStats",
    "MapEigen",
    "StepTheory",
    "diagnose",
    "direction_evidence",
    "dominant_eigen",
    "jump_directions",
    "jump_stats",
    "lag1",
    "linear_stiffness",
    "parse_window",
    "theory_at",
    "theory_from_matrices",
    "window_end",
]
