"""The split the controller hands over, the damping law ABC and the name registry.

The controller computes continuous-time quantities only; a damping law owns ``dt`` and steps the
reduced ("breve") velocity ``v = [omega_B; nu_e]`` (nb = 9 for a 6-dof arm) of

    M v_dot = f_explicit - D (v - v_des)                                                 (1)

with ``M = M_breve`` (SPD), ``D = D_breve`` (symmetric PSD) and ``f_explicit`` every other force
(``-C e - J_x^T K x_tilde + coupling + posture + FF``), frozen for the step. Units follow
``v_breve``: [rad/s] for omega_B and [m/s, rad/s] for nu_e; M, D and the forces are the
conjugate inertia [kg, kg m^2], damping [kg/s, kg m^2/s] and wrench [N, N m] blocks.

Linear analysis. For a fixed ``S`` every method below is affine in ``(e, f_explicit)``:

    e+ = P e + G f_explicit,        e = v - v_des,  e+ = v+ - v_des                      (2)

with P, G (nb, nb) from ``DampingLaw._linear_maps``. Closing the loop ``x_dot = e``,
``f_explicit = -K_lin x`` with the position moved by the new velocity (``x+ = x + dt e+``) gives
the (2nb, 2nb) map of ``z = [x_tilde; e]``

    z+ = [[I - dt G K_lin, dt P], [-G K_lin, P]] z                                       (3)

which is ``DampingLaw.error_map`` (the seed's 18 x 18 discrete map for nb = 9).
"""

from __future__ import annotations

import difflib
import inspect
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, TypeVar

import numpy as np

from breve._linalg import not_spd, spd_solve
from breve.errors import SpecError
from breve.damping_laws import _kernel

_TRAITS = {"name": str, "order": int, "implicit_damping": bool, "implicit_stiffness": bool}


@dataclass(frozen=True, eq=False, slots=True)
class ReducedDynamics:
    """The frozen split of eq. (1) at one control step (continuous time; no ``dt`` in here).

    Attributes:
        M: (nb, nb) reduced inertia M_breve, symmetric positive definite.
        D: (nb, nb) reduced damping D_breve, symmetric positive semi-definite.
        f_explicit: (nb,) every force except the damping, held constant over the step:
            ``-C e - J_x^T K x_tilde + coupling + posture + FF``.
        v: (nb,) current reduced velocity.
        v_des: (nb,) desired reduced velocity; the damping force is ``-D (v - v_des)``.
        S: (nb, nb) linearised stiffness ``J_x^T K J_x`` (symmetric PSD), or None for 0. Only
            integrators with ``implicit_stiffness`` use it; it must be the derivative of
            ``-f_explicit`` with respect to the position error ``x_tilde``.

    Raises:
        ValueError: a field has the wrong shape (checked on construction; cheap, and it stops
            a (nb,) vs (nb, 1) mix-up from broadcasting silently).
    """

    M: np.ndarray
    D: np.ndarray
    f_explicit: np.ndarray
    v: np.ndarray
    v_des: np.ndarray
    S: np.ndarray | None = None

    @classmethod
    def trusted(cls, M, D, f_explicit, v, v_des, S=None) -> ReducedDynamics:
        """The same object without the shape checks, for a caller whose arrays have the right
        shapes by construction (the controller's compiled law, every control step)."""
        obj = object.__new__(cls)
        put = object.__setattr__   # field by field, unrolled: 0.8 us a call against 1.7 through a loop
        put(obj, "M", M)
        put(obj, "D", D)
        put(obj, "f_explicit", f_explicit)
        put(obj, "v", v)
        put(obj, "v_des", v_des)
        put(obj, "S", S)
        return obj

    def __post_init__(self) -> None:
        if self.v.ndim != 1:
            raise ValueError(f"ReducedDynamics.v has shape {self.v.shape}, expected (nb,)")
        nb = self.v.shape[0]
        square, vector = (nb, nb), (nb,)
        for field, want in (("M", square), ("D", square), ("f_explicit", vector), ("v_des", vector),
                            ("S", square)):
            value = getattr(self, field)
            if value is not None and value.shape != want:
                raise ValueError(
                    f"ReducedDynamics.{field} has shape {value.shape}, expected {want} "
                    f"(nb = {nb} from v of shape {self.v.shape})"
                )


_NO_S = np.empty((0, 0))  # the compiled update's "no stiffness matrix"


class DampingLaw(ABC):
    """A damping law: the one-step discretisation of eq. (1), ``v+ = step(sys, dt)``.

    Subclasses declare their traits as class variables and implement ``_step_impl`` (or name
    a compiled update, ``kernel_code``: the shipped methods' updates live in
    :mod:`breve.damping_laws._kernel`), ``amplification``, ``stability_limit`` and
    ``_linear_maps``. There is no ``init``: every
    method here is one-step (no history to start), so the only state is the work counters.

    Traits:
        name: registry name (``controller.damping`` maps to it: ``breve.spec.schema.DAMPING_LAWS``).
        order: global order of accuracy p (error O(dt^p)).
        implicit_damping: the damping ``-D (v - v_des)`` is evaluated at v+.
        implicit_stiffness: the linearised stiffness S is evaluated at x+ = x + dt e+.

    Counters (cumulative since construction or ``reset_counters``):
        n_steps: calls of ``step``.
        n_rhs_evals: evaluations of the force residual ``f_explicit - D (v - v_des) [...]``.
        n_linear_solves: linear solves with an (nb, nb) matrix (M, M + dt D, ...).
    """

    name: ClassVar[str]
    order: ClassVar[int]
    implicit_damping: ClassVar[bool]
    implicit_stiffness: ClassVar[bool]
    #: The compiled update (a code of :mod:`breve.damping_laws._kernel`), or None for a method
    #: whose ``_step_impl`` is Python.
    kernel_code: ClassVar[int | None] = None
    #: Substeps of the compiled update (``SUBSTEPS`` only).
    substeps: int = 1

    def __init__(self) -> None:
        self.reset_counters()

    def reset_counters(self) -> None:
        """Zero ``n_steps``, ``n_rhs_evals`` and ``n_linear_solves``."""
        self.n_steps = 0
        self.n_rhs_evals = 0
        self.n_linear_solves = 0

    @property
    def options(self) -> dict[str, object]:
        """The constructor options, e.g. ``{"substeps": 10}`` (for run metadata)."""
        return {}

    def step(self, sys: ReducedDynamics, dt: float) -> np.ndarray:
        """Advance eq. (1) by one step.

        Args:
            sys: the frozen split at the current state (not modified).
            dt: integration timestep in [s], finite and > 0.

        Returns:
            (nb,) the new reduced velocity v+ (a new array).

        Raises:
            ValueError: dt is not finite and positive.
            numpy.linalg.LinAlgError: the matrix to solve with is not SPD.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0 [s], got {dt!r}")
        v_next = self._step_impl(sys, dt)
        self.n_steps += 1
        return v_next

    def _step_impl(self, sys: ReducedDynamics, dt: float) -> np.ndarray:
        """The update itself (a Python override counts its work through ``_residual`` and
        ``_solve``); by default the compiled update ``kernel_code``."""
        if self.kernel_code is None:
            raise NotImplementedError(f"{type(self).__name__} has neither kernel_code nor _step_impl")
        S = _NO_S if sys.S is None else sys.S
        v_next, info, which = _kernel.reduced_step(self.kernel_code, self.substeps, sys.M, sys.D, S,
                                                   sys.f_explicit, sys.v, sys.v_des, dt)
        self.count_compiled_step()
        if info != 0:
            raise not_spd(_kernel.FACTORED[which], info, self.factorization)
        return v_next

    def count_compiled_step(self) -> None:
        """Count the work of one compiled update (its residuals and solves; not ``n_steps``)."""
        self.n_rhs_evals += self.substeps
        self.n_linear_solves += self.substeps

    @property
    def factorization(self) -> str:
        """The LAPACK routine that factors the compiled update's matrix (for error messages)."""
        return "dpotrf" if self.kernel_code == _kernel.SUBSTEPS else "dposv"

    @abstractmethod
    def amplification(self, mu: float, dt: float) -> float:
        """Multiplier rho of the damping mode: e+ = rho e for ``e_dot = -mu e``.

        Args:
            mu: decay rate [1/s], >= 0 (an eigenvalue of M^-1 D). NumPy arrays broadcast.
            dt: timestep [s].
        """

    @property
    @abstractmethod
    def stability_limit(self) -> float:
        """Supremum of ``dt * mu`` with ``|amplification(mu, dt)| < 1`` (``math.inf`` if none).

        The method is stable on damping-only dynamics iff ``stability_number(M, D, dt)`` is below
        this.
        """

    #: Supremum of ``dt * mu`` with ``amplification >= 0``: past it the damping mode changes sign
    #: every period (rings, and past ``stability_limit`` grows as a period-2). ``math.inf`` for a
    #: law whose multiplier is never negative.
    ringing_limit: ClassVar[float] = math.inf

    def critical_period(self, mu: float) -> float:
        """The control period [s] below which a damping mode of rate ``mu`` [1/s] is stable under
        this law: ``stability_limit / mu`` (``math.inf`` for mu <= 0 or a law without a limit).
        The law's own fact: every warning, check, figure, remedy and verdict reads it here."""
        limit = self.stability_limit
        return math.inf if not (mu > 0.0) or math.isinf(limit) else limit / mu

    def regime(self, mu: float, dt: float) -> str:
        """What the damping mode of rate ``mu`` [1/s] does per period of ``dt`` [s] under this law,
        from its multiplier rho = ``amplification(mu, dt)``: ``"monotone decay"`` (0 <= rho < 1),
        ``"ringing"`` (-1 < rho < 0: a decaying 2-cycle), ``"marginal"`` (|rho| = 1), ``"period-2
        growth"`` (rho < -1) or ``"monotone growth"`` (rho > 1, e.g. an even number of
        explicit substeps past their limit)."""
        rho = float(self.amplification(mu, dt))
        if abs(abs(rho) - 1.0) <= 1e-12:
            return "marginal"
        if rho < -1.0:
            return "period-2 growth"
        if rho > 1.0:
            return "monotone growth"
        return "ringing" if rho < 0.0 else "monotone decay"

    @abstractmethod
    def _linear_maps(self, M: np.ndarray, D: np.ndarray, S: np.ndarray | None, dt: float
                     ) -> tuple[np.ndarray, np.ndarray]:
        """(P, G) of eq. (2), both (nb, nb), in closed form (no counters touched)."""

    def error_map(self, M: np.ndarray, D: np.ndarray, K_lin: np.ndarray, dt: float) -> np.ndarray:
        """Linearised discrete closed-loop map of eq. (3) for this damping law.

        The loop is ``x_dot = e``, ``M e_dot = -D e - K_lin x`` (``f_explicit = -K_lin x``,
        ``S = K_lin``; J_x = I in the reduced model) stepped as ``e+ = step(...)``, then
        ``x+ = x + dt e+`` (semi-implicit in the stiffness).

        Args:
            M: (nb, nb) SPD reduced inertia.
            D: (nb, nb) symmetric PSD damping.
            K_lin: (nb, nb) symmetric PSD linearised stiffness J_x^T K J_x.
            dt: timestep [s].

        Returns:
            (2 nb, 2 nb) matrix A with ``[x+; e+] = A [x; e]``. Its dominant eigenvalue says how
            the loop rings: real and < -1 is the seed's growing period-2.
        """
        nb = M.shape[0]
        P, G = self._linear_maps(M, D, K_lin, dt)
        GK = G @ K_lin
        A = np.empty((2 * nb, 2 * nb))
        A[:nb, :nb] = np.eye(nb) - dt * GK
        A[:nb, nb:] = dt * P
        A[nb:, :nb] = -GK
        A[nb:, nb:] = P
        return A

    # -- bookkeeping helpers: every residual and solve in _step_impl goes through these --------

    def _residual(self, sys: ReducedDynamics, v: np.ndarray) -> np.ndarray:
        """``f_explicit - D (v - v_des)`` (nb,), counted as one rhs evaluation."""
        self.n_rhs_evals += 1
        return sys.f_explicit - sys.D @ (v - sys.v_des)

    def _solve(self, A: np.ndarray, b: np.ndarray, what: str) -> np.ndarray:
        """One counted SPD solve (see ``spd_solve``)."""
        self.n_linear_solves += 1
        return spd_solve(A, b, what)

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"{type(self).__name__}({args})"


# -- registry -------------------------------------------------------------------------------------

_REGISTRY: dict[str, type[DampingLaw]] = {}
_I = TypeVar("_I", bound=type[DampingLaw])


def register(cls: _I) -> _I:
    """Class decorator: add an ``DampingLaw`` subclass to the registry under ``cls.name``.

    Raises:
        TypeError: a trait is missing or of the wrong type, or the name is taken.
    """
    if not (isinstance(cls, type) and issubclass(cls, DampingLaw)):
        raise TypeError(f"@register needs an DampingLaw subclass, got {cls!r}")
    for trait, kind in _TRAITS.items():
        value = getattr(cls, trait, None)
        # bool is an int subclass: an order of True would pass isinstance(value, int)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise TypeError(f"{cls.__qualname__} must declare {trait}: ClassVar[{kind.__name__}]")
    missing = set(cls.__abstractmethods__) if inspect.isabstract(cls) else set()
    if cls.kernel_code is None and cls._step_impl is DampingLaw._step_impl:
        missing.add("_step_impl")  # (or a compiled update, kernel_code)
    if missing:
        raise TypeError(f"{cls.__qualname__} does not implement {', '.join(sorted(missing))}")
    if cls.name in _REGISTRY:
        raise TypeError(f"damping law name {cls.name!r} is already registered by {_REGISTRY[cls.name].__qualname__}")
    _REGISTRY[cls.name] = cls
    return cls


def registered_names() -> tuple[str, ...]:
    """Names of every registered damping law, in registration order."""
    return tuple(_REGISTRY)


def get_damping_law(name: str, **options: object) -> DampingLaw:
    """A fresh damping law by registry name, e.g. ``get_damping_law("explicit_euler_substeps", substeps=4)``.

    Args:
        name: a registered name (``LAW_NAMES``); specs give it as ``controller.damping``.
        **options: keyword options of that law (``controller.damping_options``).

    Raises:
        SpecError: unknown name (key ``controller.damping``; the message lists the valid names and
            the closest match) or an unknown or invalid option (key ``controller.damping_options.<opt>``).
    """
    cls = _REGISTRY.get(name)
    if cls is None:
        names = list(_REGISTRY)
        close = difflib.get_close_matches(str(name), names, n=1)
        hint = f" Did you mean '{close[0]}'?" if close else ""
        raise SpecError(f"unknown damping law {name!r}.{hint} Valid names: {', '.join(names)}",
                        key="controller.damping")
    accepted = [p for p in inspect.signature(cls.__init__).parameters.values()
                if p.kind is inspect.Parameter.KEYWORD_ONLY]
    for option in options:
        if option not in {p.name for p in accepted}:
            valid = ", ".join(p.name for p in accepted) or "none"
            raise SpecError(f"damping law {name!r} has no option {option!r}; its options: {valid}",
                            key=f"controller.damping_options.{option}")
    return cls(**options)
