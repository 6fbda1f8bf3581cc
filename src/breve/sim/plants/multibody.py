"""The multibody plant: the robot's free-flying dynamics under held actuator commands.

Continuous physics, independent of the controller's model: Pinocchio's articulated-body
algorithm gives ``a = ABA(q, v, tau)`` for the generalized force ``tau = [f_B; tau_B; tau_arm]``
held over the control period, and the plant's own integrator advances ``(q, v)`` on the Lie group
at the plant step ``h`` (``plant.dt``, a whole fraction of ``controller.dt``). Nothing here
projects the state onto a conserved quantity: momentum is what the integrator keeps.

Integrators (``plant.integrator``):

``rk4``: Runge-Kutta-Munthe-Kaas of order 4. Stages live in the tangent space at the step's
start, ``q(t) = q0 (+) xi(t)``; for the free flyer ``xi_dot = dexp^-1_xi(w)`` with the body twist
``w``, which is ``Jlog6(exp6(xi)) w`` (Pinocchio's integrate is right multiplication by
``exp6``); the arm joints are Euclidean. Order 4 in ``h`` on the group (a test measures it).

``euler``: semi-implicit (symplectic) Euler, ``v+ = v + h a(q, v)``, ``q+ = q (+) h v+``: first
order, MuJoCo's default scheme, kept as a reference and a negative control.

Joint position limits are hard stops: after each plant step a joint past its range is put back
on it and an internal impulse on that joint alone (``dv = -v_i M^-1 e_i / (M^-1)_ii``) removes
its outward rate. A joint impulse is internal, so the system's momentum is unchanged by it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True, slots=True)
class MultibodyStep:
    """Result of one control period on a multibody plant.

    Attributes:
        q, v: (nq,), (nv,) state at the end of the period.
        substeps: plant steps taken.
        limit_stopped: joint-stop events over the period.
    """

    q: np.ndarray
    v: np.ndarray
    substeps: int
    limit_stopped: int


def substeps_of(dt_control: float, h: float) -> int:
    """Number of plant steps ``h`` in a control period (``dt_control / h``, a whole number).

    Raises:
        ValueError: ``h`` does not divide ``dt_control``.
    """
    n = int(round(dt_control / h))
    if n < 1 or abs(n * h - dt_control) > 1e-9 * dt_control:
        raise ValueError(f"plant step {h} s does not divide the control period {dt_control} s")
    return n


class PinocchioPlant:
    """Pinocchio ABA with a Lie-group integrator, the command held over each period.

    Args:
        robot: the :class:`~breve.model.RobotModel`.
        h: plant step [s].
        integrator: ``"rk4"`` or ``"euler"``.
        joint_stops: enforce the robot's joint position limits as hard stops.
    """

    name = "multibody"
    backend = "pinocchio"

    def __init__(self, robot, h: float, integrator: str = "rk4", joint_stops: bool = True):
        if integrator not in ("rk4", "euler"):
            raise ValueError(f"pinocchio plant integrator must be 'rk4' or 'euler', got {integrator!r}")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.h = float(h)
        self.integrator_name = integrator
        self._stage = self._rk4 if integrator == "rk4" else self._euler
        lower, upper = robot.lower_limit, robot.upper_limit
        self._stops = joint_stops and bool(np.isfinite(lower).any() or np.isfinite(upper).any())
        self._lower, self._upper = lower, upper
        self.n_aba = 0

    def advance(self, q: np.ndarray, v: np.ndarray, dyn, decision, dt: float) -> MultibodyStep:
        """Move the robot over one control period under ``decision.held.tau``."""
        return self.run(q, v, decision.held.tau, dt)

    def run(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, duration: float) -> MultibodyStep:
        """Integrate ``duration`` [s] (a whole number of plant steps) under the held ``tau`` (nv,)."""
        n = substeps_of(duration, self.h)
        stopped = 0
        for _ in range(n):
            q, v = self._stage(q, v, tau, self.h)
            if self._stops:
                stopped += self._joint_stops(q, v)
        return MultibodyStep(q, v, n, stopped)

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """(nv,) ``ABA(q, v, tau)`` [m/s^2, rad/s^2] (a copy)."""
        self.n_aba += 1
        return pin.aba(self.model, self.data, q, v, tau).copy()

    # -- integrators ------------------------------------------------------------------------

    def _euler(self, q, v, tau, h):
        v_next = v + h * self.acceleration(q, v, tau)
        return pin.integrate(self.model, q, h * v_next), v_next

    @staticmethod
    def _tangent_rate(xi: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``xi_dot`` for ``q = q0 (+) xi`` moving at velocity ``w``: ``Jexp6(xi)^-1`` on the
        free flyer, identity on the arm."""
        out = w.copy()
        out[:6] = pin.Jlog6(pin.exp6(xi[:6])) @ w[:6]
        return out

    def _rk4(self, q0, v0, tau, h):
        model, acc = self.model, self.acceleration
        a1 = acc(q0, v0, tau)
        k1 = v0
        xi = 0.5 * h * k1
        v2 = v0 + 0.5 * h * a1
        a2 = acc(pin.integrate(model, q0, xi), v2, tau)
        k2 = self._tangent_rate(xi, v2)
        xi = 0.5 * h * k2
        v3 = v0 + 0.5 * h * a2
        a3 = acc(pin.integrate(model, q0, xi), v3, tau)
        k3 = self._tangent_rate(xi, v3)
        xi = h * k3
        v4 = v0 + h * a3
        a4 = acc(pin.integrate(model, q0, xi), v4, tau)
        k4 = self._tangent_rate(xi, v4)
        q = pin.integrate(model, q0, (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4))
        v = v0 + (h / 6.0) * (a1 + 2.0 * (a2 + a3) + a4)
        return q, v

    # -- hardware limits --------------------------------------------------------------------

    def _joint_stops(self, q: np.ndarray, v: np.ndarray) -> int:
        """Put joints past their range back on it and remove their outward rate (in place)."""
        theta, theta_dot = q[7:], v[6:]
        low, high = theta < self._lower, theta > self._upper
        if not (low.any() or high.any()):
            return 0
        events = 0
        for i in np.flatnonzero(low | high):
            theta[i] = self._lower[i] if low[i] else self._upper[i]
            outward = theta_dot[i] < 0.0 if low[i] else theta_dot[i] > 0.0
            if outward:
                Minv = pin.computeMinverse(self.model, self.data, q)
                Minv = np.triu(Minv) + np.triu(Minv, 1).T
                col = Minv[:, 6 + i]
                v -= (theta_dot[i] / col[6 + i]) * col
                theta_dot[i] = 0.0  # exact, against rounding
            events += 1
        return events


def default_plant_step(dt_control: float) -> float:
    """The plant step when ``plant.dt`` is null: see the README's convergence study."""
    return dt_control / DEFAULT_SUBSTEPS


#: Plant steps per control period when ``plant.dt`` is null (from the convergence study).
DEFAULT_SUBSTEPS = 2
