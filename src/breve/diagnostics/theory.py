"""Theory-side evidence, rebuilt from a run's own spec and logged configuration.

At a logged step ``k`` we rebuild ``M_breve(q_k)``, the damping ``D_breve`` the controller used
(its gains after the conditioning ramp on the rebuilt ``s_min_G``), the damping rates
``mu_i = eig(M_breve^-1 D_breve)``, the run's damping law's own facts at the fastest rate (its
stability limit, multiplier and critical period, from :class:`~breve.damping_laws.DampingLaw`:
``dt* = 2 / mu_max`` for explicit damping, ``2 N / mu_max`` for N explicit substeps, none for the
implicit laws), and the linearised
discrete map of ``[x_tilde; e]`` (``DampingLaw.error_map``) for the run's integrator and, for
comparison, for ``imex_euler``. The map's stiffness is ``K_lin = J_x^T K J_x`` with ``J_x`` at zero
task error (``0.5 I`` on both attitude blocks): the linearisation about the reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from breve.control import CoordinatedController
from breve.dynamics import circumcentroidal
from breve.damping_laws import DampingLaw, get_damping_law


@dataclass(frozen=True)
class MapEigen:
    """Dominant (largest-modulus) eigenvalue of a discrete map and its eigenvector's velocity part."""

    value: complex
    velocity_direction: np.ndarray  # (nb,) unit, real part of the eigenvector's e-block

    @property
    def is_real(self) -> bool:
        return abs(self.value.imag) <= 1e-9 * max(1.0, abs(self.value))

    def as_dict(self) -> dict:
        return {"re": float(self.value.real), "im": float(self.value.imag), "abs": float(abs(self.value)),
                "real": self.is_real}


def dominant_eigen(A: np.ndarray, nb: int) -> MapEigen:
    """Dominant eigenpair of a (2nb, 2nb) map of ``[x; e]``."""
    w, V = np.linalg.eig(A)
    i = int(np.argmax(np.abs(w)))
    e = V[nb:, i]
    # Fix the arbitrary complex phase so the velocity part is as real as possible.
    k = int(np.argmax(np.abs(e)))
    e = (e * np.exp(-1j * np.angle(e[k]))).real
    n = np.linalg.norm(e)
    return MapEigen(complex(w[i]), e / n if n > 0 else e)


@dataclass(frozen=True)
class StepTheory:
    """Theory at one logged step.

    Attributes:
        step, t: index and time [s] of the logged state used.
        s_min_G: rebuilt sigma_min(Gamma).
        gamma: conditioning ramp value at that s_min_G.
        mu: (nb,) damping rates eig(M_breve^-1 D_breve), ascending [1/s].
        dt: the run's step [s].
        map_run: dominant eigenpair of the run integrator's map.
        map_imex: the same for ``imex_euler``.
        M_breve, D_breve: (nb, nb) the rebuilt matrices.
        law: the analysed damping law (an :class:`~breve.damping_laws.DampingLaw`), whose facts
            ``stability_limit``, ``multiplier``, ``critical_dt`` and ``ringing_limit`` read.
    """

    step: int
    t: float
    s_min_G: float
    gamma: float
    mu: np.ndarray
    dt: float
    map_run: MapEigen
    map_imex: MapEigen
    M_breve: np.ndarray
    D_breve: np.ndarray
    law: DampingLaw

    @property
    def mu_max(self) -> float:
        return float(self.mu[-1])

    @property
    def dt_mu_max(self) -> float:
        return self.dt * self.mu_max

    @property
    def stability_limit(self) -> float:
        """The law's supremum of stable ``dt * mu`` (2 explicit, 2 N substeps, inf implicit)."""
        return self.law.stability_limit

    @property
    def ringing_limit(self) -> float:
        """The law's ``dt * mu`` past which the fastest mode alternates sign (1 explicit)."""
        return self.law.ringing_limit

    @property
    def multiplier(self) -> float:
        """The law's damping multiplier of the fastest mode per period (``1 - dt mu_max`` explicit)."""
        return float(self.law.amplification(self.mu_max, self.dt))

    @property
    def past_limit(self) -> bool:
        """The fastest mode is past the law's stability limit."""
        return self.dt_mu_max > self.stability_limit

    @property
    def critical_dt(self) -> float:
        """The law's critical period for the fastest mode [s] (``2 / mu_max`` explicit; inf for a
        law without a limit): the law is stable on its model iff ``dt < critical_dt``."""
        return self.law.critical_period(self.mu_max)


#: ``J_x^T diag(K) J_x`` at zero task error (the diagonal gains' linearised stiffness).
linear_stiffness = CoordinatedController.linear_stiffness


def theory_from_matrices(M: np.ndarray, D: np.ndarray, K_lin: np.ndarray, dt: float, integrator: str = "explicit_euler",
                         options: dict | None = None, step: int = -1, t: float = float("nan"),
                         s_min_G: float = float("nan"), gamma: float = 1.0) -> StepTheory:
    """Damping rates and discrete maps of the closed loop ``x' = e, M e' = -D e - K_lin x``.

    Args:
        M, D, K_lin: (nb, nb) reduced inertia, damping, linearised stiffness.
        dt: step [s]; integrator, options: the integrator to analyse.
        step, t, s_min_G, gamma: provenance of the matrices (informational).
    """
    nb = M.shape[0]
    mu = eigh(D, M, eigvals_only=True)  # all rates, ascending (generalized symmetric problem)
    stepper = get_damping_law(integrator, **(options or {}))
    imex = get_damping_law("imex_euler")
    return StepTheory(
        step=step, t=t, s_min_G=s_min_G, gamma=gamma, mu=mu, dt=dt,
        map_run=dominant_eigen(stepper.error_map(M, D, K_lin, dt), nb),
        map_imex=dominant_eigen(imex.error_map(M, D, K_lin, dt), nb),
        M_breve=M, D_breve=D, law=stepper,
    )


def theory_at(spec, robot, q: np.ndarray, v: np.ndarray, step: int, t: float, dt: float | None = None,
              integrator_name: str | None = None) -> StepTheory:
    """Rebuild the damping-mode theory at a logged state of a run.

    Args:
        spec: the run's ``MissionSpec``.
        robot: its robot model.
        q, v: (nq,), (nv,) the logged state.
        step, t: where it was logged.
        dt: step to analyse [s] (default the run's).
        integrator_name: integrator to analyse (default the run's).
    """
    dt = spec.controller.dt if dt is None else dt
    name = spec.controller.damping_law_name if integrator_name is None else integrator_name
    dyn = circumcentroidal(robot, q, v)
    K_lin, D, gamma = CoordinatedController.of(spec, robot).matrices_at(dyn)
    options = spec.controller.damping_options if name == spec.controller.damping_law_name else {}
    return theory_from_matrices(dyn.M_breve, D, K_lin, dt, name, options,
                                step=step, t=t, s_min_G=dyn.s_min_G, gamma=gamma)
