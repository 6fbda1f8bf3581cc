"""The multibody plant: the robot's free-flying dynamics under held actuator commands.

Continuous physics, independent of the controller's model: the articulated-body algorithm on
the robot's Pinocchio model gives ``a = ABA(q, v, tau)`` for the generalized force
``tau = [f_B; tau_B; tau_arm]`` held over the control period, and the plant's own integrator
advances ``(q, v)`` on the Lie group at the plant step ``h`` (``plant.dt``, a whole fraction of
``controller.dt``). Nothing here projects the state onto a conserved quantity: momentum is what
the integrator keeps.

ABA, the free flyer's ``integrate`` and ``Jlog6(exp6(.))`` and the RK4 step run compiled
(one algorithm per module: the tree :mod:`~breve.sim.plants._tree`, ABA :mod:`~breve.sim.plants._aba`,
the Lie-group maps :mod:`~breve.sim.plants._liegroup`, RK4 and the run :mod:`~breve.sim.plants._rk4`;
checked against Pinocchio's own ``aba``, ``integrate`` and
``Jlog6`` in tests/test_aba_kernel.py), so that a control period of free flight is one call;
only the joint-stop events (rare) come back to Python.

Integrators (``plant.integrator``):

``rk4``: Runge-Kutta-Munthe-Kaas of order 4. Stages live in the tangent space at the step's
start, ``q(t) = q0 (+) xi(t)``; for the free flyer ``xi_dot = dexp^-1_xi(w)`` with the body twist
``w``, which is ``Jlog6(exp6(xi)) w`` (Pinocchio's integrate is right multiplication by
``exp6``); the arm joints are Euclidean. Order 4 in ``h`` on the group (a test measures it).

``euler``: semi-implicit (symplectic) Euler, ``v+ = v + h a(q, v)``, ``q+ = q (+) h v+``: first
order, MuJoCo's default scheme, kept as a reference and a negative control.

Joint position limits are hard stops, an inelastic unilateral contact on each joint:

* impact: a plant step in which a joint would pass its range is cut at the contact time (the
  secant method on the gap, to round-off); there the joints on their stops (columns ``E``) are
  put exactly on them along a zero-momentum motion (``M^-1 E``) and one joint impulse
  ``dv = M^-1 E lambda`` removes their outward rates together, and the step goes on;
* resting: a joint on its stop, not moving out and pushed outward, is held there by the joint
  torque that zeroes its acceleration (``a += M^-1 E lambda``, in every RK4 stage).

Both act on joint coordinates only, so they are internal: the system's momentum is unchanged
by the impulse and by the resting torque (tests measure both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from breve.hardware import _pulses   # the bus hardware's compiled period (its imports: numba and this package's kernels)
from breve.sim.plants import _liegroup, _rk4, _tree
from breve.sim.plants.record import PlantRecord, held_record


@dataclass(slots=True)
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
    """ABA on the Pinocchio model with a Lie-group integrator, the command held over each period.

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
        self._tree = _tree.tree_of(robot.model)  # raises for joints the compiled ABA does not know
        lower = np.ascontiguousarray(robot.lower_limit, dtype=float)
        upper = np.ascontiguousarray(robot.upper_limit, dtype=float)
        self._stops = joint_stops and bool(np.isfinite(lower).any() or np.isfinite(upper).any())
        self._lower, self._upper = lower, upper
        # What the compiled free-flight run checks: no stop at all when stops are off.
        self._run_lower = lower if self._stops else np.full_like(lower, -np.inf)
        self._run_upper = upper if self._stops else np.full_like(upper, np.inf)
        self._on_stop = False
        self._Hw = _rk4.NO_WHEELS
        self.bus = None   # a BusPlant (breve.hardware.plant) when the bus flies thrusters and wheels

    def advance(self, q: np.ndarray, v: np.ndarray, dyn, decision, dt: float) -> PlantRecord:
        """Move the robot over one control period under ``decision.held`` (its ``tau``, or on a
        bus with hardware its thruster pulses and wheel motor torques)."""
        if self.bus is not None:
            return self.bus.advance(self, q, v, decision.held, dt)
        step = self.run(q, v, decision.held.tau, dt)
        return held_record(step.q, step.v, decision.held, step.substeps, step.limit_stopped)

    def run(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, duration: float, h: float | None = None,
            Hw: np.ndarray | None = None) -> MultibodyStep:
        """Integrate ``duration`` [s] (a whole number of plant steps ``h``, the plant's step when
        None) under the held ``tau`` (nv,); on a gyrostat, with the wheels' momentum ``Hw`` (2, 3)
        in bus axes at the start and its rate (:func:`breve.sim.plants._rk4.rk4_gyro_step`)."""
        h = self.h if h is None else h
        n = substeps_of(duration, h)
        gyro = Hw is not None
        self._Hw = _rk4.NO_WHEELS if Hw is None else Hw.copy()
        done = 0
        if self.integrator_name == "rk4":
            # Free flight in one compiled call; it stops before a step that would reach a joint
            # stop, or at once when one is on a stop, and the loop below takes it from there.
            q, v, done = _rk4.run_free(*self._tree, np.asarray(q, dtype=float), np.asarray(v, dtype=float),
                                       np.asarray(tau, dtype=float), h, n, self._run_lower, self._run_upper,
                                       self._Hw, gyro)
            if gyro:
                self._Hw[0] += done * h * self._Hw[1]
        stopped = 0
        # each state's gap is computed once, and not at all when the compiled run flew the period
        gap = self._gap(q) if self._stops and done < n else -math.inf
        for _ in range(done, n):
            # resting stop torques only where a joint starts the step on a stop (cheap to know)
            self._on_stop = gap >= 0.0
            q_next, v_next = self._stage(q, v, tau, h)
            if self._stops:
                gap = self._gap(q_next)
                if gap > 0.0:
                    q_next, v_next, events = self._step_to_stops(q, v, tau, h)
                    stopped += events
                    gap = self._gap(q_next)
            q, v = q_next, v_next
            if gyro:
                self._Hw[0] += h * self._Hw[1]
        return MultibodyStep(q, v, n, stopped)

    def pulsed_period(self, bus, q, v, tau, on, m_cmd, dt):
        """One control period on a gyrostat bus under thruster pulses and wheel motor torques
        (:class:`~breve.hardware.plant.BusPlant` says the physics): ``tau`` (nv,) the held
        generalized force, whose first six entries the pulses and motors replace; ``on`` (n_t,)
        on-times [s]; ``m_cmd`` (n_w,) motor torques [N m]; ``bus`` carries the wheels' momenta.

        With RK4 the period is one compiled call (:func:`breve.hardware._pulses.pulsed_period`)
        unless it meets a joint stop; the piece-by-piece loop through :meth:`run` (which handles
        the stops) is its Python twin, bit for bit.

        Returns:
            (q, v, h, substeps, joint-stop events, the actuators' bus wrench integrated (6,),
            the motor torques integrated (n_w,)).
        """
        hw = bus.hw
        if self.integrator_name == "rk4":
            ok, q_c, v_c, h_c, substeps, wrench_dt, m_dt = _pulses.pulsed_period(
                *self._tree, np.asarray(q, dtype=float), np.asarray(v, dtype=float), tau, on, hw.wrench_per_newton,
                hw.max_force, hw.axis_B, m_cmd, bus.h, hw.rotor_inertia, hw.max_speed, dt, self.h,
                self._run_lower, self._run_upper)
            if ok:
                return q_c, v_c, h_c, substeps, 0, wrench_dt, m_dt
        from breve.hardware.plant import pulse_pieces   # the joint stops' path (and Euler's) only

        A, B, h = hw.axis_B, hw.wrench_per_newton, bus.h.copy()
        substeps, stopped = 0, 0
        wrench_dt = np.zeros(6)
        m_dt = np.zeros(hw.n_wheels)
        for length, firing in pulse_pieces(on, dt):
            thrust = B[:, firing] @ hw.max_force[firing]
            m = bus.limited_torque(m_cmd, v[3:6], h)
            tau[0:3] = thrust[0:3]
            tau[3:6] = thrust[3:6] - A @ m
            Hw = np.empty((2, 3))
            Hw[0], Hw[1] = A @ h, A @ m
            n = max(1, math.ceil(length / self.h - 1e-9))
            step = self.run(q, v, tau, length, length / n, Hw)
            q, v = step.q, step.v
            substeps += step.substeps
            stopped += step.limit_stopped
            h = h + length * m
            wrench_dt += length * tau[0:6]
            m_dt += length * m
        return q, v, h, substeps, stopped, wrench_dt, m_dt

    def carried_state(self) -> dict:
        """What the plant carries to the next period (the mission state's ``plant`` part): on bus
        hardware the wheels' state (:class:`~breve.hardware.plant.BusPlant`); nothing else (the
        joint-stop flag is found again from ``q`` at each period's start)."""
        return {"bus": None if self.bus is None else self.bus.carried_state()}

    def load_carried_state(self, state: dict) -> None:
        """Put back what :meth:`carried_state` took."""
        if state["bus"] is not None:
            self.bus.load_carried_state(state["bus"])

    def _gap(self, q: np.ndarray) -> float:
        """Largest distance [rad] of a joint past its range (<= 0: every joint inside)."""
        return _rk4.joint_gap(q[7:], self._lower, self._upper)

    def _step_to_stops(self, q0, v0, tau, h, depth: int = 0):
        """One plant step in which a joint reaches its stop: locate the contact time by the
        secant method on the gap (so the overshoot at the impact is at round-off), apply the
        impact there, and integrate the rest of the step. Returns (q, v, impacts)."""
        g0 = self._gap(q0)
        if g0 > 1e-12 or depth > 4:  # started past a stop (or a chatter of contacts): correct in place
            q, v = self._stage(q0, v0, tau, h)
            return q, v, self._joint_stops(q, v)
        lo, g_lo, hi, g_hi = 0.0, g0, h, None
        q_hi, v_hi = self._stage(q0, v0, tau, h)
        g_hi = self._gap(q_hi)
        for _ in range(30):
            t = lo + (hi - lo) * (-g_lo) / (g_hi - g_lo) if g_hi > g_lo else 0.5 * (lo + hi)
            t = min(max(t, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))  # stay inside the bracket
            q_t, v_t = self._stage(q0, v0, tau, t)
            g_t = self._gap(q_t)
            if g_t > 0.0:
                hi, g_hi, q_hi, v_hi = t, g_t, q_t, v_t
            else:
                lo, g_lo = t, g_t
            if g_hi < 1e-12 or hi - lo < 1e-12 * h:
                break
        events = self._joint_stops(q_hi, v_hi)
        self._on_stop = True  # the rest of the step starts on a stop
        rest = h - hi
        if rest <= 1e-15 * h:
            return q_hi, v_hi, events
        Hw_start = self._Hw[0].copy()
        self._Hw[0] += hi * self._Hw[1]   # the wheels' momentum at the contact time (gyrostat only)
        q, v = self._stage(q_hi, v_hi, tau, rest)
        if self._gap(q) > 0.0:
            q, v, more = self._step_to_stops(q_hi, v_hi, tau, rest, depth + 1)
            events += more
        self._Hw[0] = Hw_start
        return q, v, events

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """(nv,) ``ABA(q, v, tau)`` [m/s^2, rad/s^2], with the joints resting on a stop and pushed
        into it held there by their internal stop torque (when the step started on a stop)."""
        return _rk4.acceleration(*self._tree, q, v, tau, self._on_stop, self._lower, self._upper)

    # -- integrators ------------------------------------------------------------------------

    def _euler(self, q, v, tau, h):
        gyro = self._Hw is not _rk4.NO_WHEELS
        tau = _rk4.gyro_tau(tau, v, self._Hw, 0.0, gyro, np.empty_like(v)) if gyro else tau
        v_next = v + h * self.acceleration(q, v, tau)
        return _liegroup.integrate(self._tree.joint, q, h * v_next), v_next

    def _rk4(self, q0, v0, tau, h):
        if self._Hw is _rk4.NO_WHEELS:
            return _rk4.rk4_step(*self._tree, q0, v0, tau, h, self._on_stop, self._lower, self._upper)
        return _rk4.rk4_gyro_step(*self._tree, q0, v0, tau, h, self._on_stop, self._lower, self._upper, self._Hw, True)

    # -- hardware limits --------------------------------------------------------------------

    def _joint_stops(self, q: np.ndarray, v: np.ndarray) -> int:
        """Impact on the joint stops (in place); returns the number of joints put back.

        The joints past their range (columns ``E``) are moved back onto it along ``M^-1 E``, a
        motion with zero system momentum (at the contact time the overshoot is at round-off;
        for a state that starts past a stop it is a correction). Then every joint on a stop and
        moving out of its range gets its rate removed by one joint impulse
        ``dv = M^-1 E lambda`` with ``E^T (v + dv) = 0``, the set growing until no contact
        joint moves outward (two stops hit together share one impulse).
        """
        theta = q[7:]
        over = np.where(theta < self._lower, theta - self._lower, np.where(theta > self._upper, theta - self._upper, 0.0))
        past = np.flatnonzero(over)
        if past.size:
            cols = 6 + past
            Minv = self._minverse(q)
            mu = np.linalg.solve(Minv[np.ix_(cols, cols)], -over[past])
            q[:] = _liegroup.integrate(self._tree.joint, q, Minv[:, cols] @ mu)
            q[7 + past] = np.clip(q[7 + past], self._lower[past], self._upper[past])  # rounding only
        at_low, at_high = q[7:] <= self._lower, q[7:] >= self._upper
        active = np.zeros(self.model.nv - 6, dtype=bool)
        Minv = None
        for _ in range(self.model.nv - 6):
            theta_dot = v[6:]
            outward = (at_low & (theta_dot < 0.0)) | (at_high & (theta_dot > 0.0))
            if not outward.any():
                break
            active |= outward
            cols = 6 + np.flatnonzero(active)
            Minv = self._minverse(q) if Minv is None else Minv
            v += Minv[:, cols] @ np.linalg.solve(Minv[np.ix_(cols, cols)], -v[cols])
            v[cols] = 0.0  # exact, against rounding
        return int(past.size)

    def _minverse(self, q: np.ndarray) -> np.ndarray:
        Minv = pin.computeMinverse(self.model, self.data, q)
        return np.triu(Minv) + np.triu(Minv, 1).T


def default_plant_step(dt_control: float) -> float:
    """The plant step when ``plant.dt`` is null: see the README's convergence study."""
    return dt_control / DEFAULT_SUBSTEPS


#: Plant steps per control period when ``plant.dt`` is null (from the convergence study).
DEFAULT_SUBSTEPS = 2
