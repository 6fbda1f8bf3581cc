"""Typed mission specification. Defaults live here and nowhere else.

Every model forbids unknown keys and rejects non-finite numbers; units are in the field
descriptions. ``MissionSpec`` is the root; YAML loading with file:line:col errors, layering
and ``--set`` overrides live in :mod:`breve.spec.loading`.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_serializer, model_validator

from breve.spec.schema_base import FiniteFloat, NonNegFloat, PositiveFloat, StrictModel
from breve.spec.bus_hardware import BusHardwareSpec
from breve.spec.navigation import NavigationSpec


class SimulationSpec(StrictModel):
    duration: PositiveFloat = Field(900.0, description="maximum simulated time [s]")
    termination: Literal["orbit_complete", "duration"] = Field(
        "orbit_complete", description="stop when the helix is complete (or at duration), or only at duration"
    )
    seed: Annotated[int, Field(ge=0)] = Field(0, description="seed of the run's numpy Generator")


def mount_offset_problem(mount: str, size, offset) -> str | None:
    """Why ``offset`` [m] (bus axes, from the mount face's centre) does not lie on the ``mount``
    face of a box of edge lengths ``size`` [m], or None when it does."""
    normal = 2 if mount == "top" else 0
    half = [float(x) / 2.0 for x in size]
    off = [float(x) for x in offset]
    if len(off) != 3 or off[normal] != 0.0 or any(abs(off[i]) > half[i] for i in range(3)):
        return (f"the mount offset {off} must lie on the {mount} face: its {'xyz'[normal]} component 0 and the "
                f"others within half the bus size ({half[0]:g}, {half[1]:g}, {half[2]:g}) m")
    return None


class BusSpec(StrictModel):
    """A box bus for a fixed-base arm description (``breve.model.BusBox``)."""

    mass: PositiveFloat = Field(..., description="bus mass [kg]")
    size: Annotated[list[PositiveFloat], Field(min_length=3, max_length=3)] = Field(
        ..., description="edge lengths along bus x, y, z [m]")
    mount: Literal["top", "side"] = Field(
        "side", description="the face the arm is mounted on: 'top' (+z, arm base z along bus z) or 'side' (+x, "
        "arm base z along bus x, as the shipped robots: the pointing axis, bus z, across the arm's base axis)")
    mount_offset: Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)] = Field(
        [0.0, 0.0, 0.0], description="where on the mount face the arm's root sits, from the face's centre, bus "
        "axes [m] (its component along the face's normal 0): off centre for an arm whose camera would sit on "
        "its first joint's axis")

    @model_validator(mode="after")
    def _offset_on_face(self):
        problem = mount_offset_problem(self.mount, self.size, self.mount_offset)
        if problem:
            raise ValueError(problem)
        return self


class RobotSpec(StrictModel):
    model: str = Field("ur3_box", description="shipped robot name or URDF/MJCF path")
    bus_frame: str | None = None
    ee_frame: str | None = None
    camera_frame: str | None = None
    initial_arm: list[FiniteFloat] | None = Field(None, description="initial joint angles [rad]; default nominal")
    lock_joints: dict[str, FiniteFloat | None] | None = Field(
        None, description="joints of the description to make rigid, name: value [rad or m] (null: the joint's "
        "neutral, 0): a gripper's fingers, a jaw; their bodies stay, welded to their parents"
    )

    camera_axis: Literal["+z", "-z", "+x", "-x", "+y", "-y"] | None = Field(
        None, description="the axis of camera_frame the camera looks along; null = +z (the optical convention)"
    )
    bus: BusSpec | None = Field(
        None, description="a box bus to carry a fixed-base arm description (mass, size, mount face); null = the "
        "shipped robot's bus, or a file's root body as the bus"
    )

    @model_serializer(mode="wrap")
    def _omit_unset(self, handler):
        # Left out of the dump while unset: a spec that uses neither dumps and hashes as before
        # the keys existed.
        data = handler(self)
        for key in ("lock_joints", "bus", "camera_axis"):
            if getattr(self, key) is None:
                data.pop(key, None)
        return data


class TargetSpec(StrictModel):
    mesh: str = Field(
        "satellite",
        description="'satellite' (the procedural reference), 'sphere', or an STL/OBJ/GLB file path",
    )
    radius: PositiveFloat = Field(1.0, description="radius of the 'sphere' target [m]")
    recentre: bool = Field(False, description="move a mesh's bounding-box centre to the origin")
    units: Literal["m", "cm", "mm", "in"] = Field(
        "m", description="length unit of a mesh file that says nothing of its own (STL, OBJ, PLY)")
    scale: PositiveFloat | None = Field(None, description="factor on a mesh file's coordinates (after units)")
    size: PositiveFloat | None = Field(
        None, description="longest extent of a mesh file's target [m] (then units only name the file's unit); "
        "exclusive with scale")

    @model_validator(mode="after")
    def _one_scale(self):
        if self.size is not None and self.scale is not None:
            raise ValueError("target.size sets the mesh's size on its own: give it without target.scale")
        return self

    @model_serializer(mode="wrap")
    def _omit_scale_defaults(self, handler):
        # units, scale and size are left out of the dump while at their defaults: a spec that does
        # not scale its target dumps (and hashes) exactly as before the keys existed; loading the
        # dump gives the defaults back.
        data = handler(self)
        for key, default in (("units", "m"), ("scale", None), ("size", None)):
            if data.get(key, default) == default:
                data.pop(key, None)
        return data


class CameraSpec(StrictModel):
    h_fov_deg: Annotated[float, Field(gt=0, lt=180, allow_inf_nan=False)] = Field(60.0, description="horizontal field of view [deg]")
    v_fov_deg: Annotated[float, Field(gt=0, lt=180, allow_inf_nan=False)] = Field(45.0, description="vertical field of view [deg]")
    n_rays_h: Annotated[int, Field(ge=1)] = Field(64, description="ray grid columns")
    n_rays_v: Annotated[int, Field(ge=1)] = Field(48, description="ray grid rows")
    near: PositiveFloat = Field(0.05, description="nearest counted hit along a ray [m]")
    far: PositiveFloat = Field(3.0, description="farthest counted hit along a ray [m]")

    @model_validator(mode="after")
    def _band(self):
        if not self.near < self.far:
            raise ValueError(f"near ({self.near}) must be below far ({self.far})")
        return self


class InspectionSpec(StrictModel):
    enabled: bool = Field(True, description="mark coverage during the mission")
    mark_every: Annotated[int, Field(ge=1)] = Field(10, description="steps between coverage markings")
    camera: CameraSpec = CameraSpec()


#: Default keep-out distance [m]; the default gate ``keep_out_min`` uses the same number.
KEEP_OUT_DISTANCE = 0.3


class KeepOutSpec(StrictModel):
    enabled: bool | None = Field(
        None, description="log the robot's minimum distance to the target (breve.inspection.keepout); "
        "null = as inspection.enabled"
    )
    distance: PositiveFloat = Field(
        KEEP_OUT_DISTANCE,
        description="keep-out limit [m] between any robot body and the target surface (0.3: the camera "
        "position error gate allows 0.2 m, plus 0.1 m for the bodies' primitive approximation); the "
        "default gate keep_out_min carries its own limit, equal to this default",
    )
    every: Annotated[int, Field(ge=1)] = Field(
        5, description="steps between distance computations, the value held in between (5: about 30 us a "
        "step on the reference mission, and the held value at most 8 mm above the every-step one)"
    )


class UncertaintySpec(StrictModel):
    enabled: bool = Field(False, description="master switch; nothing is drawn when false")
    camera_position_std: NonNegFloat = Field(0.0, description="camera position offset per axis [m]")
    camera_angle_std: NonNegFloat = Field(0.0, description="camera optical-axis tilt [rad]")
    state_position_std: NonNegFloat = Field(0.0, description="CoM position offset seen by guidance and control [m]")
    state_velocity_std: NonNegFloat = Field(0.0, description="CoM velocity offset seen by guidance and control [m/s]")
    force_std: NonNegFloat = Field(0.0, description="applied CoM force offset per axis, after saturation [N]")


class OrbitSpec(StrictModel):
    clearance: PositiveFloat = Field(1.0, description="orbit radius minus target bounding radius [m]")
    revolutions: PositiveFloat | Literal["auto"] = Field(
        5.0, description="helix turns about the polar axis, pole to pole; 'auto': the fewest whole turns "
        "(3-12) whose planned camera poses are predicted to pass the coverage gate (breve.guidance.plan)")
    tilt: FiniteFloat | Literal["auto"] = Field(
        0.0, description="tilt of the helix polar axis about world x [rad]; 'auto': the tilt (0 or pi/2) whose "
        "planned camera poses are predicted to pass the coverage gate first (breve.guidance.plan)")
    cruise_speed: PositiveFloat = Field(0.1, description="CoM speed along the helix [m/s]")
    max_acceleration: PositiveFloat | None = Field(
        0.005,
        description="bound on the CoM reference's centripetal and along-path acceleration [m/s^2]: the "
        "reference slows where the helix turns tightly (the poles) and stops smoothly at its end; the "
        "thrust this needs acts off the system CoM and loads the wheels; null = cruise everywhere",
    )


class StartupSpec(StrictModel):
    ramp_time: NonNegFloat = Field(20.0, description="time to ramp the reference speed up to cruise [s]")


class ScanAimSpec(StrictModel):
    """Options of ``guidance.camera.aim: scan`` (breve.guidance.scan)."""

    cone_deg: Annotated[float, Field(gt=0, le=60, allow_inf_nan=False)] = Field(
        30.0, description="half-angle of the cone about the bus's inward axis the camera axis stays in "
        "[deg] (30: the reference UR3 keeps s_min_J >= 0.087 on its boundary; 60 nears its singularity)",
    )
    rings: Annotated[int, Field(ge=1, le=20)] = Field(
        3, description="rings of candidate aims at cone_deg * i / rings, i = 1..rings (plus the inward axis)"
    )
    per_ring: Annotated[int, Field(ge=1, le=64)] = Field(8, description="candidate aims on each ring")
    replan_period: PositiveFloat = Field(
        3.0, description="time between re-plans [s], rounded to whole control periods (at least one)"
    )
    horizon: NonNegFloat = Field(
        3.0, description="candidates are scored from the planned pose this far ahead on the path [s]"
    )
    max_rate_deg: PositiveFloat = Field(6.0, description="slew rate limit of the aim relative to the bus [deg/s]")
    max_accel_deg: PositiveFloat = Field(
        3.0, description="slew acceleration limit of the aim relative to the bus [deg/s^2]"
    )
    score_rays_h: Annotated[int, Field(ge=1)] = Field(
        16, description="ray grid columns of the scoring frustum (same field of view and depth band as inspection.camera)"
    )
    score_rays_v: Annotated[int, Field(ge=1)] = Field(12, description="ray grid rows of the scoring frustum")


class CameraGuidanceSpec(StrictModel):
    standoff: PositiveFloat = Field(0.275, description="camera distance from the system CoM toward the target [m]")
    aim: Literal["inward", "scan"] = Field(
        "inward", description="'inward': the camera looks along the bus's inward axis at the aim point; "
        "'scan': the arm points it within guidance.camera.scan.cone_deg of that axis at the surface "
        "not yet seen (needs inspection.enabled)",
    )
    scan: ScanAimSpec = ScanAimSpec()

    @model_serializer(mode="wrap")
    def _omit_inward_defaults(self, handler):
        # The aim keys are left out while they are all defaults: a spec that does not use the scan
        # aim dumps (and hashes) exactly as before the key existed; loading the dump gives the
        # defaults back, so the round trip is unchanged.
        data = handler(self)
        if self.aim == "inward" and self.scan == ScanAimSpec():
            data.pop("aim", None)
            data.pop("scan", None)
        return data


class GuidanceSpec(StrictModel):
    orbit: OrbitSpec = OrbitSpec()
    startup: StartupSpec = StartupSpec()
    lookahead: PositiveFloat = Field(
        0.5, description="path lag [m] at which the reference stops advancing (monotone progress)"
    )
    camera: CameraGuidanceSpec = CameraGuidanceSpec()


Gain3 = FiniteFloat | list[FiniteFloat]


def _check_gain(value, n: int, name: str, allow_zero: bool = True):
    vals = [value] * n if not isinstance(value, list) else value
    if len(vals) != n:
        raise ValueError(f"'{name}' needs a number or a list of {n} numbers, got {len(vals)}")
    for x in vals:
        if not math.isfinite(x) or x < 0 or (not allow_zero and x == 0):
            raise ValueError(f"'{name}' entries must be finite and {'>= 0' if allow_zero else '> 0'}, got {x}")
    return value


class ComGainsSpec(StrictModel):
    K: FiniteFloat = Field(0.5, description="CoM stiffness [N/m]")
    D: FiniteFloat = Field(2.0, description="CoM damping [N s/m]")
    F_max: PositiveFloat = Field(2.0, description="CoM force saturation [N]")

    @field_validator("K", "D")
    @classmethod
    def _non_negative(cls, v, info):
        return _check_gain(v, 1, info.field_name)


class BusGainsSpec(StrictModel):
    K: Gain3 = Field(2.0, description="bus attitude stiffness on the quaternion-error vector [N m]")
    D: Gain3 = Field(2.0, description="bus rate damping [N m s]")

    @field_validator("K", "D")
    @classmethod
    def _vec3(cls, v, info):
        return _check_gain(v, 3, f"controller.base.gains.{info.field_name}")


class DerateSpec(StrictModel):
    gain: bool = Field(False, description="also scale the bus gains by the conditioning ramp")


class BaseControlSpec(StrictModel):
    gains: BusGainsSpec = BusGainsSpec()
    derate: DerateSpec = DerateSpec()
    torque_limit: PositiveFloat | None = Field(
        None, description="reaction-wheel torque limit per bus axis [N m]; null = none"
    )
    thrust_limit: PositiveFloat | None = Field(
        None, description="thruster force limit per bus axis [N]; null = none"
    )


class EEGainsSpec(StrictModel):
    K_pos: Gain3 = Field(20.0, description="camera position stiffness [N/m]")
    K_rot: Gain3 = Field(1.0, description="camera orientation stiffness on the quaternion-error vector [N m]")
    D_pos: Gain3 = Field(10.0, description="camera linear damping [N s/m]")
    D_rot: Gain3 = Field(0.2, description="camera angular damping [N m s]")

    @field_validator("K_pos", "K_rot", "D_pos", "D_rot")
    @classmethod
    def _vec3(cls, v, info):
        return _check_gain(v, 3, f"controller.ee.gains.{info.field_name}")


class IntegralSpec(StrictModel):
    enabled: bool = Field(False, description="add an integral of the camera position error (coordinated mode)")
    K_i: NonNegFloat = Field(0.0, description="camera position integral gain [N/(m s)], scaled by the ramp")
    limit: PositiveFloat = Field(0.05, description="anti-windup clamp on the integrated error, per axis [m s]")


class EEControlSpec(StrictModel):
    gains: EEGainsSpec = EEGainsSpec()
    integral: IntegralSpec = IntegralSpec()


class ConditioningSpec(StrictModel):
    low: NonNegFloat = Field(0.01, description="s_min_G at and below which the ramp is at floor")
    high: PositiveFloat = Field(0.05, description="s_min_G at and above which the ramp is 1")
    floor: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = Field(0.2, description="ramp floor, in (0, 1]")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.low < self.high:
            raise ValueError(f"low ({self.low}) must be below high ({self.high})")
        return self


class ReconstructionSpec(StrictModel):
    onset: PositiveFloat = Field(0.025, description="s_min_J below which the arm row is damped")
    lambda_max: NonNegFloat = Field(0.025, description="damping at s_min_J = 0")


class NullSpaceSpec(StrictModel):
    """The self-motion of a redundant arm (n = 7; ignored for n = 6). See breve.control.coordinated."""

    enable: bool = Field(True, description="pull the arm toward controller.arm.posture in the null space of the task")
    freeze_floor: NonNegFloat = Field(
        0.025, description="s_min_J below which the null-space basis is held (its kernel swings fast near a singularity)"
    )
    K: NonNegFloat = Field(1.0, description="posture stiffness on the null coordinate [1/s^2]")
    D: NonNegFloat = Field(2.0, description="posture damping on the null velocity [1/s]")


class ArmControlSpec(StrictModel):
    null_space: NullSpaceSpec = NullSpaceSpec()
    posture: list[FiniteFloat] | None = Field(
        None, description="posture reference [rad], one per arm joint; null = the mission's initial arm angles"
    )


class TaskRatesSpec(StrictModel):
    """The closed-loop rates asked of each task under ``controller.gains: auto``
    (:mod:`breve.control.tuning`). A rate is the task's damping rate ``mu`` [1/s] (an eigenvalue
    of ``M^-1 D``); its stiffness follows from ``damping_ratio`` (``omega = mu / (2 zeta)``, so
    at the default 1 both poles of each mode sit at ``mu / 2``). Rates past what the control
    period resolves are lowered to it, and ``breve check``/``breve tune`` say so."""

    com: PositiveFloat = Field(0.5, description="CoM channel damping rate [1/s] (D = m mu)")
    bus: PositiveFloat = Field(5.0, description="bus attitude damping rate [1/s]")
    camera_position: PositiveFloat = Field(5.0, description="camera position damping rate [1/s]")
    camera_rotation: PositiveFloat = Field(5.0, description="camera rotation damping rate [1/s]")
    null: PositiveFloat = Field(2.0, description="null-space posture damping rate [1/s] (n = 7)")
    damping_ratio: PositiveFloat = Field(1.0, description="damping ratio zeta of every task's modes")


#: How the digital controller discretises its damping (the registered reduced-velocity step
#: whose nominal-model motion the command reproduces; see ``breve.control.digital``).
DAMPING_LAWS = {
    "explicit": "explicit_euler",
    "implicit": "imex_euler",
    "implicit_pd": "implicit_pd",
    "explicit_substeps": "explicit_euler_substeps",
}


class ControllerSpec(StrictModel):
    dt: PositiveFloat = Field(0.03, description="control period [s]: the command is held over it")
    damping: Literal["explicit", "implicit", "implicit_pd", "explicit_substeps"] = Field(
        "implicit",
        description="discretisation of the damping: 'explicit' (sampled law, stable iff dt mu_max < 2), "
        "'implicit' (command of (M + dt D) dv = dt RHS, stable for any dt mu), 'implicit_pd' "
        "(damping and stiffness implicit), 'explicit_substeps' (N explicit substeps, a reference)",
    )
    damping_options: dict[str, FiniteFloat | int | str | bool] = Field(
        default_factory=dict, description="options of the damping law (explicit_substeps: substeps)"
    )
    delay: Annotated[int, Field(ge=0, le=1)] = Field(
        0, description="computation delay [control periods]: 1 holds each command from the next period on"
    )
    mode: Literal["coordinated", "base", "com"] = Field(
        "coordinated", description="full bus + camera law, bus attitude only (diagnostic), or CoM only"
    )
    gains: Literal["spec", "auto"] = Field(
        "spec", description="'spec': the diagonal gains below (com, base.gains, ee.gains, arm.null_space); 'auto': "
        "inertia-shaped gains from controller.rates, lowered to what controller.dt resolves (breve.control.tuning)",
    )
    rates: TaskRatesSpec = TaskRatesSpec()
    com: ComGainsSpec = ComGainsSpec()
    base: BaseControlSpec = BaseControlSpec()
    ee: EEControlSpec = EEControlSpec()
    arm: ArmControlSpec = ArmControlSpec()
    conditioning: ConditioningSpec = ConditioningSpec()
    reconstruction: ReconstructionSpec = ReconstructionSpec()
    v_max: PositiveFloat = Field(50.0, description="joint rate clip of the reduced plant [rad/s]")
    joint_limit_clip: bool = Field(True, description="reduced plant: stop joints at their position limits")

    @property
    def damping_law_name(self) -> str:
        """Registered name of the reduced-velocity step behind ``damping``."""
        return DAMPING_LAWS[self.damping]

    @model_serializer(mode="wrap")
    def _omit_arm_defaults(self, handler):
        # ``arm`` is left out of the dump while all defaults (it acts only on redundant arms): a
        # spec that does not touch it dumps and hashes as before the key existed; loading the
        # dump gives the defaults back.
        data = handler(self)
        if self.arm == ArmControlSpec():
            data.pop("arm", None)
        if self.gains == "spec":  # the same for the automatic gains' keys
            data.pop("gains", None)
            if self.rates == TaskRatesSpec():
                data.pop("rates", None)
        return data


class PlantSpec(StrictModel):
    model: Literal["multibody", "reduced"] = Field(
        "multibody",
        description="'multibody': the robot's free-flying dynamics under the held commands; 'reduced': "
        "the seed system's plant, the controller's own discretised closed loop at the control period",
    )
    backend: Literal["pinocchio", "mujoco"] = Field(
        "pinocchio",
        description="multibody plant engine: ABA on the robot's Pinocchio model with a Lie-group RK4 (compiled), "
        "or MuJoCo on the robot's MJCF",
    )
    dt: PositiveFloat | None = Field(
        None, description="plant step [s], dividing controller.dt; null = the backend's default (see README)"
    )
    integrator: Literal["rk4", "euler", "implicitfast"] | None = Field(
        None, description="plant integrator; null = rk4. pinocchio: rk4 or euler (semi-implicit); mujoco: any"
    )
    momentum_projection: bool = Field(
        True, description="reduced plant only: re-impose the integrated CoM velocity at the new configuration"
    )


class ResourcesSpec(StrictModel):
    isp: PositiveFloat = Field(
        220.0, description="thruster specific impulse [s] (220 s: hydrazine monopropellant; cold-gas "
        "nitrogen is ~70 s); propellant burnt = per-axis impulse / (isp g0), one thruster per bus axis each way",
    )
    wheel_capacity: PositiveFloat | None = Field(
        0.05, description="reaction-wheel angular momentum capacity per bus axis [N m s]; null = none"
    )


#: Default ``logging.out_dir``: the one folder under which everything breve writes by default goes
#: (run directories, ``stability/<name>/``, ``baselines/``, the examples' runs); git ignores ``/runs/``.
RUNS_DIR = "runs"


class LoggingSpec(StrictModel):
    segment_steps: Annotated[int, Field(ge=1)] = Field(500, description="steps per published Parquet segment")
    out_dir: str = Field(RUNS_DIR, description="parent folder of run directories (and of the default "
                         "outputs of breve stability, breve baseline and the examples)")


class GateSpec(StrictModel):
    name: str
    signal: str
    reduction: Literal["mean", "p99", "max", "min", "final", "frac_below", "frac_above", "rms"]
    threshold: FiniteFloat | None = Field(None, description="threshold of frac_below / frac_above")
    op: Literal["<", "<=", ">", ">="] | None = Field(None, description="pass when value op limit; null = report only")
    limit: FiniteFloat | None = None
    unit: str = ""
    label: str = ""
    window_start: NonNegFloat | None = Field(
        None, description="this gate's own window start [s] (0: the whole log, end included); null = metrics.window_start"
    )

    @model_validator(mode="after")
    def _consistent(self):
        if self.reduction in ("frac_below", "frac_above") and self.threshold is None:
            raise ValueError(f"gate '{self.name}': reduction {self.reduction} needs a threshold")
        if (self.op is None) != (self.limit is None):
            raise ValueError(f"gate '{self.name}': give both op and limit, or neither")
        return self


def _default_gates() -> list[GateSpec]:
    return [
        GateSpec(name="camera_position_error_p99", signal="pe_err", reduction="p99", op="<", limit=0.2,
                 unit="m", label="camera position error, 99th percentile"),
        # Against the visible area (breve.inspection.visibility): a real model's hidden surfaces
        # count in the total, which no camera can reach; the total's fraction is reported below.
        GateSpec(name="coverage_final", signal="coverage_visible", reduction="final", op=">", limit=0.99,
                 unit="", label="inspected fraction of the visible area at the end"),
        GateSpec(name="coverage_total_final", signal="coverage", reduction="final", unit="",
                 label="inspected fraction of the total area at the end"),
        GateSpec(name="camera_position_error_max", signal="pe_err", reduction="max", op="<", limit=0.2,
                 unit="m", label="camera position error, max over the whole log", window_start=0.0),
        GateSpec(name="bus_pointing_error_p99", signal="z_b_err_deg", reduction="p99", unit="deg",
                 label="bus pointing error, 99th percentile"),
        GateSpec(name="bus_pointing_error_max", signal="z_b_err_deg", reduction="max", op="<", limit=1.0,
                 unit="deg", label="bus pointing error, max over the whole log", window_start=0.0),
        # Whether the mission is inspecting at all: a camera whose optical axis is 5 deg off its
        # aim for more than 1 % of the scored window does not look where the plan looks (a tenth of
        # the default 45 deg vertical field of view; measured 0.0021-0.037 deg on every shipped
        # and real-target mission, 55 deg on an arm whose camera frame was its gripper's).
        GateSpec(name="camera_axis_error_p99", signal="z_e_err_deg", reduction="p99", op="<", limit=5.0,
                 unit="deg", label="camera axis error, 99th percentile"),
        GateSpec(name="camera_axis_error_max", signal="z_e_err_deg", reduction="max", unit="deg",
                 label="camera axis error, max"),
        GateSpec(name="com_error_p99", signal="pc_err", reduction="p99", unit="m",
                 label="CoM position error, 99th percentile"),
        GateSpec(name="com_error_max", signal="pc_err", reduction="max", unit="m",
                 label="CoM position error, max"),
        GateSpec(name="wheel_torque_max", signal="wheel_torque_B", reduction="max", unit="N m",
                 label="reaction-wheel torque held, max norm over the whole log", window_start=0.0),
        GateSpec(name="near_singular_fraction", signal="s_min_J", reduction="frac_below", threshold=0.025,
                 unit="", label="fraction of steps with s_min_J below 0.025"),
        # What the number means depends on controller.damping: breve.run puts that in the row's
        # note (breve.control.digital.dt_mu_max_note), so the label does not claim one law's limit.
        GateSpec(name="dt_mu_max_peak", signal="dt_mu_max", reduction="max", unit="",
                 label="peak dt * mu_max"),
        # Resources (breve.sim.resources): cumulative, so "final" is the mission's total.
        GateSpec(name="delta_v_total", signal="delta_v", reduction="final", unit="m/s",
                 label="thruster delta-v, whole mission", window_start=0.0),
        GateSpec(name="propellant_total", signal="propellant", reduction="final", unit="kg",
                 label="propellant burnt (per-axis thrusters, resources.isp), whole mission", window_start=0.0),
        GateSpec(name="impulse_total", signal="impulse", reduction="final", unit="N s",
                 label="thruster impulse |f_B| dt, whole mission", window_start=0.0),
        GateSpec(name="wheel_momentum_max", signal="wheel_momentum_B", reduction="max", unit="N m s",
                 label="reaction-wheel momentum, max norm over the whole log", window_start=0.0),
        # Flyability. The wheels' momentum J Omega over their capacity J Omega_max is also their
        # speed over its limit (one gate for both): per wheel on a bus with hardware (bus.wheels),
        # per axis against resources.wheel_capacity on the idealised bus (0 when that is null).
        # The idealised reference bus reaches 6.53x; the flyable one 0.159 (README).
        GateSpec(name="wheel_momentum_capacity", signal="wheel_momentum_fraction", reduction="max", op="<",
                 limit=1.0, unit="", label="reaction-wheel momentum (= speed) over its capacity, max over the "
                 "wheels and the whole log", window_start=0.0),
        # A thruster firing more than half the time does the wheels' job (our limit; the flyable
        # reference mission's busiest thruster: 0.26).
        GateSpec(name="thruster_duty_max", signal="thruster_duty", reduction="final", op="<", limit=0.5, unit="",
                 label="largest thruster's share of the mission it fired", window_start=0.0),
        # What the actuators could not give of the law's bus wrench: the allocation's residual on
        # a bus with hardware (9.2e-17 N, 3.4e-17 N m at most on the reference mission, where every
        # wrench was feasible), what the per-axis limits clipped on the idealised bus.
        GateSpec(name="allocation_force_residual_max", signal="allocation_force_residual", reduction="max",
                 op="<", limit=1e-4, unit="N", label="bus force asked and not given, max over the whole log",
                 window_start=0.0),
        GateSpec(name="allocation_torque_residual_max", signal="allocation_torque_residual", reduction="max",
                 op="<", limit=1e-5, unit="N m", label="bus torque asked and not given, max over the whole log",
                 window_start=0.0),
        # The fired impulse is propellant x Isp g0: within the budget's impulse iff within the budget.
        GateSpec(name="propellant_budget", signal="propellant_fraction", reduction="final", op="<", limit=1.0,
                 unit="", label="propellant burnt over bus.propellant_mass (the impulse over the budget's)",
                 window_start=0.0),
        # Keep-out (breve.inspection.keepout): limit = keep_out.distance's default.
        GateSpec(name="keep_out_min", signal="keep_out_distance", reduction="min", op=">",
                 limit=KEEP_OUT_DISTANCE, unit="m",
                 label="robot-to-target distance, min over bodies and the whole log", window_start=0.0),
    ]


class MetricsSpec(StrictModel):
    window_start: NonNegFloat = Field(60.0, description="steps before this time [s] are logged but not scored")
    gates: list[GateSpec] = Field(default_factory=_default_gates)


class MissionSpec(StrictModel):
    """Root of a mission specification."""

    name: str = Field("mission", description="human-readable name of the mission")
    simulation: SimulationSpec = SimulationSpec()
    robot: RobotSpec = RobotSpec()
    target: TargetSpec = TargetSpec()
    inspection: InspectionSpec = InspectionSpec()
    keep_out: KeepOutSpec = KeepOutSpec()
    uncertainty: UncertaintySpec = UncertaintySpec()
    guidance: GuidanceSpec = GuidanceSpec()
    controller: ControllerSpec = ControllerSpec()
    plant: PlantSpec = PlantSpec()
    logging: LoggingSpec = LoggingSpec()
    metrics: MetricsSpec = MetricsSpec()
    resources: ResourcesSpec = ResourcesSpec()
    bus: BusHardwareSpec = BusHardwareSpec()
    navigation: NavigationSpec = NavigationSpec()

    @property
    def scored_gates(self) -> list[GateSpec]:
        """The gates a run is scored on: ``metrics.gates``, and with navigation on its two
        (the attitude and position estimates' errors, ``navigation.*_error_limit``), and with
        ``navigation.control`` and the keep-out on, the keep-out the estimate keeps
        (``navigation.keep_out_sigmas``)."""
        if not self.navigation.enabled:
            return list(self.metrics.gates)
        nav = self.navigation
        keep_out_on = self.inspection.enabled if self.keep_out.enabled is None else self.keep_out.enabled
        kept = [GateSpec(name="nav_keep_out_margin_min", signal="nav_keep_out_margin", reduction="min", op=">",
                         limit=0.0, unit="m", window_start=0.0,
                         label=f"robot-to-target distance on the estimate less {nav.keep_out_sigmas:g} sigma of the "
                         "CoM estimate, over keep_out.distance, min")] if nav.control and keep_out_on else []
        return [*self.metrics.gates, *kept,
                GateSpec(name="nav_attitude_error_p99", signal="nav_attitude_error_deg", reduction="p99", op="<",
                         limit=nav.attitude_error_limit, unit="deg", label="attitude estimate's error, 99th percentile"),
                GateSpec(name="nav_position_error_p99", signal="nav_position_error", reduction="p99", op="<",
                         limit=nav.position_error_limit, unit="m",
                         label="CoM position estimate's error, 99th percentile")]

    @model_serializer(mode="wrap")
    def _omit_ideal_bus(self, handler):
        # A spec on the idealised bus actuators dumps (and hashes) as before bus hardware existed;
        # one without navigation, as before navigation existed.
        data = handler(self)
        if not self.bus.enabled:
            data.pop("bus", None)
        if not self.navigation.enabled:
            data.pop("navigation", None)
        return data

    @model_validator(mode="after")
    def _hardware_owns_its_limits(self):
        # With thrusters and wheels, their own limits, Isp and capacity apply; the idealised keys
        # that say the same thing would be silently ignored, so they are refused.
        if not self.bus.enabled:
            return self
        base = self.controller.base
        for key, value in (("controller.base.thrust_limit", base.thrust_limit),
                           ("controller.base.torque_limit", base.torque_limit)):
            if value is not None:
                raise ValueError(f"{key}: bus.thrusters and bus.wheels carry their own limits; leave {key} null")
        defaults = ResourcesSpec()
        for key in ("isp", "wheel_capacity"):   # a dumped spec carries the defaults: only a change is refused
            if getattr(self.resources, key) != getattr(defaults, key):
                raise ValueError(f"resources.{key}: with bus hardware each thruster has its isp and each wheel its "
                                 f"capacity (rotor_inertia x max_speed_rpm); drop resources.{key}")
        if self.plant.model != "multibody":
            raise ValueError("bus.thrusters / bus.wheels fly on plant.model: multibody (pinocchio or mujoco); "
                             "the seed's reduced plant has no wheel state")
        return self

    @model_validator(mode="after")
    def _navigation_control_needs_navigation(self):
        if self.navigation.control and not self.navigation.enabled:
            raise ValueError("navigation.control: the controller can act on the estimate only with "
                             "navigation.enabled true")
        return self

    @model_validator(mode="after")
    def _scan_needs_coverage(self):
        if self.guidance.camera.aim == "scan" and not self.inspection.enabled:
            raise ValueError("guidance.camera.aim: 'scan' aims at the area not yet seen, which needs the "
                             "coverage map: set inspection.enabled true (or aim: inward)")
        return self

    @model_validator(mode="after")
    def _periods(self):
        dt = self.controller.dt
        if dt > self.simulation.duration:
            raise ValueError(f"controller.dt ({dt} s) must not exceed simulation.duration ({self.simulation.duration} s)")
        plant = self.plant
        if plant.model == "reduced":
            if plant.dt is not None and plant.dt != dt:
                raise ValueError(f"plant.dt ({plant.dt} s): the reduced plant steps at the control period "
                                 f"controller.dt ({dt} s); leave plant.dt null")
            if plant.integrator is not None:
                raise ValueError("plant.integrator: the reduced plant has no integrator of its own (it is "
                                 "the controller's discretised loop); set controller.damping, leave plant.integrator null")
            if self.controller.delay:
                raise ValueError("controller.delay: the reduced plant is the controller's own loop and has no "
                                 "held command to delay; use plant.model: multibody")
            if plant.backend != "pinocchio":
                raise ValueError("plant.backend: the reduced plant has no backend; use plant.model: multibody for mujoco")
        else:
            if plant.dt is not None:
                ratio = dt / plant.dt
                if plant.dt > dt or abs(ratio - round(ratio)) > 1e-9 * ratio:
                    raise ValueError(f"plant.dt ({plant.dt} s) must divide controller.dt ({dt} s) a whole number of times")
            if plant.backend == "pinocchio" and plant.integrator == "implicitfast":
                raise ValueError("plant.integrator: 'implicitfast' is MuJoCo's; the pinocchio backend has rk4 and euler")
        return self
