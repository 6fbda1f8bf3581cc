"""Gains for the robot and the rate: ``controller.gains: auto``.

The diagonal gains of ``controller.com``/``base.gains``/``ee.gains`` are per-axis numbers in
N m, N/m, N m s, ...: what they do depends on the robot's inertia. On the shipped UR3 bus the
task block of ``M_breve`` has eigenvalues from 1.8e-4 kg m^2 (the wrist) to 5 kg and strong
coupling between the axes: the shipped gains give damping rates ``eig(M^-1 D)`` from 1.02 to
1116 1/s, and even diagonal gains set from each axis's own inertia (``D_i = mu / (M^-1)_ii``)
spread them over a factor of 85. An arm a user brings moves them again (the Unitree Z1 on its
own base puts the fastest at 3762 1/s, 113 per period at 33 Hz).

``auto`` asks for rates instead (``controller.rates``, [1/s]) and shapes the gains by the inertia
at every decision (:func:`breve.control._kernel.modal_matrices`)::

    D = M^(1/2) diag(mu) M^(1/2),   K_lin = M^(1/2) diag(omega^2) M^(1/2),   omega = mu / (2 zeta)   (1)

on the task inertia ``M`` (bus attitude, camera position, camera rotation: the task block of
``M_breve``, for a redundant arm its Schur complement, :func:`breve.control._kernel.task_inertia`), so that in
the law's model every mode is a decoupled second-order system at its asked damping rate ``mu``
and ratio ``zeta``, whatever the robot; the CoM channel uses ``D = m mu_com`` and
``K = m omega_com^2``; the null-space posture (n = 7) its own rate. ``D`` and ``K_lin`` are
symmetric positive definite: the damping dissipates, as the diagonal law's does.

What the period can resolve. A damping mode of rate ``mu`` decays per period by the damping
law's multiplier ``rho(dt mu)`` (``DampingLaw.amplification``), i.e. at the effective rate
``-ln|rho| / dt``; :func:`rate_cap` is the largest rate whose effective rate is within
:data:`RATE_TOLERANCE` (10 %) of it (implicit damping: ``dt mu <= 0.2302``, 7.67 1/s at 33 Hz;
explicit: ``dt mu <= 0.1761``, 5.87 1/s). An asked rate above the cap is lowered to it, and
:meth:`DeliveredRates.lines` says what the rate cannot give. Whether the true loop (the held command on
the multibody plant) is stable at the delivered rates is the period map's to say
(:mod:`breve.diagnostics.period_map`): ``breve check`` and ``breve tune`` take it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Largest relative shortfall (or excess) of the effective rate against the asked one.
RATE_TOLERANCE = 0.1
#: The tasks whose rates ``controller.rates`` asks for, in the law's order.
TASKS = ("com", "bus", "camera_position", "camera_rotation", "null")


def effective_rate(law, mu: float, dt: float) -> float:
    """The damping mode's rate per period under the law [1/s]: ``-ln|rho(mu, dt)| / dt`` (inf when
    ``rho`` is 0, e.g. explicit damping at ``dt mu = 1``)."""
    rho = abs(float(law.amplification(mu, dt)))
    return math.inf if rho == 0.0 else -math.log(rho) / dt


def rate_cap(law, dt: float, tolerance: float = RATE_TOLERANCE) -> float:
    """The largest damping rate [1/s] that the damping law ``law`` at period ``dt`` [s] delivers within
    ``tolerance`` (its effective rate, :func:`effective_rate`, within ``1 +- tolerance`` of it).

    Bisection on ``x = dt mu`` in (0, min(stability limit, 1)): the relative error of the rate
    grows monotonically with ``x`` on every registered law (``ln(1 + x) / x`` implicit,
    ``-ln(1 - x) / x`` explicit)."""
    def off(x: float) -> float:
        return abs(effective_rate(law, x / dt, dt) * dt / x - 1.0)

    lo, hi = 0.0, min(float(law.stability_limit), 1.0)
    if off(hi) <= tolerance:
        return hi / dt
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if off(mid) <= tolerance:
            lo = mid
        else:
            hi = mid
    return lo / dt


@dataclass(frozen=True)
class DeliveredRates:
    """The rates ``controller.gains: auto`` flies (:func:`delivered_rates`).

    Attributes:
        asked, delivered: ``{task: mu [1/s]}`` (:data:`TASKS`); delivered = min(asked, cap).
        cap: the law's :func:`rate_cap` at the controller period [1/s]; null_cap: the explicit
            law's, which the null-space posture's damping is whatever the law.
        damping_ratio: zeta of every mode; dt: the control period [s]; law: the damping law's name.
    """

    asked: dict[str, float]
    delivered: dict[str, float]
    cap: float
    null_cap: float
    damping_ratio: float
    dt: float
    law: str

    def stiffness(self, task: str) -> float:
        """``omega^2 = (mu / (2 zeta))^2`` [1/s^2] of a task at its delivered rate."""
        return (self.delivered[task] / (2.0 * self.damping_ratio)) ** 2

    @property
    def lowered(self) -> tuple[str, ...]:
        """The tasks asked faster than the period resolves."""
        return tuple(t for t in TASKS if self.delivered[t] < self.asked[t])

    def lines(self) -> list[str]:
        """What the rate cannot give, one line per lowered task (``breve check``, ``breve tune``)."""
        hz = 1.0 / self.dt
        return [f"{task.replace('_', ' ')} asked at {self.asked[task]:.4g} 1/s: at {hz:.3g} Hz the fastest this "
                f"loop can be within {100 * RATE_TOLERANCE:.0f} % is {self.delivered[task]:.4g} 1/s "
                f"({'explicit posture' if task == 'null' else self.law} damping); "
                f"flying {self.delivered[task]:.4g} 1/s" for task in self.lowered]

    def record(self) -> dict:
        return {"asked": dict(self.asked), "delivered": dict(self.delivered), "cap": self.cap,
                "null_cap": self.null_cap,
                "damping_ratio": self.damping_ratio, "dt": self.dt, "law": self.law}


def delivered_rates(controller_spec) -> DeliveredRates:
    """The rates a ``controller.gains: auto`` spec flies: each asked rate of ``controller.rates``
    lowered to the damping law's :func:`rate_cap` at ``controller.dt`` (the null-space posture,
    whose damping is explicit whatever the law, to the explicit law's)."""
    from breve.control.damping import damping_law
    from breve.damping_laws import get_damping_law

    law = damping_law(controller_spec)
    dt = controller_spec.dt
    cap = rate_cap(law, dt)
    null_cap = rate_cap(get_damping_law("explicit_euler"), dt)
    r = controller_spec.rates
    asked = {t: float(getattr(r, t)) for t in TASKS}
    delivered = {t: min(asked[t], null_cap if t == "null" else cap) for t in TASKS}
    return DeliveredRates(asked, delivered, cap, null_cap, float(r.damping_ratio), dt, controller_spec.damping)


def modal_rates(M_task: np.ndarray, D: np.ndarray) -> np.ndarray:
    """The damping rates ``eig(M^-1 D)`` [1/s], ascending (generalised symmetric eigenproblem)."""
    from scipy.linalg import eigh

    return np.sort(eigh(D, M_task, eigvals_only=True))


#: Nominal pose errors of a mission, against which :func:`actuator_margins` checks the gains:
#: the bus turned by 1 deg about each of its axes, the CoM displaced by 2 cm along each world
#: axis (the arm held: the camera error follows), one at a time. The reference mission flies
#: within 0.003 deg and 0.3 mm of its reference at the automatic gains: these are the errors
#: of a disturbed start, not of the flight.
NOMINAL_BUS_TURN = np.deg2rad(1.0)
NOMINAL_COM_OFFSET = 0.02


def actuator_margins(setup, robot) -> dict[str, float]:
    """The largest actuator demand over limit [-] the law asks at the mission's start under each
    nominal pose error (:data:`NOMINAL_BUS_TURN`, :data:`NOMINAL_COM_OFFSET`), per actuator group:
    ``{"thrusters", "wheels", "joints"}`` (a group without a limit is left out). Below 1 the
    nominal errors do not saturate the actuators. The controller's carried state is restored."""
    import pinocchio as pin

    from breve.dynamics import circumcentroidal

    controller = setup.controller
    ref = setup.guidance.start()
    limits = {"thrusters": (slice(0, 3), controller.thrust_limit), "wheels": (slice(3, 6), controller.wheel_limit),
              "joints": (slice(6, robot.nv), np.asarray(controller.joint_limit, dtype=float))}
    worst = {name: 0.0 for name, (_, lim) in limits.items() if lim is not None}
    data = robot.create_data()
    for i in range(6):
        dq = np.zeros(robot.nv)
        dq[i] = NOMINAL_COM_OFFSET if i < 3 else NOMINAL_BUS_TURN
        q = pin.integrate(robot.model, setup.q0, dq)
        saved = controller.carried_state()
        try:
            dyn = circumcentroidal(robot, q, setup.v0, data)
            demand = np.abs(controller.decide(dyn, ref, dyn.com, dyn.v_c).command.tau_demand)
        finally:
            controller.load_carried_state(saved)
        for name in worst:
            sl, lim = limits[name]
            worst[name] = max(worst[name], float(np.max(demand[sl] / lim)))
    return worst


def task_rates_from_map(result) -> dict[str, float]:
    """Each task's effective damping rate [1/s] on the true loop, from a period map
    (:class:`~breve.diagnostics.period_map.PeriodMapResult`).

    The map is written in task coordinates (``q`` and ``v`` through ``Gamma``:
    ``A_y = T A T^-1``) and each multiplier ``z_i`` is shared among the tasks by its
    participation factors ``|l_ki r_ki|`` (left and right eigenvectors, normalised per mode),
    the modal-analysis measure of which states a mode belongs to: unlike the right eigenvector
    alone it gives a driven coordinate no share in the mode that drives it (a redundant arm's
    null coordinate is pushed by the task, never the reverse), and summed over equal
    multipliers it does not depend on the basis chosen for them (the asked rates are often
    equal). A task's rate is its shares of ``-ln|z_i| / dt`` summed, divided by half its summed
    shares (a second-order mode's two poles sum to its damping rate)."""
    from scipy.linalg import eig

    from breve.diagnostics.period_map import TASKS as MAP_ROWS

    nv = result.Gamma.shape[0]
    T = np.eye(result.A.shape[0])
    T[:nv, :nv] = result.Gamma
    T[nv:2 * nv, nv:2 * nv] = result.Gamma
    w, L, R = eig(T @ result.A @ np.linalg.inv(T), left=True, right=True)
    P = np.abs(np.conj(L) * R)
    P /= np.maximum(P.sum(axis=0, keepdims=True), 1e-300)
    rows = {name: np.r_[a:b, nv + a:nv + b] for name, (a, b) in MAP_ROWS.items() if b <= nv}
    if nv > 12:
        rows["null space"] = np.r_[12:nv, nv + 12:2 * nv]
    out = {}
    rate = np.where(np.abs(w) > 0.0, -np.log(np.maximum(np.abs(w), 1e-300)) / result.dt, 0.0)
    for name, idx in rows.items():
        share = P[idx, :].sum(axis=0)
        if share.sum() > 1e-9:
            out[name] = float(np.sum(share * rate) / (share.sum() / 2.0))
    return out


#: The period map's task names for :data:`TASKS`.
MAP_TASKS = {"com": "CoM", "bus": "bus attitude", "camera_position": "camera position",
             "camera_rotation": "camera rotation", "null": "null space"}
