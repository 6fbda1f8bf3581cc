"""``breve target``: what a mission would make of a target, before it flies (as ``breve robot``
describes a robot).

:func:`describe_target` loads the target the way a run does (repairs, units, scale, re-centring),
plans the mission around it with the spec's robot (the same ``prepare`` as ``breve run``) and
reports its size, triangles, repairs, area, bounding radius, the orbit and keep-out it would fly,
the orbit's time at the reference's speed profile and how close the camera can come to the
surface, its visible area (:mod:`breve.inspection.visibility`) and the coverage the plan predicts (a
dynamics-free rollout of the planned camera poses, :mod:`breve.inspection.predict`), with the
preflight's findings.
"""

from __future__ import annotations

import numpy as np

from breve.errors import SpecError


def describe_target(mesh: str, overrides: list[str] | None = None, spec=None, report=None) -> dict:
    """The target ``mesh`` (a file path, ``satellite`` or ``sphere``) under the mission ``spec``
    (a spec file, mapping or None for the defaults) with ``overrides`` (``"key=value"``);
    ``report`` gets the orbit plan's line per candidate (:func:`breve.guidance.plan.plan_orbit`).

    Returns:
        a JSON-ready dict: ``file``, ``triangles_file``/``triangles``, ``repairs`` (counts and a
        summary), ``extent_file_units``, ``scale_m_per_unit``, ``extent_m`` (3,), ``offset_W_m``,
        ``total_area_m2``, ``watertight``, ``bounding_radius_m``, ``orbit_radius_m``,
        ``keep_out_distance_m``, ``keep_out_path`` (the keep-out the path promises,
        :func:`breve.sim.preflight.path_keep_out`, as a dict), ``path_length_m``, ``orbit_time_s``, ``camera_nearest_m`` (the
        closest the camera can come to the surface it aims at along the path), ``visibility``
        (the visible area's record, None with inspection off), ``predicted`` (the rollout's
        :class:`~breve.inspection.predict.CoveragePrediction` as a dict, None with inspection off
        or a refused target), ``problems``
        (refusals a run would raise) and ``warnings`` (the preflight's lines about the target).

    Raises:
        SpecError, ModelError: a bad spec, robot or mesh file.
    """
    from breve.model import robot_from_spec
    from breve.inspection import load_target
    from breve.guidance.plan import plan_orbit
    from breve.inspection.predict import predict_coverage
    from breve.sim.loop import prepare
    from breve.sim.preflight import (camera_band_reach, camera_nearest_approach, orbit_time, path_keep_out,
                                     path_keep_out_warnings, target_warnings)
    from breve.spec import load_spec

    resolved = load_spec({} if spec is None else spec, [f"target.mesh={mesh}", *(overrides or [])])
    robot = robot_from_spec(resolved.robot)
    target = load_target(resolved.target)
    resolved, plan = plan_orbit(resolved, target, report)  # auto -> the planned orbit
    setup = prepare(resolved, robot, target)
    record = target.record()
    V = np.asarray(target.mesh.vertices)
    out = {
        "file": record["name"],
        "triangles": record["triangles"],
        "total_area_m2": record["total_area_m2"],
        "bounding_radius_m": record["bounding_radius_m"],
        "extent_m": np.ptp(V, axis=0).tolist(),
        "watertight": bool(getattr(target, "watertight", True)),
    }
    repairs = getattr(target, "repairs", None)
    if repairs is not None:
        scale = target.scale
        out.update({
            "triangles_file": record["triangles"] + repairs.degenerate_faces + repairs.duplicate_faces,
            "repairs": {**repairs.as_dict(), "summary": repairs.summary()},
            "scale_m_per_unit": scale,
            "extent_file_units": (np.ptp(V, axis=0) / scale).tolist(),
            "offset_W_m": record["offset_W_m"],
        })
    g = setup.guidance
    about = target_warnings(resolved, target)
    problems = []
    try:
        camera_band_reach(resolved, setup, robot, target)
    except SpecError as exc:
        problems.append(str(exc))
    nearest = camera_nearest_approach(setup, robot)[0]  # the number the check decides on
    keep = path_keep_out(setup, robot, target)
    about = about + path_keep_out_warnings(resolved, keep)
    out.update({
        "orbit_radius_m": float(g.helix.radius),
        "revolutions": float(resolved.guidance.orbit.revolutions),
        "tilt_rad": float(resolved.guidance.orbit.tilt),
        "plan": None if plan is None else plan.record(),
        "keep_out_distance_m": resolved.keep_out.distance,
        "keep_out_path": keep.as_dict(),
        "path_length_m": g.helix.length,
        "orbit_time_s": orbit_time(resolved, g),
        "camera_nearest_m": nearest,
        "camera_far_m": resolved.inspection.camera.far,
        "visibility": None if setup.coverage is None else setup.coverage.visibility.record(),
        "predicted": None if setup.coverage is None or problems else
        (plan.prediction if plan is not None else predict_coverage(resolved, target)).as_dict(),
        "problems": problems,
        "warnings": about,
    })
    return out


def target_text(d: dict) -> str:
    """The plain-text form of :func:`describe_target`'s dict."""
    ext = " x ".join(f"{x:.3g}" for x in d["extent_m"])
    lines = [f"target {d['file']}"]
    if "repairs" in d:
        raw = " x ".join(f"{x:.4g}" for x in d["extent_file_units"])
        lines.append(f"  file: {d['triangles_file']} triangles, {raw} units; {d['repairs']['summary']}")
        lines.append(f"  scale: {d['scale_m_per_unit']:.6g} m per unit; re-centred by "
                     f"{np.linalg.norm(d['offset_W_m']):.3g} m")
    lines += [
        f"  size: {ext} m, {d['triangles']} triangles, area {d['total_area_m2']:.4g} m^2, "
        f"{'watertight' if d['watertight'] else 'not watertight'}",
        f"  bounding radius {d['bounding_radius_m']:.4g} m; orbit radius {d['orbit_radius_m']:.4g} m, "
        f"{d['revolutions']:g} turns{' (planned)' if d.get('plan') else ''}",
        f"  keep-out {d['keep_out_distance_m']:g} m; the path keeps the robot at least "
        f"{d['keep_out_path']['bound_m']:.3g} m from the target (it reaches {d['keep_out_path']['robot_reach_m']:.3g} m "
        f"from its CoM, its {d['keep_out_path']['reach_body']} body)",
        f"  path {d['path_length_m']:.4g} m, about {d['orbit_time_s']:.0f} s at the reference's speed profile",
        f"  camera: at best {d['camera_nearest_m']:.3g} m from the surface it aims at (sees to {d['camera_far_m']:g} m)",
    ]
    vis = d.get("visibility")
    if vis is not None:
        lines.append(f"  visible: {vis['visible_area_m2']:.4g} m^2, {vis['visible_fraction']:.4f} of the area "
                     f"({vis['triangles_never_visible']} triangles never), from the camera's band of radius "
                     f"{vis['band_radius_m']:.3g} m; coverage is gated against it"
                     + ("; no camera on the band sees any of it: check the target's size and units"
                        if vis["visible_area_m2"] == 0.0 else ""))
    if d.get("predicted") is not None:
        from breve.inspection.predict import prediction_text

        lines.append(f"  {prediction_text(d['predicted'])}")
    lines += [f"  problem: {p}" for p in d["problems"]]
    lines += [f"  warning: {w}" for w in d["warnings"]]
    return "\n".join(lines)
