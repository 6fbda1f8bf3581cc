"""The closed-loop period map, measured on the code that flies.

One control period of a mission maps the loop's state at its start to the state at the start of
the next: the digital controller's period (:meth:`breve.control.DigitalController.decide`, with
what it carries from period to period) and the plant's advance over the command it holds
(``plant.advance``), with the guidance reference frozen at one instant. The state is

    x = (q, v, v_des_prev, integral, held)                                               (1)

``q`` (nq,) the configuration (a point of the robot's Lie group; perturbed in its tangent space,
nv coordinates, by ``pin.integrate`` and read back by ``pin.difference``), ``v`` (nv,) the
velocity, ``v_des_prev`` (nb,) the law's last desired reduced velocity (its feed-forward
differentiates it), ``integral`` (3,) the camera position integral (only when
``controller.ee.integral.enabled``), ``held`` (nv,) the command waiting under a one-period
``controller.delay`` (only then). The Jacobian

    A = d x_(k+1) / d x_k                                                                  (2)

is taken by central finite differences of the real period (every evaluation restarts from the
same carried state: the map is a pure function of ``x``), and its eigenvalues are the loop's
multipliers: the loop is stable near that state when its spectral radius is below 1. On the law's
own linear model the closed forms hold (``tests/test_period_map.py``): with the stiffness off,
the velocity modes give ``1 - dt mu`` (explicit), ``1 / (1 + dt mu)`` (implicit),
``(1 - dt mu / 2)^2`` (two explicit substeps) and, under a one-period delay, the roots of
``z^2 - z + dt mu``; the positions, which nothing pulls back, stay at 1.

Step size. A perturbation ``h`` [rad, m, m/s, ...] per coordinate, the same for all (the
coordinates are of order one on the robots breve ships): the truncation error of a central
difference is ``O(h^2)`` and the rounding error ``O(eps / h)``; at :data:`STEP` = 1e-6 the map of
the reference mission changes by 3e-10 of its largest entry when ``h`` is halved, and the closed
forms above hold to 7e-11 (``tests/test_period_map.py``). Cost: ``2 dim(x)`` control periods
(66 for the 6-joint arm without a delay, 33 coordinates: 0.12 s).

Two maps. :class:`PeriodMap` steps the controller and the plant alone, with the reference frozen
at one instant: what ``breve check``, the path maps and the doctor's operating points take, where
there is no flight yet or the state is a constructed one. :class:`MissionPeriodMap` steps the
whole mission (:meth:`breve.sim.loop.Mission.step_from`) from one of its
:class:`~breve.sim.state.MissionState`: the map of the loop exactly as it flew there
(:func:`breve.diagnostics.flown_maps.flown_period_maps`, ``breve stability RUN_DIR``).
"""

from __future__ import annotations

import copy
import dataclasses
import warnings
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from breve.dynamics import circumcentroidal

#: Central-difference step (module docstring).
STEP = 1e-6
#: How far past 1 a spectral radius may read and still be a mode nothing pulls back (a position
#: without stiffness: multiplier exactly 1, which the differences give to about 1e-10) rather than
#: a growing one.
MARGINAL = 1e-7


def unstable(radius: float) -> bool:
    """A spectral radius of a growing mode: past 1 by more than :data:`MARGINAL`."""
    return radius > 1.0 + MARGINAL


def verdict(radius: float) -> str:
    """``"stable"``, ``"marginal"`` (a multiplier on the unit circle within :data:`MARGINAL`:
    a mode nothing pulls back) or ``"UNSTABLE"``."""
    return "UNSTABLE" if unstable(radius) else ("marginal" if radius >= 1.0 - MARGINAL else "stable")
#: The circumcentroidal tasks: rows of ``y = Gamma v`` (the null space's rows follow, n = 7).
TASKS = {"CoM": (0, 3), "bus attitude": (3, 6), "camera position": (6, 9), "camera rotation": (9, 12)}


@dataclass(frozen=True)
class LoopState:
    """The loop's state at the start of a period, eq. (1) (``integral``/``held`` None when absent)."""

    q: np.ndarray
    v: np.ndarray
    v_des_prev: np.ndarray
    integral: np.ndarray | None
    held: np.ndarray | None


@dataclass(frozen=True)
class PeriodMapResult:
    """The period map at one state.

    Attributes:
        A: (d, d) Jacobian of eq. (2), in the coordinates of :attr:`blocks`.
        blocks: ``(name, slice)`` of each part of the state in ``A``'s rows and columns.
        eigenvalues: (d,) complex, largest modulus first; eigenvectors: (d, d) their columns.
        radius: the spectral radius, ``max |eigenvalues|``.
        dt: the control period [s]; step: the finite-difference step used.
        outside_limits: arm joints (0-based) at or past a position limit at the state: there the
            plant's joint stops act and the map is not smooth (a perturbation that crosses a stop
            reads as an enormous multiplier), so its eigenvalues say nothing of the loop.
        Gamma: (nv, nv) the circumcentroidal map ``y = Gamma v`` at the state (``y`` = [v_c_W,
            omega_B, nu_e+, null]), which :meth:`tasks` reads eigenvectors through.
    """

    A: np.ndarray
    blocks: tuple[tuple[str, slice], ...]
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    radius: float
    dt: float
    step: float
    outside_limits: tuple[int, ...] = ()
    Gamma: np.ndarray | None = None

    def block(self, name: str) -> slice:
        return dict(self.blocks)[name]

    def tasks(self, i: int) -> dict[str, float]:
        """Eigenvector ``i``'s share in each circumcentroidal task (fractions summing to 1): its
        configuration and velocity parts mapped by ``Gamma`` (a tangent displacement is a velocity
        times a time) onto the CoM, the bus attitude, the camera position, the camera rotation and,
        for a redundant arm, the null space. A mode of the last desired velocity or the held command
        alone (no configuration or velocity part) has no task: an empty dict."""
        vec = self.eigenvectors[:, i]
        energy = np.zeros(self.Gamma.shape[0])
        for name in ("q", "v"):
            energy += np.abs(self.Gamma @ vec[self.block(name)]) ** 2
        total = float(energy.sum())
        if total <= 1e-24 * max(float(np.linalg.norm(vec)) ** 2, 1e-300):
            return {}
        out = {name: float(energy[a:b].sum()) / total for name, (a, b) in TASKS.items() if a < len(energy)}
        if len(energy) > 12:
            out["null space"] = float(energy[12:].sum()) / total
        return out

    def task(self, i: int) -> str:
        """The task holding most of eigenvector ``i`` (``"-"`` when it has none)."""
        shares = self.tasks(i)
        return max(shares, key=shares.get) if shares else "-"

    def record(self) -> dict:
        """What a run's ``summary.json`` says of it (``period_map``)."""
        z = self.eigenvalues[0]
        return {"at": "start", "radius": self.radius, "largest": [float(z.real), float(z.imag)],
                "task": self.task(0), "task_shares": self.tasks(0), "outside_limits": list(self.outside_limits),
                "dt": self.dt, "step": self.step, "dimension": int(self.A.shape[0])}


class PeriodMap:
    """The period map of a prepared mission (``breve.sim.loop.prepare``) at a frozen reference.

    Args:
        setup: the mission's ``MissionSetup`` (its controller and plant are the ones evaluated;
            the controller's carried state is restored after each evaluation).
        robot: the mission's robot.
        ref: the guidance :class:`~breve.guidance.mission.Reference` held for every evaluation.
        freeze_floor: as the loop's ``controller.arm.null_space.freeze_floor``.
    """

    def __init__(self, setup, robot, ref, freeze_floor: float = 0.0):
        self.setup, self.robot, self.ref = setup, robot, ref
        self.controller, self.plant = setup.controller, setup.plant
        self.dt = self.controller.dt
        self.data = robot.create_data()
        self.freeze_floor = freeze_floor
        spec = self.controller.spec
        self.has_integral = bool(spec.ee.integral.enabled)
        self.has_delay = bool(self.controller.delay)

    def state(self, q: np.ndarray, v: np.ndarray) -> LoopState:
        """The loop's state at ``(q, v)`` with the controller's carried state as it is now."""
        law = self.controller.law
        prev, has_prev, integral = law.carried()
        return LoopState(np.asarray(q, dtype=float).copy(), np.asarray(v, dtype=float).copy(),
                         np.asarray(prev, dtype=float).copy(),
                         np.asarray(integral, dtype=float).copy() if self.has_integral else None,
                         np.asarray(self.controller.held_next.tau, dtype=float).copy() if self.has_delay else None)

    def step(self, x: LoopState) -> LoopState:
        """One control period from ``x`` (eq. 1): the state at the start of the next."""
        controller, law = self.controller, self.controller.law
        # every evaluation restarts from the same carried state (the parts' own, as a mission
        # state holds it: breve.sim.state); on a bus with hardware the wheels' momenta are held at
        # their state (a parameter of the map, not a coordinate: the dump moves them at
        # bus.momentum.gain, a multiplier of 1 - gain dt), and the thrusters fire their mean
        # thrusts unmodulated.
        saved = controller.carried_state()
        bus = getattr(self.plant, "bus", None)
        plant_saved = self.plant.carried_state() if hasattr(self.plant, "carried_state") else None
        smooth = nullcontext() if controller.allocator is None else controller.allocator.smooth()
        try:
            law.carry(x.v_des_prev.copy(), x.integral.copy() if x.integral is not None else law.carried()[2].copy())
            if x.held is not None:
                controller.held_next = dataclasses.replace(controller.held_next, tau=x.held.copy())
            dyn = circumcentroidal(self.robot, x.q, x.v, self.data, None, self.freeze_floor)
            with smooth:
                if bus is None:
                    decision = controller.decide(dyn, self.ref, dyn.com, dyn.v_c)
                else:
                    decision = controller.decide(dyn, self.ref, dyn.com, dyn.v_c, wheels=bus.h)
            nxt = self.plant.advance(x.q, x.v, dyn, decision, self.dt)
            prev, _, integral = law.carried()
            return LoopState(np.asarray(nxt.q, dtype=float), np.asarray(nxt.v, dtype=float),
                             np.asarray(prev, dtype=float).copy(),
                             np.asarray(integral, dtype=float).copy() if x.integral is not None else None,
                             np.asarray(controller.held_next.tau, dtype=float).copy() if x.held is not None else None)
        finally:
            controller.load_carried_state(saved)
            if plant_saved is not None:
                self.plant.load_carried_state(plant_saved)

    def _blocks(self, x: LoopState) -> tuple[tuple[str, slice], ...]:
        nv = self.robot.nv
        sizes = [("q", nv), ("v", nv), ("v_des_prev", len(x.v_des_prev))]
        if x.integral is not None:
            sizes.append(("integral", 3))
        if x.held is not None:
            sizes.append(("held", nv))
        out, start = [], 0
        for name, n in sizes:
            out.append((name, slice(start, start + n)))
            start += n
        return tuple(out)

    def _displaced(self, x: LoopState, blocks, j: int, h: float) -> LoopState:
        name, sl = next((n, s) for n, s in blocks if s.start <= j < s.stop)
        i = j - sl.start
        if name == "q":
            dq = np.zeros(self.robot.nv)
            dq[i] = h
            return dataclasses.replace(x, q=pin.integrate(self.robot.model, x.q, dq))
        arr = getattr(x, name).copy()
        arr[i] += h
        return dataclasses.replace(x, **{name: arr})

    def _coordinates(self, y: LoopState, base: LoopState) -> np.ndarray:
        """``y`` relative to ``base`` as one vector in the map's coordinates (q by ``pin.difference``)."""
        parts = [pin.difference(self.robot.model, base.q, y.q), y.v - base.v, y.v_des_prev - base.v_des_prev]
        if y.integral is not None:
            parts.append(y.integral - base.integral)
        if y.held is not None:
            parts.append(y.held - base.held)
        return np.concatenate(parts)

    def at(self, x: LoopState, step: float = STEP) -> PeriodMapResult:
        """The Jacobian of eq. (2) at ``x`` by central differences of :meth:`step`."""
        blocks = self._blocks(x)
        d = blocks[-1][1].stop
        base = self.step(x)
        A = np.empty((d, d))
        for j in range(d):
            plus = self._coordinates(self.step(self._displaced(x, blocks, j, step)), base)
            minus = self._coordinates(self.step(self._displaced(x, blocks, j, -step)), base)
            A[:, j] = (plus - minus) / (2.0 * step)
        if not np.isfinite(A).all():
            raise FloatingPointError("the period map is not finite at this state: one period from it overflows "
                                     f"(control period {self.dt:g} s)")
        w, V = np.linalg.eig(A)
        order = np.argsort(-np.abs(w), kind="stable")
        w, V = w[order], V[:, order]
        arm = x.q[7:]
        outside = tuple(int(i) for i in np.flatnonzero((arm <= self.robot.lower_limit) | (arm >= self.robot.upper_limit)))
        Gamma = circumcentroidal(self.robot, x.q, x.v, self.data, None, self.freeze_floor).Gamma
        return PeriodMapResult(A, blocks, w, V, float(np.abs(w).max()), self.dt, step, outside, np.array(Gamma))


class MissionPeriodMap(PeriodMap):
    """The period map of a mission in flight, at one of its states: every evaluation is the
    mission's own step (:meth:`breve.sim.loop.Mission.step_from`) from the
    :class:`~breve.sim.state.MissionState` with the coordinates of eq. (1) displaced.

    Unlike :class:`PeriodMap` nothing is frozen or reconstructed: guidance updates from the
    displaced CoM as it does in flight (its progress law reads it), the scan aim swings, the
    camera integral, the command under a delay and every part's carried state are the mission's
    own, and what the coordinates do not hold (the wheels' momenta, the modulation's remainder,
    the noise generator, coverage) is restored at the state's value for every evaluation, so the
    map is a pure function of the coordinates. As in :class:`PeriodMap`, the thrusters fire their
    mean thrusts unmodulated (the on/off decisions have no derivative). A state before the first
    period has no previous desired velocity; it is taken as zero, as :func:`start_period_map`
    does.

    Args:
        mission: the :class:`~breve.sim.loop.Mission` (its parts are stepped; it is put back at
            ``state`` when the map has been taken).
        state: the state to take the map at (default: the mission's state now).
    """

    def __init__(self, mission, state=None):
        super().__init__(mission.setup, mission.robot, ref=None, freeze_floor=mission.freeze_floor)
        self.mission = mission
        self.base = mission.state() if state is None else state
        self.mission.restore(self.base)
        self._nb = 9 + self.controller.law.n_null

    def state_of(self, ms) -> LoopState:
        """The coordinates of eq. (1) of a mission state."""
        ctrl = ms.parts["controller"]
        law = ctrl["law"]
        prev = law["_v_des_prev"]
        return LoopState(ms.q.copy(), ms.v.copy(), np.zeros(self._nb) if prev is None else np.array(prev, dtype=float),
                         np.array(law["_integral"], dtype=float) if self.has_integral else None,
                         np.array(ctrl["pending"].tau, dtype=float) if self.has_delay else None)

    def _placed(self, x: LoopState):
        """The base mission state with its coordinates set to ``x``."""
        ms = copy.deepcopy(self.base)
        ms.q, ms.v = x.q.copy(), x.v.copy()
        ctrl = ms.parts["controller"]
        ctrl["law"]["_v_des_prev"] = x.v_des_prev.copy()
        if x.integral is not None:
            ctrl["law"]["_integral"] = x.integral.copy()
        if x.held is not None:
            ctrl["pending"] = dataclasses.replace(ctrl["pending"], tau=x.held.copy())
        return ms

    def step(self, x: LoopState) -> LoopState:
        """One period of the mission from the base state with coordinates ``x``."""
        allocator = self.controller.allocator
        smooth = nullcontext() if allocator is None else allocator.smooth()
        try:
            with smooth, warnings.catch_warnings():
                warnings.simplefilter("ignore")   # a perturbed period's stability warning is not the mission's
                nxt, record = self.mission.step_from(self._placed(x), record=False)
        finally:
            self.mission.restore(self.base)
        if record is None:
            raise ValueError(f"the mission's orbit is complete at step {self.base.step}: there is no period to map")
        return self.state_of(nxt)

    def take(self, step: float = STEP) -> PeriodMapResult:
        """The map at the base state (:meth:`PeriodMap.at`)."""
        return self.at(self.state_of(self.base), step)


def start_period_map(spec, setup, robot) -> PeriodMapResult | None:
    """The period map at the mission's initial state: the robot at rest on the reference's start,
    the reference frozen there, nothing carried yet (no previous desired velocity, a zero integral
    and held command), whatever the controller holds now (so it may be taken after a run). None on
    the reduced plant, whose advance carries a state of its own (its held rates) that the map does
    not perturb."""
    if setup.plant.name == "reduced":
        return None
    pm = PeriodMap(setup, robot, setup.guidance.start(), spec.controller.arm.null_space.freeze_floor)
    nb = 9 + pm.controller.law.n_null
    x = LoopState(np.array(setup.q0, dtype=float), np.array(setup.v0, dtype=float), np.zeros(nb),
                  np.zeros(3) if pm.has_integral else None, np.zeros(robot.nv) if pm.has_delay else None)
    return pm.at(x)


#: Points along the planned path at which ``breve check`` takes the map (:func:`path_period_maps`).
PATH_POINTS = 24


@dataclass(frozen=True)
class PathPeriodMaps:
    """The period map at points along the planned path (:func:`path_period_maps`).

    Attributes:
        s: (K,) arc lengths [m] of the points; fraction: (K,) as fractions of the path.
        radius: (K,) spectral radius at each; task: (K,) the largest multiplier's task at each.
        worst: index of the largest radius; outside_limits: indices of points whose state has a
            joint at or past a stop (their maps are not meaningful; excluded from ``worst``).
    """

    s: np.ndarray
    fraction: np.ndarray
    radius: np.ndarray
    task: tuple[str, ...]
    worst: int
    outside_limits: tuple[int, ...]

    def record(self) -> dict:
        return {"points": len(self.s), "fraction": self.fraction.tolist(), "radius": self.radius.tolist(),
                "task": list(self.task), "worst": self.worst, "outside_limits": list(self.outside_limits)}

    def line(self) -> str:
        """One line for ``breve check``."""
        i = self.worst
        r = float(self.radius[i])
        verdict = {"stable": "stable along the path", "UNSTABLE": "the loop as flown is UNSTABLE there",
                   "marginal": "marginally stable along the path (a mode nothing pulls back)"}[globals()["verdict"](r)]
        skipped = (f"; {len(self.outside_limits)} points with a joint on a stop not measured" if self.outside_limits
                   else "")
        return (f"closed-loop period map along the planned path ({len(self.s)} points, the robot on its moving "
                f"reference): largest spectral radius {r:.5g} at {100 * self.fraction[i]:.0f} % of the path "
                f"({self.task[i]}); {verdict}{skipped}")


def path_period_maps(spec, setup, robot, points: int = PATH_POINTS) -> PathPeriodMaps | None:
    """The period map at ``points`` evenly spaced arc lengths of the planned path, each with the
    robot on the reference there and moving with it: the arm angles by the start's inverse
    kinematics (seeded by the previous point's), the velocity ``v = Gamma^-1 y_ref`` with
    ``y_ref = [v_cd, omega_bd, nu_e+_des]`` at the speed profile's rate, the law's last desired
    velocity its own at that state (one period evaluated first), the reference frozen. None on the
    reduced plant (:func:`start_period_map`)."""
    from breve.errors import SpecError
    from breve.sim.initial import initial_state

    if setup.plant.name == "reduced":
        return None
    g = setup.guidance
    freeze = spec.controller.arm.null_space.freeze_floor
    theta = np.array(setup.q0[7:])
    rows = []
    for s in np.linspace(0.0, g.length, points):
        v_s, _ = g.speed(s)
        ref = g.reference_at(0.0, float(s), float(v_s), 0.0)
        try:
            q, _ = initial_state(robot, ref, spec.guidance.camera.standoff, theta)
        except SpecError:
            continue  # a point the arm cannot reach in range: not a state the mission flies
        theta = q[7:]
        dyn = circumcentroidal(robot, q, np.zeros(robot.nv))
        y = np.concatenate([ref.v_cd_W, ref.omega_bd_D, ref.nu_e_plus_des, np.zeros(robot.nv - 12)])
        v = dyn.Gamma_inv @ y
        pm = PeriodMap(setup, robot, ref, freeze)
        nb = 9 + pm.controller.law.n_null
        x = LoopState(q, v, np.zeros(nb), np.zeros(3) if pm.has_integral else None,
                      np.zeros(robot.nv) if pm.has_delay else None)
        x = dataclasses.replace(x, v_des_prev=pm.step(x).v_des_prev)  # in steady tracking: its own
        res = pm.at(x)
        rows.append((float(s), res.radius, res.task(0), bool(res.outside_limits)))
    if not rows:
        return None
    s_arr = np.array([r[0] for r in rows])
    radius = np.array([r[1] for r in rows])
    outside = tuple(i for i, r in enumerate(rows) if r[3])
    ok = [i for i in range(len(rows)) if i not in outside] or list(range(len(rows)))
    worst = max(ok, key=lambda i: radius[i])
    return PathPeriodMaps(s_arr, s_arr / g.length, radius, tuple(r[2] for r in rows), worst, outside)


def untaken(fn, *args):
    """``fn(*args)``, or ``(None, reason)`` where the map cannot be taken (a state whose matrices
    fail, a plant that refuses a perturbed command, a period that overflows): a diagnostic never
    fails the command or the run it describes. Returns ``(result, None)`` otherwise."""
    from breve.errors import BreveError

    try:
        return fn(*args), None
    except (BreveError, np.linalg.LinAlgError, ArithmeticError, ValueError) as exc:
        return None, str(exc)


def period_map_line(res: PeriodMapResult) -> str:
    """One line on a :class:`PeriodMapResult` (``breve check``, ``breve run``)."""
    return period_map_record_text(res.record())


def period_map_record_text(record: dict) -> str:
    """The line of a :meth:`PeriodMapResult.record` (a run manifest's ``period_map``)."""
    z = complex(*record["largest"])
    shares, task = record["task_shares"], record["task"]
    where = f"{task} {100 * shares[task]:.0f} %" if shares else "the controller's carried state"
    text = (f"closed-loop period map at the start (the flown period by finite differences, reference frozen): "
            f"spectral radius {record['radius']:.5g}, largest multiplier {_complex(z)} ({where})")
    if record["outside_limits"]:
        return text + (f"; arm joints {', '.join(str(i + 1) for i in record['outside_limits'])} start at or past "
                       "their limits, where the joint stops make the map meaningless")
    return text + {"stable": "; the loop is stable near the start",
                   "marginal": "; the loop is marginally stable near the start (a mode nothing pulls back)",
                   "UNSTABLE": "; the loop as flown is UNSTABLE from the start"}[verdict(record["radius"])]


def _complex(z: complex) -> str:
    return f"{z.real:.5g}" if abs(z.imag) < 1e-12 * max(1.0, abs(z)) else f"{z.real:.4g}{z.imag:+.4g}i"
