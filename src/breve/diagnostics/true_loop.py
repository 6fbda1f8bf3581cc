"""The ripple doctor's reading of the true loop: the closed-loop period map at a run's logged states.

The law's own model (:mod:`breve.diagnostics.theory`: ``1 - dt mu`` per damping mode) knows
nothing of a computation delay, of the posture loop in the null space, of the stiffness, or of the
plant under the held command. The period map (:mod:`breve.diagnostics.period_map`) is all of
them: the flown controller's period and the plant's advance over its held command, linearised by
finite differences. This module takes it at logged states of a run and reads its multipliers:

- the state at logged step ``k``: ``q[k]``, ``v[k]``, the law's last desired reduced velocity
  ``v_breve_des[k-1]`` and, under ``controller.delay: 1``, the command waiting to be held,
  ``tau_held[k]`` (logged); the camera integral is not logged and is taken as zero (the map is a
  linearisation: its value moves the operating point of a saturating clamp only);
- the reference at step ``k``: guidance replayed along the logged CoM positions (its progress law
  reads them), then frozen; under the scan aim the inward reference stands in (the scan's swing
  needs the coverage map; it moves where the camera points, not the loop's linearisation);
- **the unsaturated loop**: actuator limits lifted (thrust, wheels, joint torques and speeds, the
  CoM force), so that a state inside a saturated limit cycle is judged on the loop the limits
  hold back (a saturated command has no derivative: the map would read it as a cut loop).

Each multiplier ``z`` is read as a discrete mode: its modulus (growth per period), its period in
samples ``2 pi / |arg z|`` (2 for a real negative one), and the continuous-time pole
``s = ln(z) / dt``, whose imaginary part is a frequency and whose ``-Re s / |s|`` a damping
ratio. What the readings mean (:func:`read_multipliers`):

- ``unstable``: ``|z| > 1`` (past :data:`~breve.diagnostics.period_map.MARGINAL`): a
  sampled-data instability; real negative is period-2, complex has its period, real positive grows
  monotonically;
- ``ring``: inside, with a fast angle (a period under :data:`RING_PERIOD` samples: real negative
  or nearly) and a modulus above :data:`RING_MODULUS`: the controller's decaying ring;
- ``oscillation``: a lightly damped pair (damping ratio under :data:`LIGHT_DAMPING`) with a slow
  angle (a period over :data:`SLOW_PERIOD` samples): a continuous-time oscillation the period
  resolves.
"""

from __future__ import annotations

import cmath
import copy
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from breve.diagnostics.period_map import MARGINAL, LoopState, PeriodMap, PeriodMapResult, unstable

#: A multiplier inside the unit circle with a period under this many samples (real negative: 2)
#: and a modulus above :data:`RING_MODULUS` is a ring: it alternates (or nearly) and decays slowly
#: enough to be seen (the explicit law at dt mu 1.29 rings at -0.29 per period; 0.1 is gone to
#: round-off in 16 periods).
RING_PERIOD = 3.0
RING_MODULUS = 0.1
#: A complex pair with a period over this many samples is resolved by the control rate: a motion
#: of the loop in continuous time, not of its sampling.
SLOW_PERIOD = 8.0
#: Damping ratio below which a resolved pair is a lightly damped oscillation.
LIGHT_DAMPING = 0.2
#: Actuator limits of the unsaturated loop (a number no command reaches).
UNLIMITED = 1e300


@dataclass(frozen=True)
class Multiplier:
    """One eigenvalue of a period map, read as a discrete mode.

    Attributes:
        z: the multiplier; dt: the control period [s].
        task: the circumcentroidal task holding most of its eigenvector (``"-"`` for a mode of
            the controller's carried state alone); shares: its share per task.
    """

    z: complex
    dt: float
    task: str
    shares: dict

    @property
    def modulus(self) -> float:
        return abs(self.z)

    @property
    def real(self) -> bool:
        """Real within round-off of the differences (1e-9 of its modulus)."""
        return abs(self.z.imag) <= 1e-9 * max(1.0, abs(self.z))

    @property
    def period_samples(self) -> float:
        """``2 pi / |arg z|``: 2 for a real negative multiplier, infinite for a real positive one."""
        angle = abs(cmath.phase(self.z)) if not (self.real and self.z.real > 0) else 0.0
        return math.inf if angle == 0.0 else 2.0 * math.pi / angle

    @property
    def pole(self) -> complex:
        """The continuous-time pole ``s = ln(z) / dt`` [1/s] (the principal branch)."""
        return cmath.log(self.z) / self.dt if self.z != 0 else complex(-math.inf, 0.0)

    @property
    def frequency_hz(self) -> float:
        return abs(self.pole.imag) / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        s = self.pole
        return -s.real / abs(s) if abs(s) > 0 and math.isfinite(s.real) else 1.0

    @property
    def kind(self) -> str:
        """``unstable``, ``marginal``, ``ring``, ``oscillation`` or ``decaying`` (module docstring)."""
        if unstable(self.modulus):
            return "unstable"
        if self.modulus >= 1.0 - MARGINAL:
            return "marginal"
        if self.period_samples < RING_PERIOD and self.modulus > RING_MODULUS:
            return "ring"
        if (math.isfinite(self.period_samples) and self.period_samples > SLOW_PERIOD
                and self.damping_ratio < LIGHT_DAMPING):
            return "oscillation"
        return "decaying"

    def shape(self) -> str:
        """How the mode moves: period-2, an N-sample oscillation, or monotone."""
        if self.real:
            return "period-2" if self.z.real < 0 else "monotone"
        return f"an oscillation of {self.period_samples:.1f} samples a period"

    def as_dict(self) -> dict:
        return {"re": float(self.z.real), "im": float(self.z.imag), "abs": self.modulus, "kind": self.kind,
                "task": self.task, "task_shares": self.shares, "period_samples": _finite(self.period_samples),
                "frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio}


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def read_multipliers(res: PeriodMapResult) -> list[Multiplier]:
    """Every multiplier of a map with its task, largest modulus first."""
    return [Multiplier(complex(res.eigenvalues[i]), res.dt, res.task(i), res.tasks(i))
            for i in range(len(res.eigenvalues))]


@dataclass(frozen=True)
class LoopReading:
    """The period map at one logged state, read.

    Attributes:
        step, t: the logged step and its time [s].
        radius: the spectral radius of the unsaturated loop.
        dominant: the largest multiplier; ring: the slowest-decaying ring (None if none);
            oscillation: the least damped resolved oscillation (None if none).
        outside_limits: arm joints at or past a stop at the state (the map is not smooth there).
    """

    step: int
    t: float
    radius: float
    dominant: Multiplier
    ring: Multiplier | None
    oscillation: Multiplier | None
    outside_limits: tuple[int, ...] = ()

    @classmethod
    def of(cls, step: int, t: float, res: PeriodMapResult) -> LoopReading:
        ms = read_multipliers(res)
        rings = [m for m in ms if m.kind == "ring"]
        osc = sorted((m for m in ms if m.kind == "oscillation"), key=lambda m: m.damping_ratio)
        return cls(step, t, res.radius, ms[0], rings[0] if rings else None, osc[0] if osc else None,
                   res.outside_limits)

    def as_dict(self) -> dict:
        return {"step": self.step, "t": self.t, "radius": self.radius, "dominant": self.dominant.as_dict(),
                "ring": None if self.ring is None else self.ring.as_dict(),
                "oscillation": None if self.oscillation is None else self.oscillation.as_dict(),
                "outside_limits": list(self.outside_limits)}


def unsaturated(controller) -> None:
    """Lift a prepared controller's joint torque and speed limits (:data:`UNLIMITED`); the spec
    overrides of :func:`loop_overrides` lift the rest."""
    n = controller.joint_limit.shape[0]
    controller.joint_limit = np.full(n, UNLIMITED)
    controller.speed_limit = np.full(n, UNLIMITED)


def loop_overrides(spec) -> list[str]:
    """The overrides that make a run's spec the map's: no coverage (the scan aim flown inward),
    no thrust, wheel or CoM-force limit (and no bus hardware: ideal actuators)."""
    out = ["inspection.enabled=false", "controller.base.thrust_limit=null", "controller.base.torque_limit=null",
           f"controller.com.F_max={UNLIMITED:g}"]
    if spec.guidance.camera.aim != "inward":
        out.append("guidance.camera.aim=inward")
    if spec.bus.enabled:   # the bus hardware's limits and pulses lifted too: the law's loop on ideal actuators
        out += ["bus.thrusters=null", "bus.wheels=null"]
    return out


class TrueLoop:
    """The unsaturated period map of a run's spec (with optional overrides) at its logged states.

    Args:
        spec_dict: the run's resolved spec (``reader.spec``).
        reader: the run's log.
        overrides: changes to the spec for a variant (``controller.dt=...``, ``controller.delay=0``).
    """

    def __init__(self, spec_dict: dict, reader, overrides: list[str] = (), base: TrueLoop | None = None):
        from breve.control.digital import DigitalController
        from breve.inspection import load_target
        from breve.model import robot_from_spec
        from breve.sim.loop import prepare
        from breve.sim.plants import make_plant
        from breve.spec import load_spec

        self.spec = load_spec(spec_dict, [*loop_overrides(load_spec(spec_dict)), *overrides])
        self.reader = reader
        self.dt = self.spec.controller.dt
        if base is None:
            self.robot = robot_from_spec(self.spec.robot)
            self.setup = prepare(self.spec, self.robot, load_target(self.spec.target))
            self._guidance = copy.deepcopy(self.setup.guidance)   # before anything advances it
            self._refs: dict[int, object] = {}
            self._nominal: dict[int, LoopState] = {}
            self._ik: dict[int, np.ndarray] = {}
        else:
            # a variant: the controller and the plant rebuilt from its spec; the robot, the initial
            # state, the posture reference and the replayed references are the base's
            self.robot = base.robot
            controller = DigitalController(self.spec.controller, self.robot, self.spec.guidance.camera.standoff)
            controller.law.set_posture(base.setup.controller.law.posture_ref)
            self.setup = dataclasses.replace(base.setup, controller=controller, damping_law=controller.damping,
                                             plant=make_plant(self.spec, self.robot, controller.damping))
            self._guidance, self._refs = base._guidance, base._refs
            self._nominal, self._ik = {}, base._ik   # the carried state is the variant controller's own
        unsaturated(self.setup.controller)

    def variant(self, overrides: list[str]) -> TrueLoop:
        """This loop with the spec changed by ``overrides`` (of the controller or the plant)."""
        return TrueLoop(self.reader.spec, self.reader, overrides, base=self)

    def references(self, steps) -> dict:
        """The guidance reference at each logged step of ``steps``: guidance replayed along the
        logged CoM positions at the log's period (the logged steps are the run's periods)."""
        want = sorted(set(int(k) for k in steps) - set(self._refs))
        if not want:
            return {k: self._refs[k] for k in steps}
        t, p_c = self.reader.signal("t"), self.reader.signal("p_c")
        dt_run = float(load_dt(self.reader))
        g = copy.deepcopy(self._guidance)   # from the start: the replay advances its progress law
        last = want[-1]
        for k in range(last + 1):
            ref = g.update(float(t[k]), np.asarray(p_c[k], dtype=float), dt_run)
            if k in want:
                self._refs[k] = ref
        return {k: self._refs[k] for k in steps}

    def state(self, k: int) -> LoopState:
        """The loop's state at the start of logged period ``k`` (module docstring)."""
        r = self.reader
        nb = 9 + self.setup.controller.law.n_null
        prev = np.asarray(r.signal("v_breve_des")[k - 1], dtype=float) if k >= 1 else np.zeros(nb)
        if prev.shape[0] != nb:
            prev = np.zeros(nb)
        pm_delay = bool(self.setup.controller.delay)
        held = np.asarray(r.signal("tau_held")[k], dtype=float) if pm_delay else None
        integral = np.zeros(3) if self.spec.controller.ee.integral.enabled else None
        return LoopState(np.asarray(r.signal("q")[k], dtype=float), np.asarray(r.signal("v")[k], dtype=float),
                         prev, integral, held)

    def still_reference(self, k: int):
        """The reference of logged period ``k`` held still: its pose, every rate zero."""
        ref = self.references([k])[k]
        z3 = np.zeros(3)
        return dataclasses.replace(ref, s_dot=0.0, v_cd_W=z3, a_cd_W=z3.copy(), omega_bd_D=z3.copy(),
                                   omega_ed_W=z3.copy(), nu_e_plus_des=np.zeros(6))

    def nominal_state(self, k: int) -> LoopState:
        """The loop's operating point at logged period ``k``: the robot at rest on the reference's
        pose there (the arm by the start's inverse kinematics seeded with the logged angles, so on
        the branch flown), the reference held still (:meth:`still_reference`), the carried state
        its own (one period evaluated from it). It is a fixed point of the period (up to the CoM's
        and the posture's free drift), so the map's eigenvalues there are stability facts. A logged
        state inside a saturated or growing cycle is far from any operating point, and a state
        moving on a frozen reference is not a fixed point: its Jacobian showed a slow growth
        (1.003 per period) that the flown log did not have."""
        from breve.sim.initial import initial_state

        if k in self._nominal:
            return self._nominal[k]
        ref = self.still_reference(k)
        if k not in self._ik:   # the same for every variant (shared with the base loop)
            logged = np.asarray(self.reader.signal("q")[k], dtype=float)
            self._ik[k] = initial_state(self.robot, ref, self.spec.guidance.camera.standoff, logged[7:])[0]
        nb = 9 + self.setup.controller.law.n_null
        x = LoopState(self._ik[k].copy(), np.zeros(self.robot.nv), np.zeros(nb),
                      np.zeros(3) if self.spec.controller.ee.integral.enabled else None,
                      np.zeros(self.robot.nv) if self.setup.controller.delay else None)
        pm = PeriodMap(self.setup, self.robot, ref, self.spec.controller.arm.null_space.freeze_floor)
        own = pm.step(x)
        x = dataclasses.replace(x, v_des_prev=own.v_des_prev, held=own.held)
        self._nominal[k] = x
        return x

    def map_at(self, k: int, state: LoopState | None = None, still: bool = False) -> PeriodMapResult:
        """The unsaturated period map at logged step ``k`` (at the logged state, or ``state``), the
        reference frozen as it was there or, with ``still``, held still (:meth:`still_reference`)."""
        ref = self.still_reference(k) if still else self.references([k])[k]
        pm = PeriodMap(self.setup, self.robot, ref, self.spec.controller.arm.null_space.freeze_floor)
        x = self.state(k) if state is None else state
        if x.held is None and pm.has_delay:
            x = dataclasses.replace(x, held=np.zeros(self.robot.nv))
        if x.held is not None and not pm.has_delay:
            x = dataclasses.replace(x, held=None)
        return pm.at(x)

    def reading(self, k: int, nominal: bool = True) -> LoopReading:
        """The map at logged period ``k``, at its operating point (:meth:`nominal_state`) or, with
        ``nominal`` False, at the logged state itself."""
        t = float(self.reader.signal("t")[k])
        return LoopReading.of(int(k), t, self.map_at(k, self.nominal_state(k), still=True) if nominal
                              else self.map_at(k))


def load_dt(reader) -> float:
    """The run's control period [s] from its manifest (the logged steps are its periods)."""
    return float(reader.manifest.get("dt") or np.median(np.diff(reader.signal("t"))))


# -- the doctor's evidence from the loop ------------------------------------------------------------

#: Logged saturation flags and what each names.
SATURATION_FLAGS = {"thrust_saturated": "the thrusters (controller.base.thrust_limit)",
                    "bus_torque_saturated": "the reaction wheels (controller.base.torque_limit)",
                    "arm_torque_saturated": "the arm's joint torques (the robot's effort limits)",
                    "joint_speed_limited": "the arm's joint speeds (the robot's velocity limits)",
                    "f_c_saturated": "the CoM force (controller.com.F_max)"}
#: States of the window the map is taken at.
POINTS = 3
#: Divisors of the control period tried for a remedy of an unstable loop.
PERIOD_DIVISORS = (2, 3, 4, 5, 6, 8, 10)
#: A resolved oscillation's frequency moves by less than this when the period is halved: the
#: loop's continuous-time motion, not its sampling.
SAME_FREQUENCY = 0.1
#: A spectral peak stands out of its band by at least this power ratio to confirm a mode.
PEAK_RATIO = 10.0
#: The log's period confirms the map's within this fraction.
SAME_PERIOD = 0.25


def saturation(reader, idx: np.ndarray) -> dict:
    """The actuators' saturation over the window's steps ``idx`` and the first of the run.

    Returns:
        ``{"share": fraction of the window's periods with any actuator at its limit, "by": {flag:
        share}, "first": {"flag", "what", "step", "t"} or None}`` (the first over the whole log:
        the first actuator that gave way).
    """
    names = [f for f in SATURATION_FLAGS if f in reader.schema]
    any_w = np.zeros(len(idx), dtype=bool)
    by, first = {}, None
    t = reader.signal("t")
    for f in names:
        flag = np.asarray(reader.signal(f), dtype=bool)
        flag = flag.reshape(flag.shape[0], -1).any(axis=1)
        by[f] = float(flag[idx].mean())
        any_w |= flag[idx]
        hits = np.flatnonzero(flag)
        if hits.size and (first is None or hits[0] < first["step"]):
            first = {"flag": f, "what": SATURATION_FLAGS[f], "step": int(hits[0]), "t": float(t[hits[0]])}
    if "joint_stops" in reader.schema:
        stops = np.flatnonzero(np.asarray(reader.signal("joint_stops")) > 0)
        if stops.size and (first is None or stops[0] < first["step"]):
            first = {"flag": "joint_stops", "what": "an arm joint's position stop", "step": int(stops[0]),
                     "t": float(t[stops[0]])}
    return {"share": float(any_w.mean()) if len(idx) else 0.0, "by": by, "first": first}


@dataclass(frozen=True)
class Variant:
    """The unsaturated map at the worst state with one thing changed.

    Attributes:
        name: ``half_period``, ``half_plant_step``, ``no_delay``, ``implicit``, ``no_stiffness``
            or ``period/N``; overrides: the spec changes; description: one line.
        radius: its spectral radius (None where it could not be taken: note says why);
        dominant: its largest multiplier; oscillation: its least damped resolved pair.
    """

    name: str
    overrides: tuple[str, ...]
    description: str
    radius: float | None
    dominant: Multiplier | None = None
    oscillation: Multiplier | None = None
    note: str = ""

    def as_dict(self) -> dict:
        return {"name": self.name, "overrides": list(self.overrides), "description": self.description,
                "radius": self.radius, "dominant": None if self.dominant is None else self.dominant.as_dict(),
                "oscillation": None if self.oscillation is None else self.oscillation.as_dict(), "note": self.note}


def _g(x: float) -> str:
    return f"{x:.10g}"


def plant_step_for(period: float, h0: float) -> float:
    """The largest plant step no longer than ``h0`` that divides ``period`` [s]."""
    return period / math.ceil(period / h0 - 1e-9)


def variant(loop: TrueLoop, k: int, name: str, overrides: list[str], description: str) -> Variant:
    """:class:`Variant` ``name``: the unsaturated map at logged step ``k`` under ``overrides``."""
    from breve.diagnostics.period_map import untaken

    def take():
        v = loop.variant(overrides)
        return v.map_at(k, v.nominal_state(k), still=True)

    res, why = untaken(take)
    if res is None:
        return Variant(name, tuple(overrides), description, None, note=why)
    rd = LoopReading.of(k, 0.0, res)
    return Variant(name, tuple(overrides), description, rd.radius, rd.dominant, rd.oscillation)


def period_overrides(spec, period: float, h0: float) -> list[str]:
    """Overrides for a control period ``period`` [s] with the plant step kept where it divides it."""
    out = [f"controller.dt={_g(period)}"]
    if spec.plant.model != "reduced":
        out.append(f"plant.dt={_g(plant_step_for(period, h0))}")
    return out


def stiffness_off(spec) -> list[str]:
    """Overrides that remove every stiffness and leave the damping (``gains: auto``: an
    overdamped ratio whose stiffness is 1e-12 of the damping's square)."""
    if spec.controller.gains == "auto":
        return ["controller.rates.damping_ratio=1e6"]
    return ["controller.com.K=0", "controller.base.gains.K=0", "controller.ee.gains.K_pos=0",
            "controller.ee.gains.K_rot=0", "controller.arm.null_space.K=0"]


#: The gain keys of a task (diagonal gains): (stiffness, damping).
TASK_GAINS = {"CoM": ("controller.com.K", "controller.com.D"),
              "bus attitude": ("controller.base.gains.K", "controller.base.gains.D"),
              "camera position": ("controller.ee.gains.K_pos", "controller.ee.gains.D_pos"),
              "camera rotation": ("controller.ee.gains.K_rot", "controller.ee.gains.D_rot"),
              "null space": ("controller.arm.null_space.K", "controller.arm.null_space.D")}
#: The rate keys of a task (``controller.gains: auto``).
TASK_RATES = {"CoM": "controller.rates.com", "bus attitude": "controller.rates.bus",
              "camera position": "controller.rates.camera_position",
              "camera rotation": "controller.rates.camera_rotation", "null space": "controller.rates.null"}
#: Factors a gain is scaled down by, in turn, for a gain remedy.
GAIN_FACTORS = (0.5, 0.25, 0.1)


def _key_value(spec, key: str):
    node = spec
    for part in key.split("."):
        node = getattr(node, part)
    return node


def gain_remedy(loop: TrueLoop, k: int, shares: dict, term: str) -> dict | None:
    """The first gain whose scaling by one of :data:`GAIN_FACTORS` makes the map at logged step
    ``k`` stable: the gain behind ``term`` (the stiffness, or the damping) of each task in turn,
    the growing mode's own task first (by its ``shares``), then the others (a camera spring can
    drive a mode that lives in the wrist's rotation); under ``gains: auto`` the task's asked
    rate. Returns ``{"key", "now", "value", "factor", "radius"}``, or None."""
    spec = loop.spec
    order = sorted(TASK_GAINS, key=lambda t: -shares.get(t, 0.0))
    if spec.controller.gains == "auto":
        keys = [TASK_RATES[t] for t in order]
    else:
        keys = [TASK_GAINS[t][0 if term == "stiffness" else 1] for t in order]
    if loop.robot.n_arm < 7:
        keys = [key for key in keys if "null" not in key]
    for key in keys:
        now = _key_value(spec, key)
        for f in GAIN_FACTORS:
            value = [f * x for x in now] if isinstance(now, list) else f * now
            text = "[" + ", ".join(_g(x) for x in value) + "]" if isinstance(value, list) else _g(value)
            v = variant(loop, k, f"gain/{f:g}", [f"{key}={text}"], f"{key} x {f:g}")
            if v.radius is not None and not unstable(v.radius):
                return {"key": key, "now": now, "value": value, "factor": f, "radius": v.radius}
    return None


@dataclass(frozen=True)
class LoopEvidence:
    """What the true loop says over a diagnosed window (:func:`loop_evidence`).

    Attributes:
        readings: the unsaturated map at :data:`POINTS` states of the window.
        worst: the reading of largest radius (among states with no joint on a stop).
        saturation: :func:`saturation` over the window.
        variants: the worst state's map with one thing changed (half the control period with the
            plant step kept, half the plant step, no delay, the implicit law).
        term: for an unstable worst mode, what makes it: ``delay``, ``posture``, ``damping``
            or ``stiffness``; None otherwise.
        remedy: for an unstable worst mode, the first control period ``dt / N`` whose map is
            stable: ``{"divisor", "controller_dt", "plant_dt", "radius"}``, or None; and under
            ``"gain"`` the first scaling of the task's gain behind the term that is
            (:func:`gain_remedy`), or None.
        log_fast: the log's strongest oscillation of 2-8 samples a period (its per-step jumps);
            log_slow: the log's peak near the worst state's resolved oscillation (None if none).
    """

    readings: list[LoopReading]
    worst: LoopReading
    saturation: dict
    variants: dict[str, Variant]
    term: str | None
    remedy: dict | None
    log_fast: object
    log_slow: object

    def as_dict(self) -> dict:
        return {"readings": [r.as_dict() for r in self.readings], "worst": self.worst.as_dict(),
                "saturation": self.saturation, "variants": {k: v.as_dict() for k, v in self.variants.items()},
                "term": self.term, "remedy": self.remedy,
                "log_fast": None if self.log_fast is None else self.log_fast.as_dict(),
                "log_slow": None if self.log_slow is None else self.log_slow.as_dict()}


def loop_evidence(spec_dict: dict, reader, idx: np.ndarray, X: np.ndarray, diverged: bool = False) -> LoopEvidence:
    """The true loop's evidence over the window ``idx`` (logged steps) whose signal is ``X``.

    A diverged run is read over the first three quarters of its window (its last states are the
    divergence itself, far from any operating point)."""
    from breve.control.digital import damping_law
    from breve.diagnostics.period_map import untaken
    from breve.diagnostics.signals import spectral_peak
    from breve.sim.plants import plant_step
    from breve.spec import load_spec

    spec = load_spec(spec_dict)
    loop = TrueLoop(spec_dict, reader)
    use = idx[:max(1, int(0.75 * len(idx)))] if diverged else idx
    picks = np.unique(use[np.linspace(0, len(use) - 1, min(POINTS, len(use))).astype(int)])
    loop.references(picks)   # one replay of guidance for every point (each reading would replay from 0)
    readings = []
    for k in picks:
        rd, _ = untaken(loop.reading, int(k))
        if rd is not None:
            readings.append(rd)
    if not readings:
        raise FloatingPointError("the period map could not be taken at any state of the window")
    smooth = [r for r in readings if not r.outside_limits] or readings
    worst = max(smooth, key=lambda r: r.radius)
    k = worst.step
    dt = spec.controller.dt
    h0 = float((reader.manifest.get("plant") or {}).get("dt") or plant_step(spec))
    variants = {}
    half = period_overrides(spec, dt / 2, h0)
    variants["half_period"] = variant(loop, k, "half_period", half,
                                      f"controller.dt {dt:g} -> {dt / 2:g} s, plant step {plant_step_for(dt / 2, h0):g} s")
    variants["half_plant_step"] = variant(loop, k, "half_plant_step", [f"plant.dt={_g(h0 / 2)}"],
                                          f"plant.dt {h0:g} -> {h0 / 2:g} s, controller unchanged")
    if spec.controller.delay:
        variants["no_delay"] = variant(loop, k, "no_delay", ["controller.delay=0"],
                                       "controller.delay 1 -> 0")
    if not damping_law(spec.controller).implicit_damping:
        variants["implicit"] = variant(loop, k, "implicit",
                                       ["controller.damping=implicit", "controller.damping_options={}"],
                                       f"controller.damping {spec.controller.damping} -> implicit")
    term, remedy = None, None
    if worst.dominant.kind == "unstable":
        nd = variants.get("no_delay")
        if worst.dominant.task == "null space":
            term = "posture"
        elif nd is not None and nd.radius is not None and not unstable(nd.radius):
            term = "delay"
        else:
            off = variant(loop, k, "no_stiffness", stiffness_off(spec), "every stiffness off")
            variants["no_stiffness"] = off
            term = "damping" if off.radius is not None and unstable(off.radius) else "stiffness"
        for m in PERIOD_DIVISORS:
            v = (variants["half_period"] if m == 2 else
                 variant(loop, k, f"period/{m}", period_overrides(spec, dt / m, h0),
                         f"controller.dt {dt:g} -> {dt / m:.4g} s"))
            if v.radius is not None and not unstable(v.radius):
                remedy = {"divisor": m, "controller_dt": dt / m, "plant_dt": plant_step_for(dt / m, h0),
                          "radius": v.radius}
                break
        gain = (gain_remedy(loop, k, worst.dominant.shares, term) if term in ("damping", "stiffness", "posture")
                else None)
        if gain is not None:
            remedy = dict(remedy or {}, gain=gain)
    log_fast = spectral_peak(X, 2.0, SLOW_PERIOD, differenced=True)
    osc = worst.oscillation
    log_slow = (spectral_peak(X, osc.period_samples / 1.5, osc.period_samples * 1.5) if osc is not None
                and osc.period_samples * 1.5 < len(X) else None)
    return LoopEvidence(readings, worst, saturation(reader, idx), variants, term, remedy, log_fast, log_slow)
