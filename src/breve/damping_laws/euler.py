"""First-order steppers of the reduced velocity: explicit, IMEX, implicit-PD and substepped Euler.

Notation (see ``breve.damping_laws.base``): eq. (1) ``M v_dot = f_explicit - D (v - v_des)``,
``e = v - v_des``, ``mu`` an eigenvalue of ``M^-1 D`` [1/s] (a damping decay rate), ``h`` a
(sub)step [s]. Each class gives its update, the multiplier ``rho(dt mu)`` of the damping mode
``e_dot = -mu e`` and the (P, G) of ``e+ = P e + G f_explicit`` (base eq. (2)).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from breve.errors import SpecError
from breve.damping_laws.base import (
    DampingLaw,
    ReducedDynamics,
    register,
    spd_solve,
)
from breve.damping_laws import _kernel


@register
class ExplicitEuler(DampingLaw):
    """Forward Euler on the reduced velocity (legacy: reproduces the seed's controller).

        v+ = v + dt M^-1 (f_explicit - D (v - v_des))                                    (E1)

    One rhs evaluation and one Cholesky solve with M per step. On the damping mode it gives

        e+ = rho e,   rho = 1 - dt mu                                                     (E2)

    and the seed's regime table (docs/seed_diagnosis.md, "period-2 above dt mu = 2"):

        ============== ================ ============== ==================================
        regime         condition        multiplier     behaviour
        ============== ================ ============== ==================================
        monotone decay 0 < dt mu < 1    0 < rho < 1    stable, no overshoot
        ringing        1 < dt mu < 2    -1 < rho < 0   stable, decaying 2-cycle
        marginal       dt mu = 2        rho = -1       undamped period-2
        unstable       dt mu > 2        rho < -1       growing period-2 -> limit cycle
        ============== ================ ============== ==================================

    Stable iff ``dt < dt* = 2 / mu_max`` (``critical_step``), i.e. ``stability_number < 2``;
    inside that range ``||e||_M`` is non-increasing (``M^-1 D`` is self-adjoint in the M inner
    product). The seed measured ``dt mu_max = 3.84`` at the nominal dt = 0.03 s near a singular
    Gamma (rho = -2.84, closed-loop dominant eigenvalue -2.81): the base-rate ripple. Raising D
    makes it worse. Use ``imex_euler`` instead; this one is kept to reproduce old runs.
    """

    name: ClassVar[str] = "explicit_euler"
    order: ClassVar[int] = 1
    implicit_damping: ClassVar[bool] = False
    implicit_stiffness: ClassVar[bool] = False

    kernel_code: ClassVar[int] = _kernel.EXPLICIT

    ringing_limit: ClassVar[float] = 1.0

    def amplification(self, mu: float, dt: float) -> float:
        return 1.0 - dt * mu

    @property
    def stability_limit(self) -> float:
        return 2.0

    def _linear_maps(self, M, D, S, dt):
        G = dt * spd_solve(M, np.eye(M.shape[0]), "M")
        return np.eye(M.shape[0]) - G @ D, G


@register
class ImexEuler(DampingLaw):
    """IMEX Euler: damping implicit, every other force explicit (the default damping law).

        M (v+ - v) = dt (f_explicit - D (v+ - v_des))                                     (I1)
    <=> (M + dt D)(v+ - v) = dt (f_explicit - D (v - v_des))                               (I2)

    One rhs evaluation and one Cholesky solve with ``M + dt D`` per step. This is the "implicit
    damping" Euler of MuJoCo (doc/computation "Semi-implicit with implicit joint damping") and of
    Brax's generalized pipeline (``M + dt diag(damping)``), with a full SPD D_breve in place of
    their diagonal. On the damping mode

        e+ = rho e,   rho = 1 / (1 + dt mu) in (0, 1]   for every mu >= 0, dt > 0          (I3)

    so it is unconditionally (A- and L-) stable there, monotone, and never rings: no timestep
    bound and no gain re-tuning (the fix of docs/seed_diagnosis.md). ``||e||_M`` never grows:
    from (I1) with f = 0, ``e+^T (M + dt D) e+ = e+^T M e`` so ``||e+||_M <= ||e||_M``. With
    ``f_explicit`` independent of v (no stiffness) it is backward Euler exactly. The stiffness in
    f_explicit stays explicit (semi-implicit through ``x+ = x + dt e+``); see ``implicit_pd``.
    """

    name: ClassVar[str] = "imex_euler"
    order: ClassVar[int] = 1
    implicit_damping: ClassVar[bool] = True
    implicit_stiffness: ClassVar[bool] = False

    kernel_code: ClassVar[int] = _kernel.IMEX

    def amplification(self, mu: float, dt: float) -> float:
        return 1.0 / (1.0 + dt * mu)

    @property
    def stability_limit(self) -> float:
        return math.inf

    def _linear_maps(self, M, D, S, dt):
        W = spd_solve(M + dt * D, np.eye(M.shape[0]), "M + dt D")  # (M + dt D)^-1
        return W @ M, dt * W  # P = I - dt W D = W M


@register
class ImplicitPD(ImexEuler):
    """Implicit damping and implicit linearised stiffness (``x+ = x + dt e+``).

    With ``e+ = v+ - v_des`` and ``S = J_x^T K J_x`` the stiffness force is moved from x to x+:

        M (v+ - v) = dt (f_explicit - D e+ - dt S e+)                                     (P1)
    <=> (M + dt D + dt^2 S)(v+ - v) = dt (f_explicit - D e - dt S e)                       (P2)

    One rhs evaluation and one Cholesky solve per step; ``S = None`` gives eq. (I2) exactly. On
    the linearised closed loop ``x_dot = e, M e_dot = -D e - S x`` (``f_explicit = -S x``) this
    is backward Euler, ``z+ = (I - dt A_c)^-1 z``: unconditionally stable in both the damping
    and the stiffness. Same damping multiplier as ``imex_euler``, rho = 1 / (1 + dt mu).
    """

    name: ClassVar[str] = "implicit_pd"
    order: ClassVar[int] = 1
    implicit_damping: ClassVar[bool] = True
    implicit_stiffness: ClassVar[bool] = True

    kernel_code: ClassVar[int] = _kernel.IMPLICIT_PD

    # amplification and stability_limit: inherited from ImexEuler (same damping multiplier).

    def _linear_maps(self, M, D, S, dt):
        A = M + dt * D if S is None else M + dt * D + (dt * dt) * S
        W = spd_solve(A, np.eye(M.shape[0]), "M + dt D + dt^2 S")
        return W @ M, dt * W  # P = I - dt W (D + dt S) = W M


@register
class ExplicitEulerSubsteps(DampingLaw):
    """N explicit Euler substeps of h = dt / N (a fine-step reference for the damping).

    ``f_explicit`` is frozen over dt; the damping is re-evaluated every substep:

        v_0 = v,  v_{j+1} = v_j + h M^-1 (f_explicit - D (v_j - v_des)),  v+ = v_N        (S1)

    N rhs evaluations and N solves per step (M is factored once). Damping multiplier

        rho = (1 - h mu)^N,   stable iff h mu_max < 2, i.e. dt mu_max < 2 N                 (S2)

    Order 1 in dt: the frozen f_explicit keeps the global error O(dt); only the damping part's
    error constant shrinks by N. Costs N times explicit Euler; use it to check a run, not to fly.

    Args:
        substeps: N >= 1 (spec ``controller.damping_options.substeps``; default 10).
    """

    name: ClassVar[str] = "explicit_euler_substeps"
    order: ClassVar[int] = 1
    implicit_damping: ClassVar[bool] = False
    implicit_stiffness: ClassVar[bool] = False

    def __init__(self, *, substeps: int = 10) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise SpecError(f"substeps must be an integer >= 1, got {substeps!r}",
                            key="controller.damping_options.substeps")
        self.substeps = int(substeps)
        super().__init__()

    @property
    def options(self) -> dict[str, object]:
        return {"substeps": self.substeps}

    kernel_code: ClassVar[int] = _kernel.SUBSTEPS

    def amplification(self, mu: float, dt: float) -> float:
        return (1.0 - dt * mu / self.substeps) ** self.substeps

    @property
    def stability_limit(self) -> float:
        return 2.0 * self.substeps

    @property
    def ringing_limit(self) -> float:
        # (1 - x / N)^N is negative past x = N only for odd N; an even N never alternates at the
        # period, and past 2 N it grows monotonically (the substeps alternate inside the period).
        return float(self.substeps) if self.substeps % 2 else math.inf

    def _linear_maps(self, M, D, S, dt):
        nb = M.shape[0]
        hMinv = (dt / self.substeps) * spd_solve(M, np.eye(nb), "M")
        A = np.eye(nb) - hMinv @ D
        P, G = np.eye(nb), np.zeros((nb, nb))
        for _ in range(self.substeps):  # P_{j+1} = A P_j, G_{j+1} = A G_j + h M^-1
            P, G = A @ P, A @ G + hMinv
        return P, G
