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

import copy
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from breve._linalg import not_spd
from breve.control import _kernel
from breve.control.coordinated import ControlOutput, CoordinatedController
from breve.control.damping import damping_law
from breve.damping_laws import DampingLaw, max_damping_rate
from breve.damping_laws._kernel import FACTORED
from breve.damping_laws.base import ReducedDynamics
from breve.damping_laws.stability import damping_rate_error
from breve._guard import ABSURD, within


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
        bus: on a bus with hardware, the thruster on-times and wheel motor torques
            (:class:`~breve.hardware.allocation.BusCommand`; ``tau[0:6]`` is then their mean
            wrench, the gyroscopic torque excluded); None on the idealised bus.
    """

    tau: np.ndarray
    tau_demand: np.ndarray
    F_breve: np.ndarray
    thrust_saturated: np.ndarray
    wheel_saturated: np.ndarray
    joint_saturated: np.ndarray
    speed_limited: np.ndarray
    bus: object = None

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
        mu_max: the fastest decay rate of the law's ``M_breve^-1 D_breve`` [1/s]
            (``dt * mu_max`` is the stability number the run logs).
        sound: the CoM force, the law's wrench and this period's command are finite and
            within the divergence guard's bound (``breve._guard.ABSURD``).
    """

    ctrl: ControlOutput
    command: ActuatorCommand
    held: ActuatorCommand
    v_breve_next: np.ndarray
    f_c_W: np.ndarray
    mu_max: float
    sound: bool

    @property
    def nominal(self) -> NominalTarget:
        """What the seed's plant (``plant.model: reduced``) moves the robot to this period."""
        red = self.ctrl.reduced
        return NominalTarget(self.v_breve_next, self.f_c_W, red.M, red.v)


@dataclass(frozen=True, slots=True)
class NominalTarget:
    """The controller's nominal target for one period, the command of the seed's plant.

    Attributes:
        v_breve_next: (nb,) the reduced velocity the law's nominal model reaches at the period's end.
        f_c_W: (3,) the CoM force [N]; M_breve: (nb, nb) the reduced inertia the law used;
        v_breve: (nb,) the reduced velocity at the period's start, as the law read it.
    """

    v_breve_next: np.ndarray
    f_c_W: np.ndarray
    M_breve: np.ndarray
    v_breve: np.ndarray


class DigitalController:
    """The coordinated law at its control period, outputting held actuator commands.

    Args:
        spec: the mission's ``ControllerSpec`` (period, damping law, delay, actuator limits).
        robot: the robot (joint torque and speed limits).
        r_cam: camera standoff from the CoM [m].

    The spec's gains and limits are packed for the compiled period when the controller is built
    (a new spec needs a new controller); ``joint_limit`` and ``speed_limit`` stay settable.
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
        self._joint_limit = np.ascontiguousarray(robot.effort_limit, dtype=float)
        self._speed_limit = np.ascontiguousarray(robot.velocity_limit, dtype=float)
        self._config_flat = None
        self.delay = spec.delay
        self._pending = ActuatorCommand.zero(robot.nv)
        self._period_setup(robot)
        self.allocator = None   # set by allocate_with() on a bus with hardware
        self._wheels_last = None

    def allocate_with(self, allocator, wheels0: np.ndarray) -> None:
        """Give the law's bus wrench to the bus hardware through ``allocator`` (an
        :class:`~breve.hardware.allocation.Allocator`) every period; ``wheels0`` (n_w,) the
        wheels' momenta [N m s] until a period measures them."""
        self.allocator = allocator
        self._wheels_last = np.asarray(wheels0, dtype=float).copy()

    @property
    def held_next(self) -> ActuatorCommand:
        """The command waiting to be held next period under ``delay`` 1 (zero before the first)."""
        return self._pending

    @held_next.setter
    def held_next(self, command: ActuatorCommand) -> None:
        self._pending = command

    def carried_state(self) -> dict:
        """Everything the controller carries to the next period, deep-copied (the mission state's
        ``controller`` part): the law's state, the command waiting under a delay, the wheels'
        last measurement and the pulse modulation's remainder."""
        return {"law": self.law.carried_state(), "pending": copy.deepcopy(self._pending),
                "wheels_last": copy.deepcopy(self._wheels_last),
                "allocator": None if self.allocator is None else self.allocator.carried_state()}

    def load_carried_state(self, state: dict) -> None:
        """Put back (copies of) what :meth:`carried_state` took."""
        self.law.load_carried_state(state["law"])
        self._pending = copy.deepcopy(state["pending"])
        self._wheels_last = copy.deepcopy(state["wheels_last"])
        if (state["allocator"] is None) != (self.allocator is None):
            raise ValueError("the controller's state and the controller disagree on the bus hardware")
        if self.allocator is not None:
            self.allocator.load_carried_state(state["allocator"])

    @property
    def joint_limit(self) -> np.ndarray:
        """(n,) joint torque limits [N m] (the robot's datasheet; settable)."""
        return self._joint_limit

    @joint_limit.setter
    def joint_limit(self, value) -> None:
        self._joint_limit = self._per_joint(value, "joint_limit")
        self._configure()

    @property
    def speed_limit(self) -> np.ndarray:
        """(n,) joint rated speeds [rad/s] (settable)."""
        return self._speed_limit

    @speed_limit.setter
    def speed_limit(self, value) -> None:
        self._speed_limit = self._per_joint(value, "speed_limit")
        self._configure()

    def _per_joint(self, value, name: str) -> np.ndarray:
        a = np.ascontiguousarray(value, dtype=float)
        n = self._joint_limit.shape[0]
        if a.shape != (n,):
            raise ValueError(f"{name} needs one value per arm joint, shape ({n},), got {a.shape}")
        return a

    def _period_setup(self, robot) -> None:
        """The compiled period's configuration and output layout (built once)."""
        law = self.law
        # A damping law with a Python update (no kernel_code, or a subclass overriding
        # _step_impl) takes the stage-by-stage path, so that its own update is the one flown.
        self._compiled = (self.damping.kernel_code is not None
                          and type(self.damping)._step_impl is DampingLaw._step_impl)
        self._configure()
        self._nb = 9 + law.n_null
        self._float_slices, self._flag_slices = _kernel.period_slices(self._nb, robot.nv, law.with_stiffness)
        self._zero3 = np.zeros(3)

    def _configure(self) -> None:
        """The :class:`~breve.control._kernel.PeriodConfig` the compiled period reads, kept as
        :func:`~breve.control._kernel.flat_config` flattens it (again after a joint limit is set)."""
        config = _kernel.PeriodConfig(
            law=self.law.config, dt=float(self.dt), thrust_limit=self._thrust_limit,
            thrust_limited=self.thrust_limit is not None, wheel_limit=self._wheel_limit,
            wheel_limited=self.wheel_limit is not None,
            damping=-1 if self.damping.kernel_code is None else int(self.damping.kernel_code),
            substeps=int(self.damping.substeps), absurd=float(ABSURD), joint_limit=self._joint_limit,
            speed_limit=self._speed_limit)
        self._config_flat = _kernel.flat_config(config)

    def decide(self, dyn, ref, p_c: np.ndarray, v_c: np.ndarray, force_offset: np.ndarray | None = None,
               wheels: np.ndarray | None = None) -> Decision:
        """One control period at the measured state ``dyn``.

        Args:
            dyn: circumcentroidal terms at the measured state.
            ref: the guidance reference for this period.
            p_c, v_c: (3,) CoM position [m] and velocity [m/s] as navigation reports them.
            force_offset: (3,) actuation noise [N] added to the CoM force after the law's
                saturation (``Uncertainty.force_offset``), or None.
            wheels: (n_w,) the wheels' absolute axial momenta [N m s] as measured (a bus with
                hardware), or None (the last measured, or the initial ones).

        Raises:
            numpy.linalg.LinAlgError: the damping law's matrix or ``M_breve`` is not SPD.
        """
        if callable(force_offset):
            raise TypeError("decide() takes the actuation noise as an array, Uncertainty.force_offset, "
                            "not a callable")
        if wheels is not None:
            self._wheels_last = wheels
        self._wheels_now, self._dyn_now = self._wheels_last, dyn
        if not self._compiled:
            return self._decide_stepwise(dyn, ref, p_c, v_c, force_offset)
        law = self.law
        q_arm = dyn.q[7:]
        prev, has_prev, integral = law.carried()
        noisy = force_offset is not None
        status, info, which, floats, flags, f_sat, gamma, z_b, z_e, mu_max, sound = _kernel.controller_period(
            self._config_flat, dyn.mass, np.asarray(p_c, dtype=float), np.asarray(v_c, dtype=float), dyn.v_c, dyn.oMbus.rotation,
            dyn.oMcam.rotation, dyn.oMcam.translation, dyn.s_min_G, dyn.M_breve, dyn.C_breve, dyn.C_c, dyn.v_breve,
            q_arm, dyn.Z, dyn.C_hat[3:], dyn.y, dyn.Gamma, dyn.v[6:], ref.p_cd_W, ref.v_cd_W, ref.a_cd_W,
            ref.R_W_bd, ref.omega_bd_D, ref.R_W_ed, ref.nu_e_plus_des,
            q_arm if law.posture_ref is None else law.posture_ref, prev, has_prev, integral,
            force_offset if noisy else self._zero3, noisy)
        damping = self.damping
        damping.count_compiled_step()
        if status == _kernel.PERIOD_STEP_FAILED:
            raise not_spd(FACTORED[which], info, damping.factorization)
        damping.n_steps += 1  # as DampingLaw.step counts: a step that raised is not counted
        if status == _kernel.PERIOD_EIG_FAILED:
            raise damping_rate_error(info, self._nb)
        # the packed outputs cut into views (breve.control._kernel.PERIOD_FLOATS, PERIOD_FLAGS)
        (f_c, D, f_explicit, v_des, S, F_law, x, e, K, Dd, integral, f_applied, v_next, tau, demand,
         F) = map(floats.__getitem__, self._float_slices)
        thrust_sat, wheel_sat, joint_sat, speed_lim = map(flags.__getitem__, self._flag_slices)
        nb = self._nb
        law.carry(v_des, integral)
        reduced = ReducedDynamics.trusted(dyn.M_breve, D.reshape(nb, nb), f_explicit, dyn.v_breve, v_des,
                                          S.reshape(nb, nb) if law.with_stiffness else None)
        ctrl = ControlOutput(f_c, f_sat, reduced, F_law, x, e, gamma, K, Dd, z_b, z_e)
        command = ActuatorCommand(tau, demand, F, thrust_sat, wheel_sat, joint_sat, speed_lim)
        return self._decision(ctrl, command, v_next, f_applied, mu_max, sound)

    def _decide_stepwise(self, dyn, ref, p_c, v_c, force_offset) -> Decision:
        """:meth:`decide` for a damping law with no compiled update (the same stages, each
        called from Python)."""
        dt = self.dt
        ctrl = self.law.compute(dyn, ref, dt, p_c, v_c)
        f_c = ctrl.f_c_W if force_offset is None else np.asarray(ctrl.f_c_W, dtype=float) + force_offset
        v_next = self.damping.step(ctrl.reduced, dt)
        command = self.command(dyn, ctrl, v_next, f_c)
        sound = all(within(np.asarray(a, dtype=float), ABSURD) for a in (ctrl.f_c_W, ctrl.F_breve, command.F_breve,
                                                                          command.tau))
        # shaped gains (controller.gains: auto): the rates are the asked ones by construction, as
        # the compiled period takes them (no generalised eigenproblem)
        mu_max = (float(np.max(ctrl.D_diag[:9])) if self.law.shaped
                  else max_damping_rate(ctrl.reduced.M, ctrl.reduced.D))
        return self._decision(ctrl, command, v_next, f_c, mu_max, sound)

    def _decision(self, ctrl, command, v_next, f_c, mu_max, sound) -> Decision:
        if self.allocator is not None:
            command = self._allocated(command)
        if self.delay:
            held, self._pending = self._pending, command
        else:
            held = command
        return Decision(ctrl, command, held, v_next, f_c, mu_max, sound)

    def _allocated(self, command: ActuatorCommand) -> ActuatorCommand:
        """``command`` with its bus wrench given to the hardware (thruster on-times, wheel motor
        torques); the residual of the allocation flags the bus axes it could not meet."""
        dyn, al = self._dyn_now, self.allocator
        R = dyn.oMbus.rotation
        r_Bc_B = R.T @ (dyn.com - dyn.oMbus.translation)
        h = self._wheels_now
        bus = al.allocate(command.tau[0:3], command.tau[3:6], r_Bc_B, dyn.omega_B, h)
        tau = command.tau.copy()
        tau[0:3] = bus.thrust_B
        tau[3:6] = bus.bus_torque_B(al.hw.axis_B)
        res = np.abs(bus.residual)
        return ActuatorCommand(tau, command.tau_demand, command.F_breve, res[0:3] > RESIDUAL_FORCE,
                               res[3:6] > RESIDUAL_TORQUE, command.joint_saturated, command.speed_limited, bus)

    def command(self, dyn, ctrl: ControlOutput, v_breve_next: np.ndarray, f_c_W: np.ndarray) -> ActuatorCommand:
        """Eqs. (1)-(2) and the actuator limits (compiled: :func:`breve.control._kernel.command`)."""
        red = ctrl.reduced
        return ActuatorCommand(*_kernel.command(
            red.M, red.v, v_breve_next, self.dt, dyn.C_hat[3:], dyn.y, dyn.Gamma, np.asarray(f_c_W, dtype=float),
            self._thrust_limit, self.thrust_limit is not None, self._wheel_limit, self.wheel_limit is not None,
            self.joint_limit, self.speed_limit, dyn.v[6:]))


#: Allocation residuals above which a bus axis is flagged as not met [N], [N m]: where the wrench
#: is feasible the allocation meets it as equality constraints, to 9e-17 N and 3e-17 N m on the
#: reference mission (tests/test_bus_hardware.py).
RESIDUAL_FORCE = 1e-6
RESIDUAL_TORQUE = 1e-7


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


def effective_damping(damping: DampingLaw, M: np.ndarray, D: np.ndarray, dt: float) -> list[DampingMode]:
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


def dt_mu_max_note(controller_spec, period_map: dict | None = None) -> str:
    """What the logged ``dt * mu_max`` means under the run's ``controller.damping`` (the note of the
    scorecard's ``dt_mu_max`` rows): the stability limit of that law for its own model, where it
    stops flying the specified damping, and, given the run's ``period_map`` record
    (:meth:`breve.diagnostics.period_map.PeriodMapResult.record`), what the loop as flown measured.

    Args:
        controller_spec: the spec's ``controller`` (``damping``, ``damping_options``).
        period_map: the run summary's ``period_map``, or None.
    """
    from breve.diagnostics.period_map import verdict

    note = _law_note(controller_spec)
    if not period_map:
        return note
    r = period_map["radius"]
    flown = ("at or past a joint stop, not measured" if period_map.get("outside_limits") else
             f"radius {r:.4g} ({period_map.get('task', '-')}): {verdict(r)}")
    return f"{note}; the loop as flown, its period map at the start: {flown}"


def _law_note(controller_spec) -> str:
    law = damping_law(controller_spec)
    damping = controller_spec.damping
    limit = law.stability_limit
    if limit == float("inf"):
        # rho = 1 / (1 + dt mu): the mode decays at mu / (1 + dt mu), under half of mu past 1.
        return (f"{damping} damping: stable at any value for the law's own model; above 1 the fastest mode "
                "gets less than half its specified damping rate")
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
