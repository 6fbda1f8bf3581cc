"""The mission step loop (docs/design.md section 3), its divergence guard and stability monitor.

Three parts, each in its own place: the digital controller (:mod:`breve.control.digital`) runs
once per control period ``controller.dt`` and outputs actuator commands held over the period;
the plant (:mod:`breve.sim.plants`) moves the robot under them; the plant's integrator is the
plant's business. One control period at the state (q, v):

1. one Pinocchio pass: frames, CoM, Gamma, Gamma_dot, M_breve, C_breve, C_c, J_e, s_min_G, s_min_J
   (``v_breve = Gamma(q) v`` is recomputed here every step, never carried as a separate state);
2. uncertainty tick (draws nothing when every channel is off, so such a run is bit-identical
   to one without the block);
3. guidance: CoM, bus and camera references with feed-forward (the scan aim re-plans here from
   the coverage counts marked so far, :mod:`breve.guidance.scan`);
4.-7. the controller: conditioning ramp, CoM force, task errors, the reduced right-hand side,
   its damping discretisation and the held actuator commands (clipped to their limits);
8.-9. the plant over the period: multibody dynamics under the held commands at the plant step
   (or, for the reduced plant, the controller's own step, limits, reconstruction, q update);
10. coverage marking from the achieved camera pose every ``inspection.mark_every`` steps (the
   robot's minimum distance to the target, :mod:`breve.inspection.keepout`, is taken right after
   step 1's Pinocchio pass, every ``keep_out.every`` steps, and held in between);
11. the step's record to the run log.

The guard stops the run before a non-finite or absurd value (|x| > 1e10) can reach the log and
records which field, index and step; the monitor logs ``dt * mu_max`` every step and warns once
when it passes 2 under a law with explicit damping (the seed's period-2 condition).
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from breve.control.digital import DigitalController
from breve.dynamics import circumcentroidal
from breve.errors import DivergenceError, SpecError
from breve.guidance import MissionGuidance
from breve.inspection import CoverageMap, PinholeCamera
from breve.inspection.camera import camera_from_spec
from breve.inspection.keepout import KeepOut
from breve.inspection.visibility import mission_visibility
from breve.sim.initial import initial_state
from breve._guard import ABSURD, within
from breve.sim.divergence import Divergence, check_divergence
from breve.sim.plants import make_plant
from breve.sim.resources import ResourceTracker
from breve.sim.state import MissionState
from breve.sim.uncertainty import Uncertainty


class StabilityWarning(UserWarning):
    """dt * mu_max passed the damping law's own stability limit (2 explicit, 2 N for N explicit
    substeps; the implicit laws have none on their model): expect a ripple or a divergence."""


def stability_warning_text(law, damping: str, mu_max: float, dt: float, t: float) -> str:
    """The monitor's one warning: the fastest damping mode past ``law``'s own stability limit.

    Args:
        law: the run's damping law (an :class:`~breve.damping_laws.DampingLaw`).
        damping: its ``controller.damping`` name; mu_max [1/s]; dt [s]; t [s] the step's time.
    """
    dt_mu = dt * mu_max
    rho = float(law.amplification(mu_max, dt))
    growth = ("a period-2 ripple" if law.regime(mu_max, dt) == "period-2 growth" else
              "a monotone growth (not a period-2), unless the actuator limits hold it")
    return (f"dt * mu_max = {dt_mu:.2f} > {law.stability_limit:g} at t = {t:.2f} s under controller.damping "
            f"{damping!r}: the sampled damping is past its stability limit (multiplier {rho:+.3g} per period; "
            f"stable below controller.dt = {law.critical_period(mu_max):.4g} s); expect {growth}")


def _norm(x: np.ndarray) -> float:
    return math.sqrt(float(x @ x))


@dataclass
class MissionOutcome:
    """How the loop ended: status ``complete``, ``diverged`` or ``interrupted`` (``stop`` asked the
    loop to end; ``t_end`` is then the simulated time reached, ``n_steps * dt``), steps run,
    divergence info."""

    status: str
    n_steps: int
    t_end: float
    divergence: Divergence | None = None
    stability_warned: bool = False


@dataclass
class MissionSetup:
    """Everything a mission builds before its first step (so bad input fails before any output).

    Attributes:
        guidance, controller, plant: the mission's parts (``controller`` is the
            :class:`DigitalController`; ``damping_law`` its damping law, for the record).
        q0, v0: (nq,), (nv,) the initial state (camera on its reference pose, at rest).
        noise: the uncertainty model (draws nothing when off).
        camera, coverage: the inspection camera and coverage map, or None when disabled.
        resources: the thruster and wheel resource tracker (:mod:`breve.sim.resources`).
    """

    guidance: MissionGuidance
    controller: DigitalController
    damping_law: object
    plant: object
    q0: np.ndarray
    v0: np.ndarray
    noise: Uncertainty
    camera: PinholeCamera | None
    coverage: CoverageMap | None
    resources: ResourceTracker | None = None
    keep_out: KeepOut | None = None  # robot-to-target distance (breve.inspection.keepout), None when off
    wheels0: np.ndarray | None = None  # the wheels' initial momenta (bus hardware), None on the idealised bus
    navigation: object | None = None  # the navigation filters riding along (breve.navigation.navigator), None when off


def prepare(spec, robot, target) -> MissionSetup:
    """Build the mission's parts and initial state.

    Raises:
        SpecError: e.g. an unknown damping option, a plant backend that cannot load the robot,
            or a camera pose the arm cannot reach.
    """
    guidance = MissionGuidance(target, spec.guidance)
    controller = DigitalController(spec.controller, robot, spec.guidance.camera.standoff)
    damping_law = controller.damping
    plant = make_plant(spec, robot, damping_law)
    initial_arm = None if spec.robot.initial_arm is None else np.asarray(spec.robot.initial_arm)
    q, v = initial_state(robot, guidance.start(), spec.guidance.camera.standoff, initial_arm)
    posture = spec.controller.arm.posture
    if posture is not None and len(posture) != robot.n_arm:
        raise SpecError(f"needs one angle per arm joint ({robot.n_arm} for {robot.name}), got {len(posture)}",
                        key="controller.arm.posture")
    controller.law.set_posture(q[7:] if posture is None else np.asarray(posture, dtype=float))
    noise = Uncertainty(spec.uncertainty, np.random.default_rng(spec.simulation.seed))
    camera = coverage = None
    if spec.inspection.enabled:
        camera = camera_from_spec(spec)
        coverage = CoverageMap(target, mission_visibility(target, spec))
    if spec.guidance.camera.aim == "scan":  # the schema makes the scan aim require inspection.enabled
        guidance.attach_coverage(coverage, camera, target)
    keep_out_on = spec.inspection.enabled if spec.keep_out.enabled is None else spec.keep_out.enabled
    keep_out = KeepOut(robot, target) if keep_out_on else None
    navigation = None
    if spec.navigation.enabled:
        from breve.navigation.navigator import Navigator

        navigation = Navigator(spec.navigation, robot.mass, spec.controller.dt, spec.simulation.seed)
        if spec.navigation.control and keep_out_on:   # the keep-out the estimate keeps, on its own bounds
            navigation.attach_keep_out(KeepOut(robot, target), spec.keep_out.distance)
    return MissionSetup(guidance, controller, damping_law, plant, q, v, noise, camera, coverage,
                        _resource_tracker(spec, robot), keep_out=keep_out,
                        wheels0=_bus_hardware(spec, controller, plant), navigation=navigation)


def _bus_hardware(spec, controller, plant) -> np.ndarray | None:
    """Give the controller its allocator and the plant its wheels when the bus flies hardware;
    the wheels' initial absolute momenta (n_w,) [N m s] (on the set-point, the robot at rest), or
    None on the idealised bus."""
    from breve.hardware.allocation import Allocator
    from breve.hardware.layout import bus_hardware
    from breve.hardware.plant import BusPlant

    try:
        hw = bus_hardware(spec.bus)
    except ValueError as exc:
        raise SpecError(str(exc), key="bus") from None
    if hw is None:
        return None
    h0 = np.linalg.pinv(hw.axis_B) @ np.asarray(spec.bus.momentum.set_point, dtype=float)
    controller.allocate_with(Allocator(hw, spec.bus, spec.controller.dt), h0)
    plant.bus = BusPlant(hw, h0)
    return h0


def _resource_tracker(spec, robot) -> ResourceTracker:
    return ResourceTracker(robot.mass, spec.resources.isp, spec.controller.dt,
                           wheel_capacity=spec.resources.wheel_capacity,
                           propellant_budget=spec.bus.propellant_mass, thrust_limit=spec.controller.base.thrust_limit)


#: The residuals' columns, in place for a plant whose diagnostics give their values.
_RESIDUAL_PLACES = {"allocation_force_residual": 0.0, "allocation_torque_residual": 0.0}


def _clip_residual(held) -> dict:
    """What the idealised bus's limits withheld of the law's bus wrench (its "allocation
    residual"; a bus with hardware logs its allocation's own)."""
    d = held.tau_demand - held.tau
    return {"allocation_force_residual": _norm(d[0:3]), "allocation_torque_residual": _norm(d[3:6])}


class Mission:
    """One mission in flight: its parts (a :class:`MissionSetup`) and the loop's own carried values.

    :meth:`step` runs one control period in place and returns its run-log record;
    :meth:`state` takes the whole discrete state at the start of the next period as one
    :class:`~breve.sim.state.MissionState` (a deep copy) and :meth:`restore` puts one back, so
    ``restore(s); step(); state()`` is the mission's ``step(state) -> (state, record)``
    (:meth:`step_from`). A checkpoint stores a state; ``breve run --resume`` restores it.

    Args:
        spec, robot: the mission's spec and robot model.
        setup: its :func:`prepare` result.
    """

    #: The parts whose own state a :class:`~breve.sim.state.MissionState` holds, by name.
    PARTS = ("controller", "plant", "guidance", "noise", "coverage", "resources", "keep_out", "navigation")

    def __init__(self, spec, robot, setup: MissionSetup):
        self.spec, self.robot, self.setup = spec, robot, setup
        self.dt = spec.controller.dt
        self.resources = setup.resources or _resource_tracker(spec, robot)
        self._data = robot.create_data()
        nav = setup.navigation   # the estimated state's terms (navigation.control) need data of their own
        self._data_estimate = robot.create_data() if nav is not None and nav.controls else None
        self.freeze_floor = spec.controller.arm.null_space.freeze_floor
        self._stability_limit = setup.damping_law.stability_limit  # the law's own limit (2, 2 N, none)
        self.k = 0
        self.q, self.v = setup.q0, setup.v0
        self.null_basis = None
        self.wheels = setup.wheels0   # the wheels' momenta as the plant last reported them (bus hardware)
        self.keep_out_record: dict = {}
        self.warned = False
        self._in_step = False   # True inside step(), and after one that did not finish
        # a part of one's own (a plant, say) that does not declare its carried state cannot be
        # checkpointed: the run then writes no mission states (and cannot be resumed)
        self.checkpointable = all(part is None or hasattr(part, "carried_state")
                                  for part in map(self._part, self.PARTS))

    def _part(self, name: str):
        s = self.setup
        return {"controller": s.controller, "plant": s.plant, "guidance": s.guidance, "noise": s.noise,
                "coverage": s.coverage, "resources": self.resources, "keep_out": s.keep_out,
                "navigation": s.navigation}[name]

    def state(self) -> MissionState:
        """The whole discrete state at the start of the period about to run (a deep copy).

        Raises:
            TypeError: a part does not declare its carried state (``carried_state()``; see
                :class:`breve.carried.Carries`).
        """
        if not self.checkpointable:
            missing = [name for name in self.PARTS if self._part(name) is not None
                       and not hasattr(self._part(name), "carried_state")]
            raise TypeError(f"the mission's {', '.join(missing)} does not declare its carried state "
                            "(carried_state() / load_carried_state(): breve.carried.Carries)")
        parts = {}
        for name in self.PARTS:
            part = self._part(name)
            parts[name] = None if part is None else part.carried_state()
        return MissionState(self.k, self.q.copy(), self.v.copy(), copy.deepcopy(self.wheels),
                            copy.deepcopy(self.null_basis), copy.deepcopy(self.keep_out_record), self.warned, parts)

    def restore(self, state: MissionState) -> None:
        """Put the mission at ``state`` (copies of it: the same state can be restored again).

        Raises:
            ValueError: a state of another mission (its parts do not match this one's).
        """
        for name in self.PARTS:
            part = self._part(name)
            if (part is None) != (state.parts.get(name) is None):
                raise ValueError(f"the mission state's '{name}' does not match this mission's")
            if part is not None:
                part.load_carried_state(state.parts[name])
        self.k = int(state.step)
        self.q, self.v = state.q.copy(), state.v.copy()
        self.wheels = copy.deepcopy(state.wheels)
        self.null_basis = copy.deepcopy(state.null_basis)
        self.keep_out_record = copy.deepcopy(state.keep_out_record)
        self.warned = bool(state.warned)
        self._in_step = False

    def checkpoint(self) -> bytes | None:
        """The state as bytes for the run log's checkpoint (:meth:`MissionState.to_bytes`), or None
        inside a period, or after one that did not finish (a divergence, the orbit's end): such a
        state is no period's start."""
        return None if self._in_step or not self.checkpointable else self.state().to_bytes()

    def step_from(self, state: MissionState, record: bool = True) -> tuple[MissionState, dict | None]:
        """``step(state) -> (state, record)``: the period from ``state``, and the state after it
        (the record as :meth:`step`'s; None when the orbit was complete before the period)."""
        self.restore(state)
        out = self.step(record)
        return self.state(), out

    def step(self, record: bool = True) -> dict | None:
        """Run the period ``k`` in place; its run-log record (``{}`` when ``record`` is False), or
        None when the orbit is complete and the mission ends before this period (nothing moves).

        Raises:
            DivergenceError: a value out of bounds (raised before anything non-finite is logged).
        """
        spec, robot, dt, k = self.spec, self.robot, self.dt, self.k
        sim, insp = spec.simulation, spec.inspection
        s = self.setup
        guidance, controller, damping_law, plant = s.guidance, s.controller, s.damping_law, s.plant
        noise, camera, coverage, keep_out, resources = s.noise, s.camera, s.coverage, s.keep_out, self.resources
        q, v, wheels = self.q, self.v, self.wheels
        t = k * dt
        self._in_step = True
        dyn = circumcentroidal(robot, q, v, self._data, self.null_basis, self.freeze_floor)
        self.null_basis = dyn.Z  # held while s_min_J < freeze_floor (redundant arms; empty for n = 6)
        if keep_out is not None and k % spec.keep_out.every == 0:  # data.oMi is at q here
            ko = keep_out.update(self._data)
            self.keep_out_record = {"keep_out_distance": ko.distance, "keep_out_body": ko.body}
        noise.tick()
        p_c, v_c = noise.state(dyn.com, dyn.v_c)  # navigation: what guidance and control see
        dyn_flown = dyn   # the terms the controller flies on: the truth's, or the estimate's
        nav_record = {}
        if s.navigation is not None:
            nav_record = s.navigation.step(k, self._data.oMi[1].rotation, dyn.com, dyn.v_c, q[7:])
            if s.navigation.controls:   # navigation.control: guidance and control act on the estimate
                q_est, v_est, p_c, v_c = s.navigation.estimated_state(robot, self._data_estimate)
                dyn_flown = circumcentroidal(robot, q_est, v_est, self._data_estimate, self.null_basis,
                                             self.freeze_floor)
                if s.navigation.keep_out is not None:   # the estimate's data.oMi is at q_est here
                    nav_record = {**nav_record, **s.navigation.keep_out_step(k, spec.keep_out.every,
                                                                               self._data_estimate)}
        ref = guidance.update(t, p_c, dt)
        if sim.termination == "orbit_complete" and ref.complete:
            return None
        decision = controller.decide(dyn_flown, ref, p_c, v_c, noise.force_offset, wheels)  # actuation noise after saturation
        ctrl = decision.ctrl
        red = ctrl.reduced
        if s.navigation is not None:
            s.navigation.command(decision.f_c_W)   # the relative filter's input over this period
        dt_mu = dt * decision.mu_max
        if dt_mu > self._stability_limit and not self.warned:
            warnings.warn(stability_warning_text(damping_law, spec.controller.damping, decision.mu_max, dt, t),
                          StabilityWarning, stacklevel=3)   # the caller of simulate
            self.warned = True
        step = plant.advance(q, v, dyn, decision, dt)   # a PlantRecord, whatever the plant
        tau_held, F_applied = step.tau_applied, step.F_applied
        # The controller's period checked its own outputs (decision.sound: the law's force and
        # wrench, this period's command); what the plant applied is checked here (the held
        # command, or the seed's plant's own wrench). The full check, which names the field,
        # runs only when one of them is out of bounds.
        if not (decision.sound and within(step.q, ABSURD) and within(step.v, ABSURD)
                and within(F_applied, ABSURD) and within(tau_held, ABSURD)):
            command = decision.command
            check_divergence(k, q=step.q, v=step.v, F_breve=ctrl.F_breve, F_applied=F_applied,
                             tau_held=tau_held, f_c=ctrl.f_c_W, F_command=command.F_breve,
                             tau_command=command.tau)
        if step.wheels is None:
            resources.update(tau_held[0:3], tau_held[3:6], dyn.omega_B)
        else:
            self.wheels = step.wheels
            bus = decision.held.bus
            fired, burnt = (0.0, 0.0) if bus is None else (bus.fired_impulse, bus.propellant)
            # the plant's own figures: J Omega / (J Omega_max) is its speed fraction
            diag = step.diagnostics
            axis = controller.allocator.hw.axis_B
            resources.update_fired(tau_held[0:3], fired, burnt, axis @ diag["wheel_momentum"],
                                   diag["wheel_speed_fraction"], diag["thruster_duty"])
        inspection_record = {}
        if coverage is not None:
            if k % insp.mark_every == 0:
                R_cam, p_cam = noise.camera_pose(dyn.oMcam.rotation, dyn.oMcam.translation)
                coverage.mark(camera, R_cam, p_cam)
            inspection_record = {"coverage": coverage.coverage, "coverage_twice": coverage.coverage_twice,
                                 "coverage_visible": coverage.coverage_visible}
        out = {}
        if record:
            p_e = dyn.oMcam.translation
            out = {
                "t": t,
                "q": q,
                "v": v,
                "v_breve": dyn.v_breve,
                "v_c": dyn.v_c,
                "omega_b": dyn.omega_B,
                "p_c": dyn.com,
                "p_cd": ref.p_cd_W,
                "v_cd": ref.v_cd_W,
                "pc_err": _norm(dyn.com - ref.p_cd_W),
                "p_e": p_e,
                "p_ed": ref.p_ed_W,
                "pe_err": _norm(p_e - ref.p_ed_W),
                "v_breve_des": red.v_des,
                "x_tilde": ctrl.x_tilde,
                "z_b_err_deg": ctrl.z_b_err_deg,
                "z_e_err_deg": ctrl.z_e_err_deg,
                "s_min_G": dyn.s_min_G,
                "s_min_J": dyn.s_min_J,
                "gamma": ctrl.gamma,
                "dt_mu_max": dt_mu,
                "f_c": decision.f_c_W,
                "f_c_saturated": ctrl.f_c_saturated,
                "F_breve": ctrl.F_breve,
                "F_applied": F_applied,
                "tau_held": tau_held,
                "thrust_B": tau_held[0:3],
                "wheel_torque_B": tau_held[3:6],
                "joint_torque": tau_held[6:],
                "thrust_saturated": step.thrust_saturated,
                "bus_torque_saturated": step.wheel_saturated,
                "arm_torque_saturated": step.joint_saturated,
                "joint_speed_limited": step.speed_limited,
                # a bus with hardware logs its allocation's own residuals (its diagnostics below,
                # which keep these columns' place)
                **(_RESIDUAL_PLACES if "allocation_force_residual" in step.diagnostics
                   else _clip_residual(decision.held)),
                "plant_substeps": step.substeps,
                "joint_stops": step.limit_stopped,
                **step.diagnostics,   # the plant's own signals (the seed's plant: its reconstruction)
                "progress": ref.progress,
                **inspection_record,
                **self.keep_out_record,
                **resources.record(),
                **guidance.record(),  # the scan aim's swing; nothing for the inward aim
                **nav_record,         # the navigation filters' errors and sigmas (navigation.enabled)
            }
        self.q, self.v = step.q, step.v
        self.k = k + 1
        self._in_step = False
        return out


def simulate(spec, robot, target, sink: Callable[[dict], None] | None = None,
             progress: Callable[[float, float], None] | None = None,
             setup: MissionSetup | None = None, stop: Callable[[], bool] | None = None,
             mission: Mission | None = None) -> MissionOutcome:
    """Run the mission loop of ``spec`` and hand every step's record to ``sink``.

    Args:
        spec: a validated ``MissionSpec``.
        robot: the loaded :class:`~breve.model.RobotModel`.
        target: the inspection target (``bounding_radius``, ``aim_points``).
        sink: called with each step's record (a dict of floats, ints, bools and arrays), after the
            step: the mission's :meth:`Mission.state` is then the next period's (what a
            checkpoint taken inside ``sink`` stores).
        progress: called as ``progress(fraction_done, t)`` about every second of simulated time.
        setup: the result of :func:`prepare` (built here when omitted).
        stop: polled before each step (so between steps, never inside one); when it returns True
            the loop ends with status ``interrupted`` after the last whole step.
        mission: the :class:`Mission` to fly on (a resumed one, restored to its checkpoint);
            built from ``setup`` when omitted.

    Returns:
        :class:`MissionOutcome`. Divergence does not raise: it ends the loop with status
        ``diverged`` and the offending field; nothing non-finite reaches ``sink``.
    """
    dt = spec.controller.dt
    if mission is None:
        mission = Mission(spec, robot, setup or prepare(spec, robot, target))
    n_max = int(math.floor(spec.simulation.duration / dt + 1e-9))
    expected = min(n_max, int(mission.setup.guidance.length / spec.guidance.orbit.cruise_speed / dt) + 1)
    report_every = max(1, int(round(1.0 / dt)))
    interrupted = False
    record = sink is not None
    k = mission.k
    t = k * dt   # the time of the last period begun (a complete run's t_end is its last step's)
    try:
        while mission.k < n_max:
            k = mission.k
            t = k * dt
            if stop is not None and stop():
                interrupted = True
                break
            out = mission.step(record)
            if out is None:   # the orbit is complete
                break
            if record:
                sink(out)
            if progress is not None and k % report_every == 0:
                progress(min(1.0, k / expected), t)
        else:
            k = n_max
    except DivergenceError as exc:
        info = getattr(exc, "info", None)
        if info is not None and info.step < 0:  # raised by a plant, which does not know the step
            info.step = k
        return MissionOutcome("diverged", k, t, info, mission.warned)
    except np.linalg.LinAlgError as exc:
        # A state gone wild can make the model's matrices lose definiteness before any value is
        # absurd (e.g. M_breve at an arm singularity reached by a diverging loop): the run has
        # diverged, and the last published step is the last sound one.
        info = Divergence("model", 0, k, float("nan"), detail=f"linear algebra failed at step {k}: {exc}")
        return MissionOutcome("diverged", k, t, info, mission.warned)
    return MissionOutcome("interrupted" if interrupted else "complete", k, t, None, mission.warned)


def plant_record(spec, plant) -> dict:
    """What the manifest says of the plant: model, backend, integrator, step [s], substeps."""
    from breve.sim.plants import plant_step

    h = plant_step(spec)
    return {"model": plant.name, "backend": plant.backend or None, "integrator": plant.integrator_name or None,
            "dt": h, "substeps": int(round(spec.controller.dt / h))}


def initial_damping(setup: MissionSetup, robot) -> tuple[np.ndarray, np.ndarray]:
    """(M_breve, D_breve) (nb, nb) at the mission's initial state with the law's full gains
    (conditioning ramp at 1): what the manifest's effective damping and ``breve check``'s
    preflight judge the damping law on."""
    dyn = circumcentroidal(robot, setup.q0, setup.v0)
    return dyn.M_breve, setup.controller.law.matrices(dyn.M_breve, dyn.oMcam.rotation)[1]


def controller_record(spec, setup: MissionSetup, robot) -> dict:
    """What the manifest says of the digital controller: period, damping law, delay, and per
    mode of ``M_breve^-1 D_breve`` at the initial state the damping the law flies
    (:func:`breve.control.digital.effective_damping`)."""
    from breve.control.digital import effective_damping

    c = spec.controller
    modes = effective_damping(setup.damping_law, *initial_damping(setup, robot), c.dt)
    out = {"dt": c.dt, "damping": c.damping, "damping_law": setup.damping_law.name, "delay": c.delay,
           "effective_damping": [m.as_dict() for m in modes]}
    rates = setup.controller.law.rates
    if rates is not None:  # controller.gains: auto: the rates asked and flown
        out["gains"] = {"mode": "auto", **rates.record()}
    return out
