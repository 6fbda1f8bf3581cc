"""Preflight: what a spec predictably gets wrong, said before it runs (``breve check``, ``breve run``).

These are warnings, not errors: the spec is valid and will run, but its outcome is predictable
from the spec and the initial state alone:

* a damping law with ``dt * mu`` past its own stability limit in a mode at the initial state
  (``DampingLaw.stability_limit``: 2 explicit, 2 N for N explicit substeps, none for the implicit
  laws): that mode's error is multiplied by the law's ``amplification`` (``1 - dt mu < -1``
  explicit: a period-2 ripple that only the actuator limits can bound; far past, a divergence);
* a mission that ends before the scoring window starts: no step is scored, the gated rows read
  n/a and the scorecard fails;
* an orbit that cannot complete within ``simulation.duration`` at the reference's speed profile:
  coverage is judged on a partial sweep;
* a value that reads like a unit slip: a control period of a second or more (milliseconds typed
  as seconds: ``controller.dt: 30``), a field of view of a few degrees (radians typed as degrees:
  ``inspection.camera.h_fov_deg: 1.05``), an orbit tilt past a full turn (degrees typed as radians).

Two things are errors instead (:func:`preflight` raises them, for ``breve check`` and ``breve
run`` alike), because the run could only be meaningless:

* a mission that starts inside the keep-out distance: the robot's bodies at the initial state
  nearer the target's surface than ``keep_out.distance`` (or inside the target, whether or not
  the keep-out is logged), measured by :mod:`breve.inspection.keepout`;
* a control period of a second or more (:data:`SLOW_DT`) that is also longer than
  :data:`MAX_DT_FRACTION` of the mission: fewer than ten commands, each held for seconds (a short
  test mission at the reference's 0.03 s, three steps, is not refused).
"""

from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from breve._kept import Kept
from breve.errors import SpecError


#: Past this modulus of the damping law's multiplier a mode grows so fast that the actuator
#: limits cannot hold it: the reference mission's gains with explicit damping (camera rotation at
#: dt mu = 33.5, multiplier -32.5) diverge within 1.5 s; the legacy spec's bus mode (-2.86) is
#: held by the wheel torque limit. (Explicit: |1 - dt mu| > 9 is dt mu > 10.)
DIVERGENT_MULTIPLIER = 9.0


#: A control period of :data:`SLOW_DT` or more past this fraction of ``simulation.duration`` is
#: refused: the mission would get fewer than ten commands (``controller.dt: 30`` on a 60 s
#: mission: two).
MAX_DT_FRACTION = 0.1
#: A control period of this many seconds or more is warned of: a free flyer's attitude loop runs
#: at tens of hertz (the reference: 0.03 s), so ``30`` is most likely milliseconds.
SLOW_DT = 1.0
#: A field of view below this many degrees is warned of: it is a valid angle in radians (below
#: 180 deg), and an inspection camera's field is tens of degrees (the default: 60 x 45).
NARROW_FOV_DEG = math.pi


class PreflightWarning(UserWarning):
    """A valid spec whose outcome is predictable (the text of a :func:`preflight_warnings` line);
    ``breve.run`` warns with it before the loop starts, ``breve check`` prints the same lines."""


def preflight(spec, setup, robot, target) -> list[str]:
    """The checks ``breve check`` and ``breve run`` make on a prepared mission
    (``breve.sim.loop.prepare``) before it runs: raise what would make the run meaningless,
    return the warnings (:func:`preflight_warnings`).

    Raises:
        SpecError: a control period of :data:`SLOW_DT` or more that is longer than
            :data:`MAX_DT_FRACTION` of the mission, an arm that starts at a singularity
            (:func:`start_conditioning`), or a robot that starts inside the keep-out distance (:func:`start_clearance`), naming the
            key to change and the numbers.
    """
    dt, duration = spec.controller.dt, spec.simulation.duration
    if dt >= SLOW_DT and dt > MAX_DT_FRACTION * duration:
        raise SpecError(f"a control period of {dt:g} s gives the {duration:g} s mission only "
                        f"{int(duration // dt + 1e-9)} commands (a period of {SLOW_DT:g} s or more may be at most "
                        f"{MAX_DT_FRACTION:g} of simulation.duration, {MAX_DT_FRACTION * duration:g} s); "
                        f"controller.dt is in seconds: {dt:g} ms is controller.dt={dt / 1000:g}", key="controller.dt")
    start_conditioning(spec, setup, robot)
    start_clearance(spec, setup, robot, target)
    about_target = target_warnings(spec, target)
    camera_band_reach(spec, setup, robot, target, hints=about_target)
    keep = path_keep_out(setup, robot, target) if setup.keep_out is not None else None
    rates = setup.controller.law.rates  # controller.gains: auto: what the period cannot give
    return (preflight_warnings(spec, setup, robot) + about_target + visibility_warnings(spec, setup)
            + start_line_of_sight(spec, setup, robot, target)
            + path_keep_out_warnings(spec, keep) + (rates.lines() if rates is not None else []))


#: Every how many samples of the path table (20001 on a mission) the path keep-out bound is taken.
PATH_KEEP_OUT_STRIDE = 10


@dataclass(frozen=True)
class PathKeepOut:
    """The keep-out the planned path can promise before it flies (:func:`path_keep_out`).

    Attributes:
        bound: lower bound [m] of the robot's distance to the target along the path, with the CoM
            on the path and the arm as at the start.
        at: where it is least, as a fraction of the path length.
        reach: how far the robot's keep-out bodies reach from its system CoM at the start [m];
            body: the farthest one.
    """

    bound: float
    at: float
    reach: float
    body: str

    def as_dict(self) -> dict:
        return {"bound_m": self.bound, "at_fraction": self.at, "robot_reach_m": self.reach, "reach_body": self.body}


def path_keep_out(setup, robot, target) -> PathKeepOut:
    """A lower bound of the keep-out distance the mission will fly, from the target's geometry and
    the robot's reach: every point of the robot is within ``reach`` of its system CoM
    (:func:`breve.inspection.keepout.robot_reach`, at the start configuration), so with the CoM
    at a path point ``p`` the robot is at least ``d(p) - reach`` from the target, ``d`` the
    surface's distance (:func:`breve.inspection.keepout.nearest_ball`). Taken at every
    :data:`PATH_KEEP_OUT_STRIDE`-th path sample, less half the samples' spacing (the most the
    distance can fall between two of them). Measured: 0.666 m against the 0.689 m flown on the
    reference mission, 0.544 against 0.669 m with the UR5 (``ur5_box``), 0.667 against 0.686 m on
    the Juno model at 3.5 m. It does not know how the arm moves in flight or how far the CoM lags
    its path (camera position error max 0.47 mm on the reference mission)."""
    from breve.inspection.keepout import nearest_ball, robot_reach

    g = setup.guidance
    reach, body = robot_reach(robot, setup.q0)
    pts = np.asarray(g.helix.points_W)[::PATH_KEEP_OUT_STRIDE]
    s = np.asarray(g.helix.s_table)[::PATH_KEEP_OUT_STRIDE]
    # a campaign's cases mostly share the target, the path and the reach: the least is kept by them
    fingerprint = getattr(target, "fingerprint", None)
    key = None if fingerprint is None else (fingerprint(), pts.tobytes(), reach)
    d, i, _ = _PATH_LEAST.get(key, lambda: nearest_ball(target, pts, reach))
    half_gap = 0.5 * float(np.max(np.diff(s))) if len(s) > 1 else 0.0
    return PathKeepOut(float(d) - half_gap, float(s[i] / g.length), reach, body)


#: :func:`path_keep_out`'s least distance by (target, path samples, reach), the last few in this
#: process (~10 ms each on the reference mission, 30-55 ms on the NASA models at 3 m).
_PATH_LEAST: Kept[tuple] = Kept(4)


def path_keep_out_warnings(spec, k: PathKeepOut | None) -> list[str]:
    """A line when :func:`path_keep_out`'s bound ``k`` is under ``keep_out.distance`` (None: the
    keep-out is not logged): the orbit passes too near some part of the target for the robot's
    reach."""
    if k is None:
        return []
    limit, clearance = spec.keep_out.distance, spec.guidance.orbit.clearance
    if k.bound >= limit:
        return []
    # the bound grows a little slower than the clearance (0.988 m per m on the reference orbit):
    # the shortfall with 10 % to spare, rounded up to the centimetre
    proposed = math.ceil(round((clearance + 1.1 * (limit - k.bound)) * 100.0, 6)) / 100.0
    return [f"the planned path passes {k.bound + k.reach:.3g} m from the target's surface at {100 * k.at:.0f} % of "
            f"its length and the robot reaches {k.reach:.3g} m from its CoM (its {k.body} body): it may come "
            f"{k.bound:.3g} m from the target, inside keep_out.distance = {limit:g} m; raise "
            f"guidance.orbit.clearance (now {clearance:g} m) to {proposed:g} m or more"]


def visibility_warnings(spec, setup) -> list[str]:
    """A line when no camera on the mission's band sees any of the target
    (:mod:`breve.inspection.visibility`): the coverage gate, read against the visible area, then
    cannot pass, whatever the mission does."""
    vis = None if setup.coverage is None else setup.coverage.visibility
    if vis is None or vis.visible_area > 0.0:
        return []
    return [f"no camera on the mission's band (the sphere of radius {vis.band_radius:.3g} m its camera flies on) "
            f"sees any of the target within inspection.camera's depth band ({vis.near:g}-{vis.far:g} m): the "
            "coverage gate cannot pass; check the target's size and units (target.size, target.units) and "
            "guidance.orbit.clearance"]


#: :func:`start_clearance`'s nearest body at the start, ``(distance [m], body name)``, by (robot,
#: start configuration, target), the last few in this process.
_START_NEAREST: Kept[tuple] = Kept(4)

#: Slack [m] of the start's keep-out test: coal's distance is good to ~2e-6 m at the reference
#: mission's scale (:data:`breve.inspection.keepout.BOUND_SLACK`), so a clearance this message
#: proposes (rounded up to the millimetre) passes it.
START_SLACK = 1e-6


def start_conditioning(spec, setup, robot) -> float:
    """``s_min_J`` (the smallest singular value of the camera's Jacobian J_e) at the mission's
    start; raises where it is below ``controller.reconstruction.onset``: the arm starts at a
    singularity, where one direction of the camera task has (almost) no joint motion, the law
    damps the arm row and holds its null-space basis from the first step. Example-robot-data's
    Unitree Z1 on its own base starts at 1.2e-4 (its camera on its first joint's axis) and
    diverges at either gains.

    Raises:
        SpecError: below the onset, naming ``guidance.camera.standoff`` and the ways out."""
    from breve.dynamics import circumcentroidal

    s_min_J = float(circumcentroidal(robot, setup.q0, setup.v0).s_min_J)
    onset = spec.controller.reconstruction.onset
    if s_min_J < onset:
        raise SpecError(f"the arm starts at a singularity: s_min_J = {s_min_J:.3g} at the start, below "
                        f"controller.reconstruction.onset ({onset:g}), where the camera task loses a direction "
                        "(a camera on one of the arm's joint axes, as an arm on its own base or at the centre of a "
                        "bus's top face): change the standoff, mount the arm elsewhere (robot.bus, "
                        "robot.bus.mount_offset) or give robot.initial_arm near a better-conditioned solution",
                        key="guidance.camera.standoff")
    return s_min_J


def start_clearance(spec, setup, robot, target) -> float:
    """The robot's minimum distance [m] to the target's surface at the initial state (every keep-out
    body, :meth:`breve.inspection.keepout.KeepOut.brute`); a SpecError when it is below
    ``keep_out.distance`` with the keep-out logged (``keep_out.enabled``, by default as
    ``inspection.enabled``), or below 0 (inside the target) in any case.

    The message proposes the clearance at which the start is clear: a larger
    ``guidance.orbit.clearance`` moves the start outward along its radius from the target centre
    (the helix is centred there) with the same attitude and arm, so the robot is shifted rigidly
    along that radius until the distance reaches the limit. Each shift is the missing distance,
    which the distance (1-Lipschitz in the shift) cannot outgrow: the first clear shift is found,
    not a later one.
    """
    import pinocchio as pin

    from breve.inspection.keepout import KeepOut
    from breve.model.fingerprint import robot_fingerprint

    keep_out = setup.keep_out or KeepOut(robot, target)
    data = robot.create_data()

    def nearest(shift: float):
        q = setup.q0.copy()
        q[:3] += shift * radial
        pin.forwardKinematics(robot.model, data, q)
        res = keep_out.brute(data)
        return res.distance, keep_out.names[res.body]

    com = pin.centerOfMass(robot.model, data, setup.q0)
    radial = com / max(float(np.linalg.norm(com)), 1e-12)
    # a campaign's cases mostly share the robot, its start and the target: the start's distance is
    # kept by them (every body's exact distance, ~4 ms on the reference mission)
    fingerprint = getattr(target, "fingerprint", None)
    key = None if fingerprint is None else (robot_fingerprint(robot), setup.q0.tobytes(), fingerprint())
    d, body = _START_NEAREST.get(key, lambda: nearest(0.0))
    limit = spec.keep_out.distance if setup.keep_out is not None else 0.0
    if d >= limit - START_SLACK:
        return d
    shift, d_shift = 0.0, d
    for _ in range(100):
        if d_shift >= limit - START_SLACK:
            break
        shift += limit - d_shift
        d_shift = nearest(shift)[0]
    clearance = spec.guidance.orbit.clearance
    proposed = math.ceil(round((clearance + shift) * 1000.0, 6)) / 1000.0
    where = (f"{-d:.3g} m inside the target (its {body} body at signed distance {d:.3g} m)" if d < 0 else
             f"{d:.3g} m from the target's surface (its {body} body), inside keep_out.distance = {limit:g} m")
    goal = f"keep_out.distance = {limit:g} m" if limit > 0 else "the surface"
    raise SpecError(f"the robot starts {where}: raise guidance.orbit.clearance (now {clearance:g} m) to "
                    f"{proposed:g} m or more, where the start clears {goal} (or lower guidance.camera.standoff, "
                    f"now {spec.guidance.camera.standoff:g} m)", key="guidance.orbit.clearance")


#: Longest extents [m] outside which a mesh target reads like a unit or scale slip: the robots
#: breve ships inspect spacecraft of a few metres (the reference satellite: 3.6 m) from a 3 m
#: camera band; CAD and 3D-print exports are often in millimetres, centimetres, inches or
#: arbitrary units (NASA's models: about 100 units across).
PLAUSIBLE_EXTENT_M = (0.3, 30.0)
#: A file mesh's bounding-box centre this far from the origin, as a fraction of its extent, gets a
#: hint to use ``target.recentre`` (the helix is centred at the origin).
OFF_CENTRE_FRACTION = 0.1


def target_warnings(spec, target) -> list[str]:
    """The likely unit or scale slip of a mesh file's target, and an off-centre mesh, one line each."""
    out: list[str] = []
    t = spec.target
    if t.mesh in ("sphere", "satellite") or not hasattr(target, "scale"):
        return out
    V = np.asarray(target.mesh.vertices)
    extent = float(np.ptp(V, axis=0).max())
    lo, hi = PLAUSIBLE_EXTENT_M
    if t.size is None and not lo <= extent <= hi:
        raw = extent / target.scale  # in the file's own units
        guesses = [f"target.units: {u} ({raw * m:.3g} m)" for u, m in (("mm", 1e-3), ("cm", 1e-2), ("in", 0.0254))
                   if lo <= raw * m <= hi and u != t.units]
        how = (f"if the file is not in {t.units}, set " + " or ".join(guesses) + "; " if guesses else "")
        out.append(f"the target {t.mesh} is {extent:.4g} m across (its file reads {raw:.4g} units, taken as "
                   f"{t.units}{'' if t.scale is None else f' times target.scale {t.scale:g}'}), where this "
                   f"mission inspects a spacecraft of {lo:g}-{hi:g} m: {how}or give its size, e.g. target.size: 3.5")
    centre = 0.5 * (V.min(axis=0) + V.max(axis=0))
    if not t.recentre and np.linalg.norm(centre) > OFF_CENTRE_FRACTION * extent:
        out.append(f"the target's bounding-box centre is {np.linalg.norm(centre):.3g} m from the origin "
                   f"({np.linalg.norm(centre) / extent:.0%} of its {extent:.3g} m extent), where the orbit is "
                   "centred: set target.recentre: true to centre it")
    return out


def start_line_of_sight(spec, setup, robot, target) -> list[str]:
    """A line when the camera's optical axis at the start does not meet the target within the
    camera's depth band (``inspection.camera.near``-``far``): the camera is not looking at what it
    is to inspect (a camera frame or axis that is not the optical one, an aim that misses an
    off-centre target), and coverage can only grow by chance. The line gives the angle between the
    axis and the direction to the target's centre (the world origin, where targets sit). Empty
    when inspection is off or the axis meets the target in the band."""
    import pinocchio as pin

    if not spec.inspection.enabled:
        return []
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, setup.q0)
    pose = data.oMf[robot.camera_frame_id]
    p_e_W, z_e_W = pose.translation.copy(), pose.rotation[:, 2].copy()
    tri, dist = target.ray_caster.first_hit(p_e_W[None, :], z_e_W[None, :])
    cam = spec.inspection.camera
    if tri[0] >= 0 and cam.near <= dist[0] <= cam.far:
        return []
    to_centre = -p_e_W / np.linalg.norm(p_e_W)
    off = float(np.degrees(np.arccos(np.clip(z_e_W @ to_centre, -1.0, 1.0))))
    met = ("misses the target" if tri[0] < 0 else
           f"meets the target {dist[0]:.3g} m out, outside inspection.camera's depth band ({cam.near:g}-{cam.far:g} m)")
    # Looking away from the centre by more than half the field of view: the axis is the wrong one;
    # looking at it: the target is off-centre or out of the camera's range.
    fix = ("check robot.camera_frame and robot.camera_axis (breve robot shows them) and guidance.camera.aim"
           if off > 0.5 * min(cam.h_fov_deg, cam.v_fov_deg) else
           "check target.recentre, target.size (or target.units) and guidance.orbit.clearance")
    return [f"at the start the camera's axis ({robot.camera_frame!r} {spec.robot.camera_axis or '+z'}) {met} and "
            f"looks {off:.1f} deg away from the target's centre: the mission is not inspecting; {fix}"]


def camera_nearest_approach(setup, robot) -> tuple[float, np.ndarray, float]:
    """How close the camera can come to the surface it aims at along the planned path:
    ``(nearest [m], gap (N,) [m], held [m])``, ``gap`` the path's distance to its aim points,
    ``held`` how far the camera sits from the system CoM at the start, ``nearest = min(gap) -
    held``."""
    import pinocchio as pin

    g = setup.guidance
    gap = g.aim_gap   # kept with the path tables: a campaign's cases share it
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, setup.q0)
    com = pin.centerOfMass(robot.model, data, setup.q0)
    held = float(np.linalg.norm(data.oMf[robot.camera_frame_id].translation - com))
    return float(gap.min()) - held, gap, held


def camera_band_reach(spec, setup, robot, target, hints: list[str] = ()) -> float:
    """:func:`camera_nearest_approach`'s nearest distance [m], and a SpecError when even that is
    past the camera's far limit (the camera could see nothing of the target from anywhere on its
    path: a 200 m box put the robot 74 m from the surface with a 3 m camera). ``hints``
    (:func:`target_warnings`' lines) are added to the message.

    Raises:
        SpecError (key ``target.mesh``) naming the distances and what to change.
    """
    nearest, gap, held = camera_nearest_approach(setup, robot)
    far = spec.inspection.camera.far
    if spec.inspection.enabled and nearest > far:
        raise SpecError(f"the camera cannot reach the target's surface from its path: the aim points are "
                        f"{gap.min():.3g} m from the orbit at best (median {np.median(gap):.3g} m) and the camera "
                        f"sits {held:.3g} m from the CoM, so it is at least {nearest:.3g} m from the surface, past "
                        f"inspection.camera.far = {far:g} m. The orbit's radius follows the target's bounding "
                        f"radius ({target.bounding_radius:.3g} m): "
                        "check the target's size and units (target.size, target.units)"
                        + "".join(f". Also: {h}" for h in hints), key="target.mesh")
    return nearest


def orbit_time(spec, guidance) -> float:
    """How long the planned orbit takes at the reference's speed profile [s] (the startup ramp
    counted at half speed)."""
    s, v = guidance.helix.s_table, guidance.v_table
    return float(np.sum(np.diff(s) / v[:-1])) + 0.5 * spec.guidance.startup.ramp_time


def preflight_warnings(spec, setup, robot) -> list[str]:
    """Warnings for a prepared mission (``breve.sim.loop.prepare``), each one line."""
    from breve.diagnostics.modes import mode_shapes
    from breve.sim.loop import initial_damping

    out: list[str] = []
    c = spec.controller
    law = setup.damping_law  # its own stability limit and multiplier (2 and 1 - dt mu when explicit)
    for m in mode_shapes(*initial_damping(setup, robot)):  # fastest first
        dt_mu = c.dt * m.mu
        if dt_mu <= law.stability_limit:
            break
        rho = float(law.amplification(m.mu, c.dt))
        fate = ("diverge within seconds" if abs(rho) > DIVERGENT_MULTIPLIER else
                "ripple at the control rate (a period-2 bounded only by the actuator limits)"
                if law.regime(m.mu, c.dt) == "period-2 growth" else
                "grow monotonically (not a period-2), unless the actuator limits hold it")
        out.append(f"controller.damping {c.damping!r}: the {m.name} mode has dt * mu = {dt_mu:.2f} > "
                   f"{law.stability_limit:g}, the law's limit, at the initial state (multiplier {rho:+.3g} per "
                   f"period): expect it to {fate}; stable below controller.dt = {law.critical_period(m.mu):.4g} s, "
                   f"with {m.gain_key} below {law.stability_limit / dt_mu:.3g}x its value, or with "
                   "controller.damping: implicit")
    start = spec.metrics.window_start
    if spec.simulation.duration <= start:
        out.append(f"simulation.duration ({spec.simulation.duration:g} s) ends before metrics.window_start "
                   f"({start:g} s): no step is scored, gated rows read n/a and the scorecard fails")
    t_orbit = orbit_time(spec, setup.guidance)
    if spec.simulation.termination == "orbit_complete" and spec.simulation.duration < t_orbit:
        out.append(f"the orbit needs about {t_orbit:.0f} s at the reference's speed profile but "
                   f"simulation.duration is {spec.simulation.duration:g} s: the sweep ends early and coverage is "
                   "judged on part of it")
    out += unit_slip_warnings(spec) + scan_slew_warnings(spec)
    return out


def scan_slew_warnings(spec) -> list[str]:
    """A line when the scan aim's slew limits cannot hold its swing inside its cone: crossing near
    the edge at ``max_rate`` turns outward at ``max_rate^2 / cone``, and where that is more than
    the share of ``max_accel`` the edge braking counts on (:data:`breve.guidance.scan.EDGE_ACCEL_FLOOR`)
    a goal switch at speed carries the swing past the cone (6 deg/s at 0.3 deg/s^2 on the 30 deg
    cone: 32.4 deg, tests/test_scan.py)."""
    from breve.guidance.scan import EDGE_ACCEL_FLOOR

    camera = spec.guidance.camera
    if camera.aim != "scan":
        return []
    o = camera.scan
    outward = o.max_rate_deg ** 2 / o.cone_deg   # [deg/s^2]: the ratio keeps its units in degrees
    room = (1.0 - EDGE_ACCEL_FLOOR) * o.max_accel_deg
    if outward <= room:
        return []
    rate = math.sqrt(room * o.cone_deg)
    return [f"guidance.camera.scan: max_rate_deg^2 / cone_deg = {outward:.3g} deg/s^2 is more than "
            f"{1.0 - EDGE_ACCEL_FLOOR:g} of max_accel_deg ({o.max_accel_deg:g} deg/s^2), so the slew cannot brake at the "
            f"cone's edge in time and the swing may leave the {o.cone_deg:g} deg cone; lower max_rate_deg to "
            f"{math.floor(rate * 100) / 100:g} or raise max_accel_deg to {math.ceil(outward / (1.0 - EDGE_ACCEL_FLOOR) * 100) / 100:g}"]


def unit_slip_warnings(spec) -> list[str]:
    """Values that read like a unit slip (see the module docstring), each naming its key."""
    out: list[str] = []
    dt = spec.controller.dt
    if dt >= SLOW_DT:
        out.append(f"controller.dt is {dt:g} s, a control period of {dt:g} seconds (the reference flies 0.03 s): "
                   f"if that is milliseconds, write controller.dt={dt / 1000:g}")
    if spec.inspection.enabled:
        for axis in ("h", "v"):
            fov = getattr(spec.inspection.camera, f"{axis}_fov_deg")
            if fov < NARROW_FOV_DEG:
                out.append(f"inspection.camera.{axis}_fov_deg is {fov:g} deg, a field of view of {fov:g} degrees: if "
                           f"that is radians ({math.degrees(fov):.1f} deg), write "
                           f"inspection.camera.{axis}_fov_deg={math.degrees(fov):.4g}")
    tilt = spec.guidance.orbit.tilt
    if abs(tilt) > 2 * math.pi:
        out.append(f"guidance.orbit.tilt is {tilt:g} rad, more than a full turn: if that is degrees, write "
                   f"guidance.orbit.tilt={math.radians(tilt):.4g}")
    return out
