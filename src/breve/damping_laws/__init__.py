"""Damping laws: steppers of the reduced ("breve") velocity over one control period (the
controller's discretisation of its damping; not the plant's integrator). The controller gives the
split, the damping law owns dt.

    M v_dot = f_explicit - D (v - v_des)          (ReducedDynamics; continuous time)
    v+ = get_damping_law(name).step(sys, dt)       (dt in [s])

Registered names (``LAW_NAMES``; specs name them through ``controller.damping``: explicit, implicit,
implicit_pd, explicit_substeps; default ``"imex_euler"``, controller.damping: implicit):

    explicit_euler           forward Euler, rho = 1 - dt mu, stable iff dt mu_max < 2 (legacy)
    imex_euler               damping implicit, rho = 1 / (1 + dt mu), unconditionally stable
    implicit_pd              damping and linearised stiffness S implicit (imex when S is None)
    explicit_euler_substeps  N explicit substeps, stable iff dt mu_max < 2 N (reference)

``stability_number(M, D, dt) = dt mu_max`` and ``critical_step(M, D) = 2 / mu_max`` diagnose the
damping mode; ``DampingLaw.error_map`` gives the linearised closed-loop map of [x_tilde; e].
"""

from breve.damping_laws import euler as _euler  # noqa: F401  (fills the registry)
from breve.damping_laws.base import (
    DampingLaw,
    ReducedDynamics,
    get_damping_law,
    register,
    registered_names,
)
from breve.damping_laws.euler import ExplicitEuler, ExplicitEulerSubsteps, ImexEuler, ImplicitPD
from breve.damping_laws.stability import critical_step, max_damping_rate, stability_number

#: Names of the built-in damping laws (``registered_names()`` also sees later ``@register`` calls).
LAW_NAMES: tuple[str, ...] = registered_names()

__all__ = [
    "LAW_NAMES",
    "ExplicitEuler",
    "ExplicitEulerSubsteps",
    "ImexEuler",
    "ImplicitPD",
    "DampingLaw",
    "ReducedDynamics",
    "critical_step",
    "get_damping_law",
    "max_damping_rate",
    "register",
    "registered_names",
    "stability_number",
]
