"""Steppers of the reduced ("breve") velocity: the controller gives the split, integrators own dt.

    M v_dot = f_explicit - D (v - v_des)          (ReducedDynamics; continuous time)
    v+ = get_integrator(name).step(sys, dt)       (dt in [s])

Registered names (``INTEGRATORS``; specs use ``integrator.name``, default ``"imex_euler"``):

    explicit_euler           forward Euler, rho = 1 - dt mu, stable iff dt mu_max < 2 (legacy)
    imex_euler               damping implicit, rho = 1 / (1 + dt mu), unconditionally stable
    implicit_pd              damping and linearised stiffness S implicit (imex when S is None)
    explicit_euler_substeps  N explicit substeps, stable iff dt mu_max < 2 N (reference)

``stability_number(M, D, dt) = dt mu_max`` and ``critical_step(M, D) = 2 / mu_max`` diagnose the
damping mode; ``Integrator.error_map`` gives the linearised closed-loop map of [x_tilde; e].
"""

from breve.integrators import euler as _euler  # noqa: F401  (fills the registry)
from breve.integrators.base import (
    Integrator,
    ReducedDynamics,
    get_integrator,
    register,
    registered_names,
)
from breve.integrators.euler import ExplicitEuler, ExplicitEulerSubsteps, ImexEuler, ImplicitPD
from breve.integrators.stability import critical_step, max_damping_rate, stability_number

#: Names of the built-in integrators (``registered_names()`` also sees later ``@register`` calls).
INTEGRATORS: tuple[str, ...] = registered_names()

__all__ = [
    "INTEGRATORS",
    "ExplicitEuler",
    "ExplicitEulerSubsteps",
    "ImexEuler",
    "ImplicitPD",
    "Integrator",
    "ReducedDynamics",
    "critical_step",
    "get_integrator",
    "max_damping_rate",
    "register",
    "registered_names",
    "stability_number",
]
