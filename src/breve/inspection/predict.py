"""Coverage predicted before a mission flies: the planned camera poses through the coverage code.

A dynamics-free rollout (as the seed system's guidance rollout was): the mission's own
:class:`~breve.guidance.MissionGuidance` advanced at the control period with the vehicle exactly
on its reference (the CoM where the progress law issues the next reference, so the reference
runs at its speed profile without lag), and every ``inspection.mark_every`` steps the spec's
camera cast from the *reference* camera pose ``(R_W_ed, p_ed_W)`` into a fresh
:class:`~breve.inspection.CoverageMap` with the mission's visibility. The scan aim plans from
that map as it would from the flown one. Nothing else of the mission runs (no dynamics, no
controller, no noise): on the reference mission the camera tracks its reference to 0.47 mm, so
the prediction is what the plan can see, and the flown figure differs by the tracking and the
progress law's lag.

Cost: one guidance update per control period and one marking per ``mark_every`` (about 1-2 s
for the reference mission's 21848 periods).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from breve.guidance import MissionGuidance
from breve.inspection.camera import camera_from_spec
from breve.inspection.coverage import CoverageMap
from breve.inspection.visibility import mission_visibility


@dataclass(frozen=True)
class CoveragePrediction:
    """What the planned camera poses see.

    Attributes:
        coverage_visible: final fraction of the visible area seen, in [0, 1].
        coverage_total: final fraction of the total area seen, in [0, 1].
        gate: the coverage gate's limit (the ``coverage_final`` gate of ``metrics.gates``; 0.99).
        t_gate: first time [s] the visible coverage passes the gate, None if it never does.
        t_end: when the rollout ended [s] (the path's end, or ``simulation.duration``).
        n_marks: markings cast.
        t_marks, visible_curve: (n_marks,) the time [s] of each marking and the visible coverage
            after it (the plan's coverage curve, which :func:`inspection_shortfall` holds a flight
            against).
    """

    coverage_visible: float
    coverage_total: float
    gate: float
    t_gate: float | None
    t_end: float
    n_marks: int
    t_marks: tuple[float, ...] = ()
    visible_curve: tuple[float, ...] = ()

    def as_dict(self) -> dict:
        return {"coverage_visible": self.coverage_visible, "coverage_total": self.coverage_total,
                "gate": self.gate, "t_gate_s": self.t_gate, "t_end_s": self.t_end, "n_marks": self.n_marks}

    def line(self) -> str:
        """One line for ``breve check`` and ``breve target``."""
        return prediction_text(self.as_dict())


def prediction_text(d: dict) -> str:
    """The line of a :meth:`CoveragePrediction.as_dict` (``breve target --json`` holds the dict)."""
    when = (f"passes the {d['gate']:g} gate at {d['t_gate_s']:.0f} s" if d["t_gate_s"] is not None
            else f"never passes the {d['gate']:g} gate")
    return (f"predicted coverage (planned camera poses, no dynamics): {d['coverage_visible']:.4f} of the "
            f"visible area, {d['coverage_total']:.4f} of the total, by {d['t_end_s']:.0f} s; {when}")


def coverage_gate(spec) -> float:
    """The limit of the spec's ``coverage_final`` gate (0.99 by default; 0.99 when it has none)."""
    for g in spec.metrics.gates:
        if g.name == "coverage_final" and g.limit is not None:
            return float(g.limit)
    return 0.99


def predict_coverage(spec, target) -> CoveragePrediction:
    """Roll the mission's guidance out without dynamics and mark coverage from its camera poses
    (module docstring).

    Args:
        spec: a validated ``MissionSpec`` with ``inspection.enabled``.
        target: the mission's target.

    Raises:
        ValueError: with inspection disabled (there is no camera to predict for).
    """
    if not spec.inspection.enabled:
        raise ValueError("predict_coverage: inspection.enabled is false: no camera, no coverage to predict")
    camera = camera_from_spec(spec)
    cover = CoverageMap(target, mission_visibility(target, spec))
    guidance = MissionGuidance(target, spec.guidance)
    if spec.guidance.camera.aim == "scan":
        guidance.attach_coverage(cover, camera, target)
    dt, every, gate = spec.controller.dt, spec.inspection.mark_every, coverage_gate(spec)
    n_max = int(round(spec.simulation.duration / dt))
    t_gate, k, t = None, 0, 0.0
    t_marks, curve = [], []
    while k <= n_max:
        t = k * dt
        ref = guidance.update(t, guidance.helix.at(guidance.s_d).p_W, dt)
        if k % every == 0:
            cover.mark(camera, ref.R_W_ed, ref.p_ed_W)
            t_marks.append(t)
            curve.append(cover.coverage_visible)
            if t_gate is None and cover.coverage_visible > gate:
                t_gate = t
        if ref.complete:
            break
        k += 1
    return CoveragePrediction(cover.coverage_visible, cover.coverage, gate, t_gate, t, cover.n_marks,
                              tuple(t_marks), tuple(curve))


#: How far [fraction of the visible area] a flight's coverage may fall behind its plan's before
#: :func:`inspection_shortfall` says the mission is not inspecting as planned.
SHORTFALL = 0.05


def inspection_shortfall(spec, target, t: np.ndarray, coverage_visible: np.ndarray,
                         camera_axis_error_deg: np.ndarray | None = None) -> dict | None:
    """Where a flight's coverage fell behind what its planned camera poses see
    (:func:`predict_coverage`) for good: when the flown visible coverage ends more than
    :data:`SHORTFALL` below the plan's at the same time, the time from which it stayed that far
    behind, and the camera axis error over that stretch (median and largest): a camera that
    does not look where the plan looks (a wrong camera frame or axis, a loop that cannot hold
    the camera). None when the flight ends within :data:`SHORTFALL` of its plan (a flight may
    lag early and catch up: a jittered camera sweeps more surface than the plan's).

    Args:
        t, coverage_visible: (N,) the run's logged times [s] and visible coverage.
        camera_axis_error_deg: (N,) the logged camera axis error [deg], or None.
    """
    pred = predict_coverage(spec, target)
    if not pred.t_marks or len(t) == 0:
        return None
    planned = np.interp(t, np.asarray(pred.t_marks), np.asarray(pred.visible_curve))
    gap = planned - np.asarray(coverage_visible, dtype=float)
    if gap[-1] <= SHORTFALL:
        return None
    within_plan = np.flatnonzero(gap <= SHORTFALL)
    i = 0 if within_plan.size == 0 else int(within_plan[-1]) + 1  # behind for good from here
    axis = None if camera_axis_error_deg is None else np.asarray(camera_axis_error_deg, dtype=float)[i:]
    return {"t_s": float(t[i]), "flown": float(coverage_visible[i]), "planned": float(planned[i]),
            "flown_final": float(coverage_visible[-1]), "planned_final": float(planned[-1]),
            "camera_axis_error_deg": None if axis is None else {"median": float(np.median(axis)),
                                                                 "max": float(np.max(axis))}}


def shortfall_line(record: dict) -> str:
    """The closing note of :func:`inspection_shortfall`'s record."""
    a = record["camera_axis_error_deg"]
    axis = "" if a is None else (f"; over that stretch the camera axis was {a['median']:.3g} deg off its reference "
                                 f"(median; {a['max']:.3g} max)")
    return (f"the mission is not inspecting as planned: its coverage ends at {record['flown_final']:.3f} of the visible "
            f"area where the planned camera poses see {record['planned_final']:.3f}, and it has been more than "
            f"{SHORTFALL:g} behind them since t = {record['t_s']:.1f} s ({record['flown']:.3f} against "
            f"{record['planned']:.3f}){axis}: check the camera frame and axis (robot.camera_frame, "
            "robot.camera_axis) and the loop that holds it (breve check, breve tune)")
