"""The multibody plant on MuJoCo (``plant.backend: mujoco``): the same robot, another engine.

:class:`MujocoPlant` has the interface of :class:`~breve.sim.plants.multibody.PinocchioPlant`
(``advance``/``run`` returning a :class:`~breve.sim.plants.multibody.MultibodyStep`) and steps
the robot's MJCF with MuJoCo's own integrators (``plant.integrator``: ``euler`` (semi-implicit),
``implicitfast``, ``rk4``) at the plant step ``h``. It is an independent check of the Pinocchio
plant: different code, different integrator, the same held command.

Which file: ``robot.source`` when it is an MJCF (``.xml``/``.mjcf``), else the MJCF beside it
with the same stem (``ur3_box.urdf`` -> ``ur3_box.xml``). Its ``nq``/``nv``, its acceleration at
one state under every actuator and its centre of mass must match the Pinocchio model (checked
once, at construction).

The model is edited programmatically (``mujoco.MjSpec``), so any free-flying MJCF works without
breve-specific elements: a free joint is added to the root body if it has none (as the loader
does), the file's own actuators and keyframes are removed, and these actuators are added, in the
order of Pinocchio's ``tau = [f_B; tau_B; tau_arm]`` so that ``ctrl = tau``:

* three thrusters and three reaction wheels: site-transmission motors on a site at the root
  body's origin with the bus axes, gear along each bus axis (force ``gear[:3]``, torque
  ``gear[3:]`` in the *site* frame). The thrust therefore stays fixed in the bus frame while the
  bus turns within the period, as a thruster's does; a world-frame ``qfrc_applied`` held
  constant would be a different force;
* one motor per arm joint (joint transmission, gear 1).

Bus hardware (``bus.thrusters``, ``bus.wheels``; ``hardware=``). Each wheel is a rotor body on
a hinge about its axis at the bus body's centre of mass, with a motor on the hinge (gear 1,
``ctrl`` after the robot's): MuJoCo applies the motor torque between rotor and bus, and the
gyroscopic coupling and the wheels' momentum are its own multibody physics. The rotor carries
the axial inertia ``J``, which the robot's bus body does not (the Pinocchio plant's gyrostat
convention), plus a share of the bus body's mass and a thin disc's transverse inertia, taken off
the bus body so that the robot is unchanged (MuJoCo needs a moving body's mass and inertia
positive). Thruster pulses drive the six bus actuators with the firing thrusters' wrench; the
period is cut at every pulse edge and each piece flown in whole steps with ``opt.timestep`` set
for it, as the Pinocchio plant does (:meth:`MujocoPlant.pulsed_period`). The wheels' state
between periods is their absolute axial momenta ``h = J (a . omega + Omega)`` (what the
:class:`~breve.hardware.plant.BusPlant` carries), set as the rotors' rates at each period's
start. Over 10 s of random pulses and motor torques on a tumbling bus the two plants agree to
6e-12 in ``q`` and 4e-17 N m s in ``h`` (tests/test_plant_mujoco.py).

Nothing clips: ``ctrllimited``/``forcelimited`` are off on the actuators and ``actfrclimited``
(``actuatorfrcrange``) is off on the joints, since the controller clips its own commands. One
``mj_step(m, d, nstep=N)`` then advances a whole control period with ``ctrl`` set once.

Conventions. Pinocchio: ``q = [p, quat (x y z w), theta]``, ``v = [v_B, omega_B, theta_dot]``
with ``v_B`` the bus-origin velocity in the bus frame. MuJoCo free joint: ``qpos = [p, quat
(w x y z), theta]``, ``qvel = [R_WB v_B (world frame), omega_B (body frame), theta_dot]``. So
``qvel = T v`` with ``T = blkdiag(R_WB, I, I)`` and, for the accelerations,
``a_pin[:3] = R_WB^T qacc[:3] - omega_B x v_B`` (the rest is equal).

Options forced on the compiled model: gravity, fluid density, viscosity and wind zero (the robot
is in free fall); contacts off (``mjDSBL_CONTACT``; the ur3_box geoms have ``contype 0``
already); sleeping off; MuJoCo's auto-reset off (``mjDSBL_AUTORESET``).

Divergence. On a NaN, Inf or huge (> 1e10) position, velocity or acceleration MuJoCo raises a
warning (``mjWARN_BADQPOS``/``BADQVEL``/``BADQACC``) and by default silently resets ``mjData``
to ``qpos0``: a blow-up would read as the robot jumping back to its default pose. A bad
actuator command (``mjWARN_BADCTRL``) is silently zeroed instead. The plant turns auto-reset
off, watches the four warning counters after every period, and raises
:class:`~breve.errors.DivergenceError`, which the mission loop records as a ``diverged`` run.
All warning counters are kept at 1 between periods, which also keeps MuJoCo from printing
those warnings (it does so only on the first of each kind). Messages MuJoCo raises through
``mju_warning`` outside the counters (the constraint solver's "Linesearch objective is not
convex", seen with a 1e9 N m command on MuJoCo 4.2) would be printed and appended to
``MUJOCO_LOG.TXT`` in the working directory: the plant installs a handler for them (unless the
process already has one of its own) that collects them, so that none is written to a file; they
end up in the divergence message of the period that raised them, or else as a
:class:`MujocoWarning`.

Integrators. ``rk4`` is the default (``plant.integrator: null``): on MuJoCo >= 4 it agrees with
the Pinocchio plant's Lie-group RK4 to about 1e-10 per control period and 1e-11 over a smooth
mission (``tests/test_plant_mujoco.py``). MuJoCo 3.x (3.2.7 to 3.5.0 were run) integrates the
free joint's attitude to second order only in its RK4: about 1e-7 rad per period for a bus
turning at 1 rad/s at h = 0.015 s. ``euler`` and ``implicitfast`` are first order (equal here:
the robot has no joint damping for ``implicitfast`` to treat implicitly).

Joint position limits differ between the backends. The Pinocchio plant uses hard stops (an inelastic
contact located in time within the plant step, its outward rate removed by an internal joint
impulse, the joint then held on its stop while pushed into it). MuJoCo enforces a ``limited`` joint's range with its soft constraint
(``solref``/``solimp`` of the file; the default time constant 0.02 s is raised by MuJoCo to
``2 h`` when ``h`` is larger): the joint penetrates its range and is pushed back by a
spring-damper-like constraint force, with no velocity jump. Measured on the ur3_box elbow driven
from rest into a stop 0.3 rad away by 1 N m at h = 0.015 s: 0.085 rad overshoot on impact,
0.004 rad steady penetration (the Pinocchio plant: none). ``limit_stopped`` counts, at the end
of each period, the limited arm joints past their range (each has an active limit constraint at
the next step); the Pinocchio plant counts stop events per plant step instead, so the counts are
comparable as "at a stop or not", not in number.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from breve.errors import DivergenceError, SpecError
from breve.sim.divergence import Divergence
from breve.sim.plants.multibody import MultibodyStep, substeps_of
from breve.sim.plants.record import PlantRecord, held_record

#: Oldest MuJoCo the backend was run on (3.2.0 lacks ``MjSpec.joints`` and ``mjDSBL_AUTORESET``).
MIN_MUJOCO = "3.2.7"
_MJCF_SUFFIXES = (".xml", ".mjcf")
_SITE = "breve_bus_actuation"
_ROTOR = "breve_rotor_"
#: A rotor's mass as a share of the bus body's, and its transverse inertia as a share of its axial
#: one (a thin disc): both are moved from the bus body to the rotor, so the robot is unchanged.
_ROTOR_MASS_SHARE, _ROTOR_TRANSVERSE = 0.01, 0.5
#: Mismatch of the acceleration (relative) / CoM [m] above which the MJCF is not the Pinocchio robot.
_SAME_ROBOT_TOL = 1e-8


class MujocoWarning(UserWarning):
    """A message MuJoCo's own ``mju_warning`` raised during a plant period that did not diverge."""


#: Messages collected by :func:`_collect_warning` since the plant last read them (MuJoCo's user
#: warning handler is one per process; so is this list).
_MUJOCO_MESSAGES: list[str] = []


def _collect_warning(message: str) -> None:
    _MUJOCO_MESSAGES.append(str(message).strip())


def _take_messages() -> list[str]:
    out = list(dict.fromkeys(_MUJOCO_MESSAGES))  # each distinct message once, in order
    _MUJOCO_MESSAGES.clear()
    return out


def _import_mujoco():
    try:
        import mujoco
    except ImportError as exc:
        raise SpecError(
            f"the mujoco plant backend needs the mujoco package ({exc}): pip install 'breve[mujoco]', "
            "or use plant.backend: pinocchio",
            key="plant.backend",
        ) from None
    if not (hasattr(mujoco, "MjSpec") and hasattr(mujoco.MjSpec, "joints")
            and hasattr(mujoco.mjtDisableBit, "mjDSBL_AUTORESET")):
        raise SpecError(
            f"the mujoco plant backend needs mujoco >= {MIN_MUJOCO} (model editing with MjSpec, "
            f"the auto-reset flag), found {getattr(mujoco, '__version__', '?')}: pip install -U 'breve[mujoco]'",
            key="plant.backend",
        )
    return mujoco


def mjcf_of(robot) -> Path:
    """The MJCF file of ``robot``: its source if it is one, else the sibling with the same stem.

    Raises:
        SpecError: no MJCF (key ``plant.backend``).
    """
    source = Path(robot.source)
    if source.suffix.lower() in _MJCF_SUFFIXES:
        return source
    for suffix in _MJCF_SUFFIXES:
        candidate = source.with_suffix(suffix)
        if candidate.is_file():
            return candidate
    raise SpecError(
        f"the mujoco plant backend needs an MJCF of the robot: robot '{robot.name}' was built from "
        f"{source} and there is no {source.with_suffix('.xml').name} beside it; give the robot as an "
        "MJCF file (robot.model: path/to/robot.xml) or use plant.backend: pinocchio",
        key="plant.backend",
    )


def _sym6(M: np.ndarray) -> list[float]:
    """A symmetric 3x3 as MJCF's ``fullinertia`` (xx, yy, zz, xy, xz, yz)."""
    return [M[0, 0], M[1, 1], M[2, 2], M[0, 1], M[0, 2], M[1, 2]]


def _add_rotors(mj, spec, root, compiled, hardware) -> None:
    """The wheels as rotor bodies on hinge joints of the bus (``root``), ``spec`` edited in place.

    Rotor ``j`` sits at the bus body's centre of mass, spins about ``a_j`` and carries the axial
    inertia ``J_j``, which the robot's bus body does not (the gyrostat convention of the Pinocchio
    plant: the bus is the platform, the spin-axis inertia is in ``h``). MuJoCo needs a positive
    mass and transverse inertia on a moving body, so the rotor also carries a share of the bus
    body's mass and the transverse inertia of a thin disc, both taken off the bus body: the
    platform with its rotors locked is then exactly the robot's bus plus ``sum J_j a_j a_j^T``.
    ``compiled``: the model without rotors, whose bus body's inertial is read.
    """
    R = np.empty(9)
    mj.mju_quat2Mat(R, compiled.body_iquat[1])
    R = R.reshape(3, 3)
    com = np.array(compiled.body_ipos[1], dtype=float)
    inertia = R @ np.diag(compiled.body_inertia[1]) @ R.T     # about the bus CoM, bus axes
    mass = float(compiled.body_mass[1])
    rotor_mass = _ROTOR_MASS_SHARE * mass
    for j in range(hardware.n_wheels):
        a = hardware.axis_B[:, j]
        J = float(hardware.rotor_inertia[j])
        transverse = _ROTOR_TRANSVERSE * J * (np.eye(3) - np.outer(a, a))
        inertia = inertia - transverse
        mass -= rotor_mass
        rotor = root.add_body(name=f"{_ROTOR}{j}body", pos=com.tolist(), quat=[1.0, 0.0, 0.0, 0.0])
        rotor.explicitinertial = True
        rotor.mass = rotor_mass
        rotor.ipos = [0.0, 0.0, 0.0]
        rotor.fullinertia = _sym6(transverse + J * np.outer(a, a))
        rotor.add_joint(name=f"{_ROTOR}{j}", type=mj.mjtJoint.mjJNT_HINGE, axis=a.tolist(), pos=[0.0, 0.0, 0.0])
    if mass <= 0.0 or np.linalg.eigvalsh(inertia).min() <= 0.0:
        raise SpecError("the bus body is too light for its wheels' rotors (its inertia less the rotors' is not "
                        "positive); use plant.backend: pinocchio", key="plant.backend")
    root.explicitinertial = True
    root.mass = mass
    root.ipos = com.tolist()
    root.iquat = [1.0, 0.0, 0.0, 0.0]
    root.fullinertia = _sym6(inertia)


def _as_slice(idx: np.ndarray):
    """``idx`` as a slice when it is a contiguous run (the usual serial arm), else as is."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


_INTEGRATORS = {"euler": "mjINT_EULER", "implicitfast": "mjINT_IMPLICITFAST", "rk4": "mjINT_RK4"}


class MujocoPlant:
    """MuJoCo ``mj_step`` on the robot's MJCF, the command held over each period as ``ctrl``.

    Args:
        robot: the :class:`~breve.model.RobotModel` (its MJCF is found from ``robot.source``).
        h: plant step [s] (MuJoCo's ``opt.timestep``).
        integrator: ``"rk4"``, ``"implicitfast"`` or ``"euler"`` (MuJoCo's own).
        hardware: the bus's :class:`~breve.hardware.layout.BusHardware` (``bus.thrusters`` and
            ``bus.wheels``), or None for the idealised bus. Its wheels become rotor bodies on
            hinge joints with their motors (see the module's "Bus hardware").

    Raises:
        SpecError: mujoco missing, no MJCF, or an MJCF that is not the Pinocchio robot (key
            ``plant.backend``).
        ValueError: unknown integrator.
    """

    name = "multibody"
    backend = "mujoco"

    def __init__(self, robot, h: float, integrator: str = "rk4", hardware=None):
        if integrator not in _INTEGRATORS:
            raise ValueError(f"mujoco plant integrator must be one of {sorted(_INTEGRATORS)}, got {integrator!r}")
        mj = _import_mujoco()
        self._mj = mj
        if mj.get_mju_user_warning() is None:  # keep a handler the user's process installed
            mj.set_mju_user_warning(_collect_warning)
        self.robot = robot
        self.h = float(h)
        self.integrator_name = integrator
        self.path = mjcf_of(robot)
        self.hardware = hardware
        self.bus = None   # the BusPlant the mission loop attaches (breve.hardware.plant)
        self.model = self._compile(mj, robot, self.path, hardware)
        m = self.model
        m.opt.timestep = self.h
        m.opt.integrator = getattr(mj.mjtIntegrator, _INTEGRATORS[integrator])
        m.opt.gravity[:] = 0.0
        m.opt.density = 0.0
        m.opt.viscosity = 0.0
        m.opt.wind[:] = 0.0
        m.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_CONTACT) | int(mj.mjtDisableBit.mjDSBL_AUTORESET)
        sleep = getattr(mj.mjtEnableBit, "mjENBL_SLEEP", None)  # mujoco >= 3.4: bodies at rest may sleep
        if sleep is not None:
            m.opt.enableflags &= ~int(sleep)
        self.data = mj.MjData(m)

        # Arm joints in Pinocchio's order: qpos/qvel addresses and MuJoCo ranges.
        jids = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, n) for n in robot.arm_joint_names]
        rotors = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, f"{_ROTOR}{j}") for j in range(self.n_wheels)]
        if min(jids, default=0) < 0:  # names differ: fall back to MuJoCo's order after the free joint
            jids = [j for j in range(1, m.njnt) if j not in rotors]
        self._wqadr = np.array([m.jnt_qposadr[j] for j in rotors], dtype=int)
        self._wdadr = np.array([m.jnt_dofadr[j] for j in rotors], dtype=int)
        self._wctrl = np.arange(robot.nv, robot.nv + self.n_wheels)   # the rotor motors' ctrl
        self._qadr = _as_slice(np.array([m.jnt_qposadr[j] for j in jids], dtype=int))
        self._dadr = _as_slice(np.array([m.jnt_dofadr[j] for j in jids], dtype=int))
        limited = np.array([bool(m.jnt_limited[j]) for j in jids])
        rng = np.array([m.jnt_range[j] for j in jids], dtype=float).reshape(-1, 2)
        self._lower = np.where(limited, rng[:, 0], -np.inf)
        self._upper = np.where(limited, rng[:, 1], np.inf)
        self._limited = bool(limited.any())
        self._bad = {getattr(mj.mjtWarning, w): what for w, what in (
            ("mjWARN_BADCTRL", "actuator command"), ("mjWARN_BADQPOS", "position"),
            ("mjWARN_BADQVEL", "velocity"), ("mjWARN_BADQACC", "acceleration"))}
        self._bad_idx = np.array([int(w) for w in self._bad])
        self._warnings = self.data.warning.number  # a live view of the counters
        self._arm_warnings()
        self._R = np.zeros(9)
        self.t = 0.0  # plant time advanced so far [s] (for divergence messages)
        self._check_same_robot(mj, robot)

    # -- model --------------------------------------------------------------------------------

    @property
    def n_wheels(self) -> int:
        return 0 if self.hardware is None else self.hardware.n_wheels

    @staticmethod
    def _compile(mj, robot, path: Path, hardware=None):
        """The robot's MJCF with breve's actuators (and the wheels' rotors), as an ``MjModel``."""
        try:
            spec = mj.MjSpec.from_file(str(path))
        except Exception as exc:  # MuJoCo raises ValueError with its parser's message
            raise SpecError(f"MuJoCo could not load {path}: {exc}", key="plant.backend") from None
        root = spec.worldbody.first_body()
        if root is None:
            raise SpecError(f"{path}: the MJCF worldbody has no body", key="plant.backend")
        if not root.joints:
            root.add_freejoint()  # as load_robot does for a fixed-base description
        delete = getattr(spec, "delete", None) or (lambda element: element.delete())  # mujoco < 3.4: element.delete()
        for element in [*spec.actuators, *spec.keys]:
            delete(element)
        for joint in spec.joints:
            joint.actfrclimited = mj.mjtLimited.mjLIMITED_FALSE
        root.add_site(name=_SITE, pos=[0.0, 0.0, 0.0], quat=[1.0, 0.0, 0.0, 0.0])

        def motor(name: str, trntype, target: str, gear) -> None:
            a = spec.add_actuator(name=name, trntype=trntype, target=target)
            a.dyntype, a.gaintype, a.biastype = mj.mjtDyn.mjDYN_NONE, mj.mjtGain.mjGAIN_FIXED, mj.mjtBias.mjBIAS_NONE
            a.gainprm[:] = 0.0
            a.gainprm[0] = 1.0  # a motor: force = gear * ctrl
            a.biasprm[:] = 0.0
            a.gear = gear
            a.ctrllimited = mj.mjtLimited.mjLIMITED_FALSE
            a.forcelimited = mj.mjtLimited.mjLIMITED_FALSE

        eye6 = np.eye(6)
        for i, role in enumerate(("thrust_x", "thrust_y", "thrust_z", "wheel_x", "wheel_y", "wheel_z")):
            motor(f"breve_{role}", mj.mjtTrn.mjTRN_SITE, _SITE, eye6[i])
        joint_names = {j.name for j in spec.joints}
        arm = [n for n in robot.arm_joint_names if n in joint_names]
        if len(arm) != len(robot.arm_joint_names):  # unnamed or renamed: MuJoCo's order
            arm = [j.name for j in spec.joints if j.type != mj.mjtJoint.mjJNT_FREE]
        for n in arm:
            motor(f"breve_drive_{n}", mj.mjtTrn.mjTRN_JOINT, n, [1.0, 0, 0, 0, 0, 0])

        def compiled():
            try:
                return spec.compile()
            except Exception as exc:
                raise SpecError(f"MuJoCo could not compile {path} with breve's actuators: {exc}",
                                key="plant.backend") from None

        n_w = 0
        if hardware is not None:
            n_w = hardware.n_wheels
            _add_rotors(mj, spec, root, compiled(), hardware)
            for j in range(n_w):
                motor(f"breve_motor_{j}", mj.mjtTrn.mjTRN_JOINT, f"{_ROTOR}{j}", [1.0, 0, 0, 0, 0, 0])
        m = compiled()
        if (m.nq != robot.nq + n_w or m.nv != robot.nv + n_w or m.jnt_type[0] != mj.mjtJoint.mjJNT_FREE
                or m.nu != robot.nv + n_w):
            raise SpecError(
                f"the MJCF {path} has nq = {m.nq}, nv = {m.nv} but the Pinocchio model of robot "
                f"'{robot.name}' has nq = {robot.nq}, nv = {robot.nv}: they are not the same robot; "
                "use plant.backend: pinocchio",
                key="plant.backend",
            )
        return m

    def _check_same_robot(self, mj, robot) -> None:
        """MuJoCo's acceleration (in Pinocchio's convention) equals ``pin.aba`` and the CoMs agree,
        at a state with every term at work (moved, turned, moving, every actuator on)."""
        import pinocchio as pin

        q = robot.q_nominal.copy()
        q[:3] = [0.3, -0.2, 0.1]
        q[3:7] = np.array([0.1, -0.3, 0.2, 0.9]) / np.linalg.norm([0.1, -0.3, 0.2, 0.9])
        q[7:] = np.clip(q[7:] + 0.1 * np.arange(1, robot.n_arm + 1), self._lower, self._upper)
        k = np.arange(robot.nv, dtype=float)
        v = 0.2 * np.cos(1.0 + k)
        tau = 0.5 * np.sin(2.0 + k)
        data = robot.create_data()
        h = m_w = None
        tau_pin = tau.copy()
        if self.n_wheels:   # the gyrostat: spinning wheels, motors on; the bus feels -A m - omega x A h
            A = self.hardware.axis_B
            h = 0.5 * self.hardware.capacity * np.cos(np.arange(self.n_wheels) + 0.5)
            m_w = 0.5 * self.hardware.max_torque * np.sin(np.arange(self.n_wheels) + 1.5)
            tau_pin[3:6] -= A @ m_w + np.cross(v[3:6], A @ h)
        a_pin = pin.aba(robot.model, data, q, v, tau_pin)
        err_a = np.abs(self.acceleration(q, v, tau, h, m_w) - a_pin).max() / np.abs(a_pin).max()
        err_c = np.abs(pin.centerOfMass(robot.model, data, q) - self.data.subtree_com[0]).max()
        if not (err_a <= _SAME_ROBOT_TOL and err_c <= _SAME_ROBOT_TOL):
            raise SpecError(
                f"the MJCF {self.path} is not the robot Pinocchio built from {robot.source}: the "
                f"accelerations differ by {err_a:.2e} (relative), the centres of mass by {err_c:.2e} m "
                "(joint order, frames, inertias, armature or damping differ); use plant.backend: pinocchio",
                key="plant.backend",
            )

    # -- state conversion ----------------------------------------------------------------------

    def _rotation(self, quat_wxyz: np.ndarray) -> np.ndarray:
        self._mj.mju_quat2Mat(self._R, quat_wxyz)
        return self._R.reshape(3, 3)

    def _set_state(self, q: np.ndarray, v: np.ndarray, h: np.ndarray | None = None) -> None:
        """Pinocchio ``(q, v)`` into ``data.qpos``/``data.qvel``; with wheels, their absolute axial
        momenta ``h`` (n_w,) [N m s] (None: zero) as the rotors' rates ``h / J - a . omega``, the
        rotor angles at zero (a symmetric rotor's angle enters nothing)."""
        d = self.data
        qpos, qvel = d.qpos, d.qvel
        qpos[0:3] = q[0:3]
        qpos[3] = q[6]
        qpos[4:7] = q[3:6]
        qpos[self._qadr] = q[7:]
        qvel[0:3] = self._rotation(qpos[3:7]) @ v[0:3]
        qvel[3:6] = v[3:6]
        qvel[self._dadr] = v[6:]
        if self.n_wheels:
            qpos[self._wqadr] = 0.0
            hw = self.hardware
            qvel[self._wdadr] = hw.wheel_speed(np.zeros(self.n_wheels) if h is None else h, v[3:6])

    def _wheel_momentum(self) -> np.ndarray:
        """(n_w,) the wheels' absolute axial momenta ``J (a . omega + Omega)`` [N m s] now."""
        hw = self.hardware
        return hw.rotor_inertia * (hw.axis_B.T @ self.data.qvel[3:6] + self.data.qvel[self._wdadr])

    def _get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``data.qpos``/``data.qvel`` as Pinocchio ``(q, v)`` (new arrays, unit quaternion)."""
        d = self.data
        qpos, qvel = d.qpos, d.qvel
        nq, nv = self.robot.nq, self.robot.nv
        q, v = np.empty(nq), np.empty(nv)
        q[0:3] = qpos[0:3]
        q[3:6] = qpos[4:7]
        q[6] = qpos[3]
        q[3:7] /= math.sqrt(float(q[3:7] @ q[3:7]))
        q[7:] = qpos[self._qadr]
        v[0:3] = self._rotation(qpos[3:7]).T @ qvel[0:3]
        v[3:6] = qvel[3:6]
        v[6:] = qvel[self._dadr]
        return q, v

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: np.ndarray | None = None,
                     motor: np.ndarray | None = None) -> np.ndarray:
        """(nv,) MuJoCo's ``qacc`` at ``(q, v)`` under ``ctrl = tau``, in Pinocchio's convention;
        with wheels, at their momenta ``h`` (n_w,) [N m s] under the motor torques ``motor``
        (n_w,) [N m] (None: zero)."""
        d = self.data
        self._set_state(q, v, h)
        self._command(tau, motor)
        self._mj.mj_forward(self.model, d)
        a = np.empty(self.robot.nv)
        a[0:3] = self._rotation(d.qpos[3:7]).T @ d.qacc[0:3] - np.cross(v[3:6], v[0:3])
        a[3:6] = d.qacc[3:6]
        a[6:] = d.qacc[self._dadr]
        return a

    # -- stepping -----------------------------------------------------------------------------

    def advance(self, q: np.ndarray, v: np.ndarray, dyn, decision, dt: float) -> PlantRecord:
        """Move the robot over one control period under ``decision.held.tau`` (on a bus with
        hardware, its thruster pulses and wheel motor torques)."""
        if self.bus is not None:
            return self.bus.advance(self, q, v, decision.held, dt)
        step = self.run(q, v, decision.held.tau, dt)
        return held_record(step.q, step.v, decision.held, step.substeps, step.limit_stopped)

    def run(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, duration: float) -> MultibodyStep:
        """Integrate ``duration`` [s] (a whole number of plant steps) under the held ``tau`` (nv,).

        Raises:
            DivergenceError: MuJoCo flagged a bad position, velocity or acceleration.
        """
        n = substeps_of(duration, self.h)
        self._set_state(q, v)
        self._command(tau)
        self._steps(n, self.h)
        q_next, v_next = self._get_state()
        return MultibodyStep(q_next, v_next, n, self._stopped(q_next))

    def pulsed_period(self, bus, q, v, tau, on, m_cmd, dt):
        """One control period on the bus hardware: the interface of
        :meth:`~breve.sim.plants.multibody.PinocchioPlant.pulsed_period`. The period is cut at
        every pulse edge (:func:`~breve.hardware.plant.pulse_pieces`) and each piece is flown with
        whole MuJoCo steps no longer than the plant step (``opt.timestep`` set per piece) under
        its thrust (the six bus actuators) and the rotor motors' torques, which MuJoCo applies
        between rotor and bus itself.

        Returns:
            (q, v, h, substeps, limited joints past their range at the end, the actuators' bus
            wrench integrated (6,), the motor torques integrated (n_w,)).
        """
        from breve.hardware.plant import pulse_pieces

        hw = self.hardware
        if hw is None or bus.hw.n_wheels != hw.n_wheels:
            raise ValueError("MujocoPlant.pulsed_period: the plant was built without these wheels "
                             "(give MujocoPlant(..., hardware=) the bus's layout)")
        A, B = hw.axis_B, hw.wrench_per_newton
        self._set_state(q, v, bus.h)
        substeps = 0
        wrench_dt = np.zeros(6)
        m_dt = np.zeros(hw.n_wheels)
        try:
            for length, firing in pulse_pieces(on, dt):
                thrust = B[:, firing] @ hw.max_force[firing]
                m = bus.limited_torque(m_cmd, self.data.qvel[3:6], self._wheel_momentum())
                tau[0:6] = thrust       # the motors' reaction on the bus is MuJoCo's, through the hinges
                self._command(tau, m)
                n = max(1, math.ceil(length / self.h - 1e-9))
                self._steps(n, length / n)
                substeps += n
                wrench_dt[0:3] += length * thrust[0:3]
                wrench_dt[3:6] += length * (thrust[3:6] - A @ m)
                m_dt += length * m
        finally:
            self.model.opt.timestep = self.h
        q_next, v_next = self._get_state()
        return q_next, v_next, self._wheel_momentum(), substeps, self._stopped(q_next), wrench_dt, m_dt

    def carried_state(self) -> dict:
        """What the plant carries to the next period: its time (for messages) and on bus hardware
        the wheels' state; MuJoCo's ``mjData`` is set from ``(q, v)`` and the wheels each period."""
        return {"t": self.t, "bus": None if self.bus is None else self.bus.carried_state()}

    def load_carried_state(self, state: dict) -> None:
        """Put back what :meth:`carried_state` took."""
        self.t = state["t"]
        if state["bus"] is not None:
            self.bus.load_carried_state(state["bus"])

    def _command(self, tau: np.ndarray, motor: np.ndarray | None = None) -> None:
        """``ctrl``: the robot's generalized force ``tau`` (nv,), then the rotor motors' torques
        (n_w,) [N m] (None: zero)."""
        ctrl = self.data.ctrl
        ctrl[:self.robot.nv] = tau
        if self.n_wheels:
            ctrl[self._wctrl] = 0.0 if motor is None else motor

    def _steps(self, n: int, h: float) -> None:
        """``n`` MuJoCo steps of ``h`` [s] from the state set, the divergence watch after them."""
        d = self.data
        self.model.opt.timestep = h
        d.qacc_warmstart[:] = 0.0  # the result is a function of the state and the command alone
        d.time = self.t
        self._mj.mj_step(self.model, d, nstep=n)
        messages = _take_messages() if _MUJOCO_MESSAGES else []
        if (self._warnings[self._bad_idx] != 1).any():
            self._diverged(messages)
        for message in messages:
            warnings.warn(f"MuJoCo, plant period at t = {self.t:.4f} s: {message}", MujocoWarning, stacklevel=3)
        self.t += n * h

    def _stopped(self, q: np.ndarray) -> int:
        """The limited arm joints past their range in ``q``."""
        if not self._limited:
            return 0
        theta = q[7:]
        return int(np.count_nonzero((theta < self._lower) | (theta > self._upper)))

    def _arm_warnings(self) -> None:
        """Set every warning counter to 1: a change of a bad-state one means a new warning, and
        MuJoCo prints (and logs to ``MUJOCO_LOG.TXT``) only the first of each kind, so nothing is
        printed or logged (a blown-up state goes on to raise others, e.g. mjWARN_INERTIA)."""
        self._warnings[:] = 1

    def _diverged(self, messages: list[str]) -> None:
        d = self.data
        flagged = ", ".join(f"{what} ({getattr(w, 'name', w)}, index {d.warning[w].lastinfo})"
                            for w, what in self._bad.items() if d.warning[w].number != 1)
        self._arm_warnings()
        err = DivergenceError(
            f"run diverged: MuJoCo flagged a NaN, Inf or huge (> 1e10) {flagged} in the plant period "
            f"starting at t = {self.t:.4f} s. MuJoCo's auto-reset would silently put the robot back at the "
            "model's default pose qpos0 (and a bad command is zeroed) and carry on; breve turns the "
            "auto-reset off and stops the run here"
            + "".join(f"; MuJoCo also said: {m}" for m in messages)
        )
        err.info = Divergence("mujoco", 0, -1, float("nan"))  # step -1: the mission loop fills in its own
        if hasattr(err.info, "detail"):  # the run's error record then carries this message
            err.info.detail = str(err)
        raise err
