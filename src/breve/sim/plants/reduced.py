"""The seed system's plant: the controller's own discretised closed loop plays the robot.

:class:`ReducedPlant` moves the reduced velocity to the nominal model's target ``v_breve+`` of
the controller's damping law (so the law's discretisation *is* the robot's motion), applies the
bus torque limit by re-solving the step, reconstructs the generalized velocity hierarchically,
clips joint rates at ``v_max``, stops joints at their position limits and moves the
configuration on the Lie group at the control period. It cannot say whether a set of gains
flies on a robot whose controller runs at ``dt``: that is the multibody plant's job
(:mod:`breve.sim.plants.multibody`). It stays to reproduce the seed (``specs/legacy_explicit.yaml``)
bit for bit. Its arithmetic is compiled (:mod:`breve.sim.plants._reduced`, one call a period);
the configuration update and the momentum projection are two Pinocchio calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from breve._linalg import not_spd
from breve.carried import Carries
from breve.dynamics import DampingSchedule, ReconstructionTier, project_momentum
from breve.sim.plants import _reduced
from breve.sim.plants.record import PlantRecord


@dataclass(frozen=True, slots=True)
class PlantStep:
    """Result of one plant step.

    Attributes:
        q, v: (nq,), (nv,) new state.
        F_applied: (nb,) reduced wrench the step applied, ``M_breve (v_breve+ - v_breve) / dt``
            (it includes the damping law's implicit damping and the bus torque limit).
        tau: (nv,) generalized forces ``Gamma^T [f_c; F_applied]`` [N, N m] (a net force: the
            Coriolis and Gamma_dot terms are not in it; ``tau_held`` adds them).
        tau_held: (nv,) the generalized force that moves the true robot as this step does at
            its start, ``Gamma^T [f_c; F_applied + C_hat[3:] y]``.
        bus_saturated: (3,) bus torque axes that hit the limit.
        arm_saturated: (n,) joints whose torque exceeds the datasheet limit (flagged, not clipped).
        tier: reconstruction tier used; damping: its lambda.
        rate_clipped: number of joint rates clipped to v_max; limit_stopped: joints stopped at limits.
        substeps: plant steps taken over the period (1).
    """

    q: np.ndarray
    v: np.ndarray
    F_applied: np.ndarray
    tau: np.ndarray
    tau_held: np.ndarray
    bus_saturated: np.ndarray
    arm_saturated: np.ndarray
    tier: ReconstructionTier
    damping: float
    rate_clipped: int
    limit_stopped: int
    substeps: int = 1


class ReducedPlant(Carries):
    """Closed-loop reduced dynamics integrated at the control step.

    Args:
        robot: the robot model.
        damping_law: the controller's damping law (a :class:`breve.damping_laws.DampingLaw`).
        controller_spec: the mission's ``ControllerSpec`` (limits, reconstruction schedule).
        momentum_projection: after the configuration update, correct the bus linear velocity so
            that the CoM moves exactly at the integrated ``v_c`` (Newton's law holds to round-off
            at every step and any dt).
    """

    CARRIED = ("_theta_dot_last",)   # the arm rates held if a reconstruction fails

    def __init__(self, robot, damping_law, controller_spec, momentum_projection: bool = True):
        self.robot = robot
        self.damping_law = damping_law  # the controller's damping discretisation: this plant's motion
        self.v_max = controller_spec.v_max
        self.joint_limit_clip = controller_spec.joint_limit_clip
        self.bus_torque_limit = controller_spec.base.torque_limit
        rec = controller_spec.reconstruction
        self.schedule = DampingSchedule(onset=rec.onset, lambda_max=rec.lambda_max)
        self._theta_dot_last = np.zeros(robot.n_arm)  # the arm rates held if a reconstruction fails
        self.momentum_projection = momentum_projection
        self._com_data = robot.create_data()
        # the limits this plant does not model, flagged off in every record (shared, never written)
        self._no_thrust_limit = np.zeros(3, dtype=bool)
        self._no_speed_limit = np.zeros(robot.n_arm, dtype=bool)

    name = "reduced"
    backend = ""
    integrator_name = ""

    def advance(self, q: np.ndarray, v: np.ndarray, dyn, decision, dt: float) -> PlantRecord:
        """Move the robot over one control period: the :class:`~breve.control.digital.Decision`'s
        nominal target ``v_breve_next`` and CoM force ``f_c_W`` (see :meth:`step`). The seed's
        plant applies its own limits (the wheels; arm torques flagged, not clipped; no thrust or
        speed limit) and logs its reconstruction's tier, damping and clipped rates."""
        nominal = decision.nominal   # the controller's command to this plant (not its internals)
        s = self._period(q, dyn, nominal.M_breve, nominal.v_breve, nominal.v_breve_next, nominal.f_c_W, dt)
        return PlantRecord(s.q, s.v, s.tau_held, s.F_applied, self._no_thrust_limit, s.bus_saturated,
                           s.arm_saturated, self._no_speed_limit, s.substeps, s.limit_stopped,
                           {"recon_tier": int(s.tier), "recon_damping": s.damping, "rate_clipped": s.rate_clipped})

    def step(self, q: np.ndarray, v: np.ndarray, dyn, ctrl, dt: float, f_c_W: np.ndarray | None = None,
             v_breve_next: np.ndarray | None = None) -> PlantStep:
        """Move the robot over one control step.

        Args:
            q, v: (nq,), (nv,) current state; dyn: its circumcentroidal terms.
            ctrl: the controller's decision; dt: step [s].
            f_c_W: (3,) CoM force actually applied [N] (default the controller's, after its
                saturation; the uncertainty model may add actuation noise).
            v_breve_next: (nb,) the damping law's step of ``ctrl.reduced`` if already taken.
        """
        red = ctrl.reduced
        v_b = self.damping_law.step(red, dt) if v_breve_next is None else v_breve_next
        f_c = ctrl.f_c_W if f_c_W is None else f_c_W
        return self._period(q, dyn, red.M, red.v, v_b, f_c, dt)

    def _period(self, q, dyn, M_breve, v_breve, v_breve_next, f_c_W, dt: float) -> PlantStep:
        """The period: the robot moved to ``v_breve_next`` under the reduced inertia ``M_breve``
        from ``v_breve``, with the CoM force ``f_c_W`` (see :meth:`step`)."""
        robot = self.robot
        lam, bus_limit = self.schedule.damping(dyn.s_min_J), self.bus_torque_limit
        out = _reduced.reduced_plant_period(
            M_breve, v_breve, np.asarray(v_breve_next, dtype=float), np.asarray(f_c_W, dtype=float), dyn.Gamma,
            dyn.Gamma_dot, dyn.v, dyn.C_hat, dyn.y, dyn.mass, dt, 0.0 if bus_limit is None else float(bus_limit), bus_limit is not None,
            robot.effort_limit, lam, self._theta_dot_last,
            self.v_max, self.joint_limit_clip, q[7:], robot.upper_limit, robot.lower_limit)
        status, v_new, v_c_next, F, tau, tau_held, bus_sat, arm_sat, tier, clipped, stopped, info = out
        if status == _reduced.BUS_SOLVE_FAILED:
            raise not_spd("M_breve", info, "dposv")  # the bus torque limit's re-solve
        self._theta_dot_last = v_new[6:].copy()
        q_new = pin.integrate(robot.model, q, v_new * dt)
        if self.momentum_projection:
            # Re-impose the integrated CoM velocity at the new configuration (only v_B changes):
            # without it Gamma(q+) v+ reads v_c off by O(dt^2) per step, a first-order drift of
            # the linear momentum.
            J_com = pin.jacobianCenterOfMass(robot.model, self._com_data, q_new)
            v_new = project_momentum(J_com, v_new, v_c_next)
        return PlantStep(q_new, v_new, F, tau, tau_held, bus_sat, arm_sat, ReconstructionTier(tier), lam,
                         clipped, stopped)
