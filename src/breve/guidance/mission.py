"""Mission guidance: the CoM on the helix, the bus pointing inward, the camera at the aim point.

Progress law (monotone, look-ahead, startup ramp, speed profile). The reference arc length
``s_d`` advances at

    s_dot = v(s_d) * ramp(t) * clip(1 - max(lag, 0) / lookahead, 0, 1),
    lag = (p_cd - p_c) . t                                                               (1)

so it never moves backwards, slows as the vehicle falls behind and waits at ``lookahead`` metres
of lag; ``ramp`` is the C1 smoothstep ``3 x^2 - 2 x^3`` of ``t / ramp_time``. The CoM reference
carries the centripetal feed-forward ``a_cd = s_ddot t + s_dot^2 p_ss``.

Speed profile ``v(s)`` (``guidance.orbit.max_acceleration`` = a, null: ``v = v_cruise``). Near
the poles the helix turns tightly (curvature up to ``sqrt(16 N^2 + 1) / R``, 7.1 1/m on the
reference orbit against 0.35 at the equator), so at cruise the centripetal force ``m v^2 kappa`` (1.1 N there)
would be thrust applied at the bus, off the system CoM, whose moment the reaction wheels must
cancel: on the reference mission it passed the 0.05 N m wheel limit in the last seconds and the
bus tumbled. The profile is the largest speed with ``v^2 kappa <= a`` and ``|dv/dt| <= a``,
ending at rest:

    v_cap = min(v_cruise, sqrt(a / kappa)),  forward  v_(i+1) <= sqrt(v_i^2 + 2 a ds),
                                              backward v_i <= sqrt(v_(i+1)^2 + 2 a ds),  v_end = 0

(the classic two-pass time-optimal profile on the arc-length table), floored at 1 mm/s so that
the reference reaches the end in finite time. Its along-path term enters the feed-forward:
``s_ddot = v'(s) s_dot^2 / v + v ramp' f``.

Camera reference. The optical axis is the bus reference's inward axis ``z_bd`` and the camera
sits at the standoff along it, ``p_ed - p_cd = r_cam z_ed``, ``R_ed = R_bd``; the aim point is
where that axis meets the target (:meth:`~breve.inspection.MeshTarget.aim_points`), which names
what the camera looks at and never turns it: on real models an axis bent toward the surface
jumped at gaps and thin panels and flipped the bus. With the bus frame field ``R_bd(s)`` the
analytic twist feed-forward is

    nu_e+_des = [r_cam omega_ed_W x z_ed ;  omega_ed_W],  omega_ed_W = R_bd w_b(s) s_dot        (2)

where ``w_b`` is the field's rate per unit arc length (see :mod:`breve.guidance.frames`).

That is ``guidance.camera.aim: inward`` (the default). With ``aim: scan`` the bus reference is the
same and the camera axis is swung off the bus's inward axis, within a cone, toward the surface not
yet seen (:mod:`breve.guidance.scan`); the planner needs the mission's coverage map, handed over
by :meth:`MissionGuidance.attach_coverage`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from breve._arrays import kernel_floats
from breve._kept import Kept
from breve.guidance import _kernel
from breve.guidance.frames import RotationField, inward_frames
from breve.guidance.helix import Helix
from breve.guidance.scan import AimSlew, ScanPlanner, swing_rate, swing_rotation


@dataclass(slots=True)
class Reference:
    """Desired state at one control step (read-only by convention; see
    :class:`~breve.dynamics.Circumcentroidal` on why the step's records are not ``frozen``).

    Attributes:
        t: time [s].
        s, s_dot: reference arc length [m] and its rate [m/s].
        progress: s / path length, in [0, 1].
        complete: True once the reference reached the end of the path.
        p_cd_W, v_cd_W, a_cd_W: (3,) CoM position [m], velocity [m/s], acceleration [m/s^2].
        R_W_bd: (3, 3) desired bus attitude (world from desired bus).
        omega_bd_D: (3,) desired bus rate in the desired bus frame [rad/s].
        R_W_ed: (3, 3) desired camera attitude.
        omega_ed_W: (3,) desired camera rate, world axes [rad/s].
        p_ed_W: (3,) desired camera position [m].
        nu_e_plus_des: (6,) desired CoM-relative camera twist [m/s, rad/s] (LOCAL_WORLD_ALIGNED).
        aim_W: (3,) aim point on the target surface [m].
    """

    t: float
    s: float
    s_dot: float
    progress: float
    complete: bool
    p_cd_W: np.ndarray
    v_cd_W: np.ndarray
    a_cd_W: np.ndarray
    R_W_bd: np.ndarray
    omega_bd_D: np.ndarray
    R_W_ed: np.ndarray
    omega_ed_W: np.ndarray
    p_ed_W: np.ndarray
    nu_e_plus_des: np.ndarray
    aim_W: np.ndarray


#: (3 x^2 - 2 x^3, its derivative), x clamped to [0, 1]: the startup ramp (compiled).
smoothstep = _kernel.smoothstep


#: The path tables of the last few (target, orbit, samples) this process flew, read-only: a
#: campaign's cases mostly share one path, whose tables take ~0.2 s to build at 20001 samples.
_PATHS: Kept[tuple] = Kept(4)


def path_tables(target, orbit, samples: int) -> tuple:
    """``(helix, bus_field, aim_table_W, v_table, aim_gap)`` of a mission: the helix of ``orbit``
    around ``target``, the bus frame field along it (the inward aim's camera frame too), the aim
    points on the target, the speed profile and each path point's distance to its aim point [m]
    (what the preflight's camera reach reads, :func:`breve.sim.preflight.camera_nearest_approach`). Built once per ``(target.fingerprint(), orbit, samples)`` in a
    process (targets without ``fingerprint`` are never reused); the arrays are read-only.
    """
    fingerprint = getattr(target, "fingerprint", None)
    key = None if fingerprint is None else (fingerprint(), orbit.model_dump_json(), int(samples))
    return _PATHS.get(key, lambda: _build_path_tables(target, orbit, samples))


def _build_path_tables(target, orbit, samples: int) -> tuple:
    helix = Helix(target.bounding_radius + orbit.clearance, orbit.revolutions, orbit.tilt, samples)
    pts = helix.points_W
    bus_field = RotationField(helix.s_table, inward_frames(pts, helix.at(0.0).t_W))
    # The camera looks along the bus's inward axis, so its frame field is the bus's; the aim
    # points lie on that axis: they name what it looks at and how far, never turn it.
    aim_table_W = target.aim_points(pts)
    v_table = speed_profile(helix.s_table, helix.curvature_table(), orbit.cruise_speed, orbit.max_acceleration)
    aim_gap = np.linalg.norm(aim_table_W - pts, axis=1)
    for a in (helix.u_table, helix.s_table, helix.du_ds, helix.points_W, helix.R_scaled, helix.R_tilt,
              bus_field.s, bus_field.R, bus_field.w, bus_field.ds, aim_table_W, v_table, aim_gap):
        a.flags.writeable = False
    return helix, bus_field, aim_table_W, v_table, aim_gap


class MissionGuidance:
    """Stateful guidance of one mission (deterministic: no randomness, no wall clock).

    Args:
        target: object with ``bounding_radius`` and ``aim_points(points_W)``.
        spec: the mission's ``GuidanceSpec``.
        samples: resolution of the path tables.
    """

    def __init__(self, target, spec, samples: int = 20001):
        self.spec = spec
        self.helix, self.bus_field, self.aim_table_W, self.v_table, self.aim_gap = path_tables(
            target, spec.orbit, samples)
        self.r_cam = spec.camera.standoff
        self.s_d = 0.0
        self.scan = None      # ScanPlanner once attach_coverage is called (aim: scan)
        self.slew = None
        if spec.camera.aim == "scan":
            o = spec.camera.scan
            self.slew = AimSlew(math.radians(o.cone_deg), math.radians(o.max_rate_deg), math.radians(o.max_accel_deg))
            self._goal = np.zeros(2)
            self._goal_aim_W = None
            self._step = 0

    def attach_coverage(self, coverage, camera, target) -> None:
        """Give the scan aim its coverage map (read: ``coverage.counts``), camera and target.

        Args:
            coverage: the mission's :class:`~breve.inspection.CoverageMap` (marked by the loop).
            camera: the inspection :class:`~breve.inspection.PinholeCamera`.
            target: the inspection target (its Embree caster scores the candidates).
        """
        if self.slew is None:
            raise ValueError("attach_coverage: guidance.camera.aim is 'inward'; only the scan aim uses coverage")
        self.scan = ScanPlanner(target, camera, self.spec.camera.scan)
        self.coverage = coverage

    def __deepcopy__(self, memo: dict) -> MissionGuidance:
        """A copy that shares this one's path tables (read-only, kept per process: see
        :func:`path_tables`): copied, they would be writable arrays, a type of their own to the
        compiled guidance, and a diagnostic's replay on a copy would compile it again."""
        for table in (self.helix, self.bus_field):
            for a in vars(table).values():
                if isinstance(a, np.ndarray) and not a.flags.writeable:
                    memo[id(a)] = a
        for a in (self.aim_table_W, self.v_table, self.aim_gap):
            if not a.flags.writeable:
                memo[id(a)] = a
        new = object.__new__(type(self))
        memo[id(self)] = new
        for name, value in vars(self).items():
            setattr(new, name, copy.deepcopy(value, memo))
        return new

    def carried_state(self) -> dict:
        """What guidance carries to the next period, deep-copied (the mission state's ``guidance``
        part): the reference's progress ``s_d``; under the scan aim the re-plan step, the goal, the
        swing last referenced, the slew and the planner's last scores."""
        out = {"s_d": self.s_d}
        if self.slew is not None:
            out.update({name: copy.deepcopy(getattr(self, name, None))
                        for name in ("_step", "_goal", "_goal_aim_W", "_ref_theta", "_ref_theta_dot")})
            out["slew"] = self.slew.carried_state()
            out["scan"] = None if self.scan is None else self.scan.carried_state()
        return out

    def load_carried_state(self, state: dict) -> None:
        """Put back (copies of) what :meth:`carried_state` took."""
        if ("slew" in state) != (self.slew is not None):
            raise ValueError("the guidance state and the guidance disagree on the camera aim")
        self.s_d = state["s_d"]
        if self.slew is not None:
            for name in ("_step", "_goal", "_goal_aim_W", "_ref_theta", "_ref_theta_dot"):
                setattr(self, name, copy.deepcopy(state[name]))
            self.slew.load_carried_state(state["slew"])
            if state["scan"] is not None:
                self.scan.load_carried_state(state["scan"])

    def record(self) -> dict:
        """Extra run-log fields of the step just referenced (empty for the inward aim): the scan
        swing ``aim_swing`` (2,) [rad], its rate ``aim_swing_rate`` (2,) [rad/s] and goal (2,) [rad]."""
        if self.slew is None:
            return {}
        return {"aim_swing": self._ref_theta, "aim_swing_rate": self._ref_theta_dot, "aim_goal": self._goal.copy()}

    def speed(self, s: float) -> tuple[float, float]:
        """(v(s) [m/s], dv/ds [1/s]) of the speed profile (linear between table nodes)."""
        return _kernel.speed(float(s), self.helix.s_table, self.v_table)

    @property
    def length(self) -> float:
        """Path length [m]."""
        return self.helix.length

    def start(self) -> Reference:
        """The reference at t = 0 (where the mission places the robot at rest; scan aim: on the
        bus's inward axis)."""
        ref = self.reference_at(0.0, 0.0, 0.0, 0.0)
        return ref if self.slew is None else self._swung(ref, np.zeros(2), np.zeros(2), ref.aim_W)

    def update(self, t: float, p_c_W: np.ndarray, dt: float) -> Reference:
        """Reference for the step at time ``t`` given the CoM position; then advance ``s_d``.

        Args:
            t: time [s].
            p_c_W: (3,) achieved CoM position [m].
            dt: control step [s].
        """
        h, bf = self.helix, self.bus_field
        s_dot, s_ddot, terms = _kernel.update(
            float(t), kernel_floats(p_c_W), self.s_d, self.spec.startup.ramp_time, self.spec.lookahead,
            self.r_cam, h.s_table, h.u_table, h.du_ds, h.R_scaled, h.revolutions, h.length, self.v_table,
            bf.R, bf.w, bf.ds)
        ref = self._reference(t, self.s_d, s_dot, terms)
        if self.slew is not None:
            ref = self._scan_step(ref, s_dot, dt)
        self.s_d = min(self.s_d + s_dot * dt, self.length)
        return ref

    def _scan_step(self, ref: Reference, s_dot: float, dt: float) -> Reference:
        """Scan aim: re-plan if due, swing the camera reference, then advance the slew."""
        if self.scan is None:
            raise ValueError("guidance.camera.aim is 'scan' but no coverage map was attached (attach_coverage)")
        o = self.spec.camera.scan
        every = max(1, int(round(o.replan_period / dt)))
        if self._step % every == 0:
            s_h = min(ref.s + s_dot * o.horizon, self.length)   # the planned pose: horizon ahead
            planned = self.reference_at(ref.t + o.horizon, s_h, s_dot, 0.0)
            self._goal = self.scan.plan(planned.p_cd_W, planned.R_W_bd, self.r_cam, self.coverage.counts)
            self._goal_aim_W = self._aim_point(planned.p_cd_W, planned.R_W_bd, self._goal)
        self._step += 1
        theta, theta_dot = self.slew.theta.copy(), self.slew.theta_dot.copy()
        self._ref_theta, self._ref_theta_dot = theta, theta_dot
        out = self._swung(ref, theta, theta_dot, self._goal_aim_W)
        self.slew.advance(self._goal, dt)
        return out

    def _aim_point(self, p_cd_W: np.ndarray, R_W_bd: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """(3,) where the axis of the swing ``theta`` from the planned pose meets the target [m]
        (the axis's far point when it misses)."""
        z = R_W_bd @ swing_rotation(theta)[:, 2]
        p = p_cd_W + self.r_cam * z
        tri, t = self.scan.target.ray_caster.first_hit(p, z[None, :])
        return p + (float(t[0]) if tri[0] >= 0 else self.scan.camera.far) * z

    def _swung(self, ref: Reference, theta: np.ndarray, theta_dot: np.ndarray, aim_W) -> Reference:
        """``ref`` with its camera turned by the swing (eqs. 1-2 of :mod:`breve.guidance.scan`)."""
        R_bd = ref.R_W_bd
        R_ed = R_bd @ swing_rotation(theta)
        omega_ed_W = R_bd @ (ref.omega_bd_D + swing_rate(theta, theta_dot))
        p_ed, nu = _kernel.camera_reference(self.r_cam, ref.p_cd_W, R_ed, omega_ed_W)
        return dataclasses.replace(ref, R_W_ed=R_ed, omega_ed_W=omega_ed_W, p_ed_W=p_ed,
                                   nu_e_plus_des=nu, aim_W=ref.aim_W if aim_W is None else aim_W)

    def reference_at(self, t: float, s: float, s_dot: float, s_ddot: float) -> Reference:
        """The reference at arc length ``s`` [m] moving at ``s_dot`` [m/s], ``s_ddot`` [m/s^2]
        (pure: does not advance the progress law; compiled: :func:`breve.guidance._kernel.reference`)."""
        h, bf = self.helix, self.bus_field
        terms = _kernel.reference(float(s), float(s_dot), float(s_ddot), self.r_cam, h.s_table, h.u_table, h.du_ds,
                                  h.R_scaled, h.revolutions, h.length, bf.R, bf.w, bf.ds)
        return self._reference(t, s, s_dot, terms)

    def _reference(self, t: float, s: float, s_dot: float, terms: tuple) -> Reference:
        """A :class:`Reference` from the kernel's terms (see :func:`breve.guidance._kernel.reference`)."""
        i, p_cd, v_cd, a_cd, R_bd, omega_bd, R_ed, omega_ed, p_ed, nu = terms
        # Positional, in field order: t, s, s_dot, progress, complete, p_cd_W, v_cd_W, a_cd_W,
        # R_W_bd, omega_bd_D, R_W_ed, omega_ed_W, p_ed_W, nu_e_plus_des, aim_W (the nearest
        # sample at or below s).
        return Reference(t, s, s_dot, s / self.length, s >= self.length, p_cd, v_cd, a_cd, R_bd, omega_bd, R_ed,
                         omega_ed, p_ed, nu, self.aim_table_W[i])


#: Floor of the speed profile [m/s]: a profile ending exactly at rest would approach the path's
#: end geometrically and never reach it.
MIN_SPEED = 1e-3


def speed_profile(s: np.ndarray, kappa: np.ndarray, v_cruise: float, a_max: float | None) -> np.ndarray:
    """The reference speed at each arc-length node (see the module docstring).

    Args:
        s: (N,) arc lengths [m]; kappa: (N,) curvature [1/m]; v_cruise: [m/s];
        a_max: centripetal and along-path acceleration bound [m/s^2], or None for cruise.
    """
    if a_max is None:
        return np.full(len(s), float(v_cruise))
    cap = np.minimum(v_cruise, np.sqrt(a_max / np.maximum(kappa, 1e-12))).tolist()
    ds = np.diff(s).tolist()
    v = list(cap)
    for i in range(len(v) - 1):  # forward: accelerate no faster than a_max
        v[i + 1] = min(v[i + 1], math.sqrt(v[i] * v[i] + 2.0 * a_max * ds[i]))
    v[-1] = 0.0
    for i in range(len(v) - 2, -1, -1):  # backward: brake no harder than a_max, to rest at the end
        v[i] = min(v[i], math.sqrt(v[i + 1] * v[i + 1] + 2.0 * a_max * ds[i]))
    return np.maximum(np.asarray(v), MIN_SPEED)

