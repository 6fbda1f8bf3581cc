"""The digital controller: the coordinated law run every control period, held actuator commands.

A flight computer samples the state every ``dt`` (``controller.dt``), computes one command per
actuator and holds it until the next sample (a zero-order hold). This module is that computer;
the robot that moves under the held command is the plant's business (:mod:`breve.sim.plants`).

The law (:class:`~breve.control.CoordinatedController`) is continuous time: it returns the split
``M e_dot = f_explicit - D e`` of the reduced dynamics. How the damping is *discretised* is the
controller's choice (``controller.damping``): the command is the wrench under which the nominal
model reaches, after one period, the velocity that a registered reduced step reaches::

    v+  = step(M_breve, D_breve, f_explicit; dt)                         (the law's discretisation)
    F   = M_breve (v+ - v_breve) / dt + C_hat[3:] y                      (1)
    tau = Gamma^T [f_c; F] = [f_B; tau_B; tau_arm]                       (2)

``C_hat[3:] y = C_breve v_breve + C_c v_c`` carries the Coriolis and Gamma_dot terms, so that
(2) is what the actuators are commanded, not a net force. With ``explicit`` (forward Euler), (1)
is the sampled law ``F_breve = M a_des + C v_des - D e - J_x^T K x`` itself: stable iff
``dt mu_max < 2``, per mode ``v+ = (1 - dt mu) v`` under a zero-order hold. With ``implicit``
(the IMEX step ``(M + dt D) dv = dt RHS``) the command is causal and stable for every ``dt mu``,
but it is a different law: per mode of ``M^-1 D`` the damping it flies is

    mu_eff = (1 - rho(dt mu)) / dt = mu / (1 + dt mu)  < 1 / dt          (3)

and its stiffness and feed-forward are scaled by the same ``1 / (1 + dt mu)``.
:func:`effective_damping` reports (3) per mode; the run's manifest records it.

Actuators (each command clipped to its limit *as a command*, and flagged when it saturates):
thrusters give ``f_B`` (bus frame, ``controller.base.thrust_limit`` per axis), reaction wheels
``tau_B`` (``controller.base.torque_limit`` per axis), joint drives ``tau_arm`` (the robot's
datasheet torque limits). A drive at its rated speed gives no torque that would drive it faster
(evaluated at the control rate, the same for every plant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from breve.control import _kernel
from breve.control.coordinated import ControlOutput, CoordinatedController
from breve.integrators import Integrator, get_integrator


def damping_law(controller_spec) -> Integrator:
    """The reduced step behind ``controller.damping`` (with ``controller.damping_options``).

    Raises:
        SpecError: an unknown option (key ``controller.damping_options.<opt>``).
    """
    from breve.errors import SpecError

    try:
        return get_integrator(controller_spec.damping_integrator, **controller_spec.damping_options)
    except SpecError as exc:
        key = (exc.key or "").replace("integrator.options", "controller.damping_options")
        raise SpecError(str(exc.args[0]) if exc.args else str(exc), key=key) from None


@dataclass(slots=True)
class ActuatorCommand:
    """What the actuators are commanded over one control period (held constant over it).

    Attributes:
        tau: (nv,) generalized force held, Pinocchio's convention ``[f_B; tau_B; tau_arm]``
            [N, N m]: thruster force in the bus frame, wheel torque on the bus, joint torques.
        tau_demand: (nv,) the same before the actuator limits.
        F_breve: (nb,) reduced wrench of eq. (1) before the limits (the law's command).
        thrust_saturated: (3,) thruster axes at their limit.
        wheel_saturated: (3,) wheel axes at their limit.
        joint_saturated: (n,) joints at their torque limit.
        speed_limited: (n,) joints at their rated speed whose outward torque was withheld.
    """

    tau: np.ndarray
    tau_demand: np.ndarray
    F_breve: np.ndarray
    thrust_saturated: np.ndarray
    wheel_saturated: np.ndarray
    joint_saturated: np.ndarray
    speed_limited: np.ndarray

    @property
    def thrust_B(self) -> np.ndarray:
        """(3,) thruster force, bus frame [N]."""
        return self.tau[0:3]

    @property
    def wheel_torque_B(self) -> np.ndarray:
        """(3,) reaction-wheel torque on the bus, bus frame [N m]."""
        return self.tau[3:6]

    @property
    def joint_torque(self) -> np.ndarray:
        """(n,) joint torques [N m]."""
        return self.tau[6:]

    @classmethod
    def zero(cls, nv: int) -> ActuatorCommand:
        """All actuators off (held over the first period under a computation delay)."""
        n = nv - 6
        off = np.zeros(3, dtype=bool)
        return cls(np.zeros(nv), np.zeros(nv), np.zeros(nv - 3), off, off.copy(),
                   np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))


@dataclass(slots=True)
class Decision:
    """One control period: the law's output, the command to hold and the nominal target.

    Attributes:
        ctrl: the law's :class:`ControlOutput`.
        command: the :class:`ActuatorCommand` computed this period.
        held: the command the actuators hold over this period (``command``, or the previous
            period's under ``controller.delay: 1``).
        v_breve_next: (nb,) the velocity the nominal model reaches under the discretised law.
        f_c_W: (3,) CoM force the command was built from [N] (after saturation and noise).
    """

    ctrl: ControlOutput
    command: ActuatorCommand
    held: ActuatorCommand
    v_breve_next: np.ndarray
    f_c_W: np.ndarray


class DigitalController:
    """The coordinated law at its control period, outputting held actuator commands.

    Args:
        spec: the mission's ``ControllerSpec`` (period, damping law, delay, actuator limits).
        robot: the robot (joint torque and speed limits).
        r_cam: camera standoff from the CoM [m].
    """

    def __init__(self, spec, robot, r_cam: float):
        self.spec = spec
        self.dt = spec.dt
        self.damping = damping_law(spec)
        self.law = CoordinatedController(spec, r_cam, with_stiffness=self.damping.implicit_stiffness,
                                         n_null=robot.n_arm - 6)
        self.thrust_limit = spec.base.thrust_limit
        self.wheel_limit = spec.base.torque_limit
        self._thrust_limit = 0.0 if self.thrust_limit is None else float(self.thrust_limit)
        self._wheel_limit = 0.0 if self.wheel_limit is None else float(self.wheel_limit)
        self.joint_limit = np.asarray(robot.effort_limit, dtype=float)
        self.speed_limit = np.asarray(robot.velocity_limit, dtype=float)
        self.delay = spec.delay
        self._pending = ActuatorCommand.zero(robot.nv)

    def decide(self, dyn, ref, p_c: np.ndarray, v_c: np.ndarray, force_noise=None) -> Decision:
        """One control period at the measured state ``dyn``.

        Args:
            dyn: circumcentroidal terms at the measured state.
            ref: the guidance reference for this period.
            p_c, v_c: (3,) CoM position [m] and velocity [m/s] as navigation reports them.
            force_noise: ``f_c -> f_c`` applied after the CoM law's saturation (actuation noise),
                or None.
        """
        dt = self.dt
        ctrl = self.law.compute(dyn, ref, dt, p_c, v_c)
        f_c = ctrl.f_c_W if force_noise is None else force_noise(ctrl.f_c_W)
        v_next = self.damping.step(ctrl.reduced, dt)
        command = self.command(dyn, ctrl, v_next, f_c)
        if self.delay:
            held, self._pending = self._pending, command
        else:
            held = command
        return Decision(ctrl, command, held, v_next, f_c)

    def command(self, dyn, ctrl: ControlOutput, v_breve_next: np.ndarray, f_c_W: np.ndarray) -> ActuatorCommand:
        """Eqs. (1)-(2) and the actuator limits (compiled: :func:`breve.control._kernel.command`)."""
        red = ctrl.reduced
        return ActuatorCommand(*_kernel.command(
            red.M, red.v, v_breve_next, self.dt, dyn.C_hat[3:], dyn.y, dyn.Gamma, np.asarray(f_c_W, dtype=float),
            self._thrust_limit, self.thrust_limit is not None, self._wheel_limit, self.wheel_limit is not None,
            self.joint_limit, self.speed_limit, dyn.v[6:]))


@dataclass(frozen=True)
class DampingMode:
    """One mode of ``M_breve^-1 D_breve`` and the damping a discretised law flies in it.

    Attributes:
        mu: specified decay rate [1/s].
        mu_effective: ``(1 - rho(dt mu)) / dt`` [1/s], the rate of the one-period decay the law
            gives (negative: the mode grows; ``mu`` itself for an exact law).
        rho: one-period multiplier of the mode under a zero-order hold.
        bus_share: ``|u[:3]| / |u|`` of the mode shape (1: a pure bus-rate mode).
    """

    mu: float
    mu_effective: float
    rho: float
    bus_share: float

    @property
    def ratio(self) -> float:
        """``mu_effective / mu``: the fraction of the specified damping the law flies."""
        return self.mu_effective / self.mu if self.mu > 0 else 1.0

    def as_dict(self) -> dict:
        return {"mu": self.mu, "mu_effective": self.mu_effective, "rho": self.rho,
                "bus_share": self.bus_share, "ratio": self.ratio}


def effective_damping(damping: Integrator, M: np.ndarray, D: np.ndarray, dt: float) -> list[DampingMode]:
    """Per mode of ``M^-1 D`` (``D u = mu M u``), the specified and the effective decay rate.

    Args:
        damping: the law's discretisation (``damping_law(spec)``).
        M: (nb, nb) SPD reduced inertia; D: (nb, nb) symmetric PSD damping.
        dt: control period [s].

    Returns:
        Modes sorted by ``mu``, fastest first.
    """
    mus, U = eigh(D, M)
    modes = []
    for i in np.argsort(-mus):
        mu = max(float(mus[i]), 0.0)
        rho = float(damping.amplification(mu, dt))
        u = U[:, i]
        modes.append(DampingMode(mu, (1.0 - rho) / dt, rho, float(np.linalg.norm(u[:3]) / np.linalg.norm(u))))
    return modes


def dt_mu_max_note(controller_spec) -> str:
    """What the logged ``dt * mu_max`` means under the run's ``controller.damping`` (the note of the
    scorecard's ``dt_mu_max`` rows): the stability limit of that law, and where it stops flying the
    specified damping.

    Args:
        controller_spec: the spec's ``controller`` (``damping``, ``damping_options``).
    """
    law = damping_law(controller_spec)
    damping = controller_spec.damping
    limit = law.stability_limit
    if limit == float("inf"):
        # rho = 1 / (1 + dt mu): the mode decays at mu / (1 + dt mu), under half of mu past 1.
        return (f"{damping} damping: stable at any value; above 1 the fastest mode gets less than "
                "half its specified damping rate")
    n = getattr(law, "substeps", 1)
    if n > 1:   # rho = (1 - dt mu / n)^n
        return f"{damping} damping in {n} substeps: stable below {limit:g}"
    # rho = 1 - dt mu: negative (an alternating error) past 1, growing past 2.
    return f"{damping} damping: stable below {limit:g}; between 1 and 2 the error alternates sign as it decays"


def damping_summary(modes: list[DampingMode], damping: str, dt: float) -> str | None:
    """One line for the user when the law does not fly the damping the spec asks for.

    Names the bus mode (largest bus share) and the fastest mode when either is flown at less
    than half its specified rate (an implicit law past ``dt mu = 1``) or grows under the
    zero-order hold (an explicit law past ``dt mu = 2``); None when the law is faithful.

    Args:
        modes: :func:`effective_damping`'s modes; damping: ``controller.damping``; dt: period [s].
    """
    if not modes:
        return None
    bus = max(modes, key=lambda m: m.bus_share)
    fastest = modes[0]
    picked = [("bus", bus)] + ([("fastest", fastest)] if fastest is not bus else [])
    parts = []
    for label, m in picked:
        if m.rho < -1.0:
            parts.append(f"the {label} mode grows {m.rho:+.2f}x per period (dt mu = {dt * m.mu:.2f} > 2)")
        elif m.ratio < 0.5:
            parts.append(f"the {label} mode flies {m.ratio:.3g}x its specified damping rate "
                         f"({m.mu_effective:.1f} of {m.mu:.1f} 1/s, dt mu = {dt * m.mu:.2f})")
    if not parts:
        return None
    return f"controller.damping {damping!r} at dt {dt:g} s: " + "; ".join(parts)
