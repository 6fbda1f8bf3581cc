"""Everything a 3D replay needs, rebuilt from a run directory alone.

:func:`load_replay` reads the run (any status: complete, incomplete, diverged, failed,
interrupted; only published steps are read), rebuilds the robot and the target from the run's
own resolved spec (``spec.json``), picks the frames to show, and recomputes the per-triangle
coverage (:mod:`breve.viewer.facecoverage`). Nothing here draws: :mod:`breve.viewer.scene` does.

Units and frames: positions [m] in the world (orbit) frame, target at the origin; times [s];
angles in the logged signals [deg] where their names say so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from breve.errors import BreveError
from breve.runlog import open_run
from breve.runlog.errors import RunLogError
from breve.viewer.facecoverage import FaceCoverage, recompute_face_coverage

#: At most this many frames on the live timeline (a full reference mission has 40 000 steps; one
#: frame per ~20 steps is still 1.7 frames per simulated second at controller.dt 0.03 s).
MAX_FRAMES = 2000
#: Points kept of the reference helix (20 001 in guidance's tables) for drawing it.
HELIX_POINTS = 4000

#: Logged signals the replay uses; those marked optional may be missing (keep-out off, ...).
REQUIRED = ("t", "q")
OPTIONAL = ("p_c", "p_cd", "p_e", "p_ed", "pe_err", "pc_err", "z_b_err_deg", "z_e_err_deg", "coverage",
            "coverage_twice", "coverage_visible", "keep_out_distance", "keep_out_body", "progress")


def frame_steps(n_steps: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """(F,) step indices shown as frames: every ``ceil(n_steps / max_frames)``-th step, and always
    the last published one (where a diverged or interrupted run stopped)."""
    if n_steps <= 0:
        return np.zeros(0, dtype=np.int64)
    stride = max(1, -(-n_steps // max_frames))
    steps = np.arange(0, n_steps, stride, dtype=np.int64)
    if steps[-1] != n_steps - 1:
        steps = np.append(steps, n_steps - 1)
    return steps


@dataclass
class Replay:
    """A run ready to replay.

    Attributes:
        run_dir: the run directory.
        status: the reader's status (``complete``, ``incomplete``, ``diverged``, ...).
        error: the manifest's error record (a diverged run's field, step, message) or None.
        spec: the run's resolved ``MissionSpec``.
        robot: the rebuilt :class:`~breve.model.RobotModel`.
        target: the rebuilt inspection target (``mesh`` in world coordinates).
        signals: logged arrays by name, ``(N, ...)`` for the N published steps (``t`` [s], ``q``
            (N, nq), ``p_c``/``p_cd``/``p_e``/``p_ed`` (N, 3) [m], ``pe_err`` [m], ...).
        frames: (F,) step indices of the timeline's frames (:func:`frame_steps`).
        helix_W: (H, 3) [m] the reference helix (the CoM reference path) over the whole mission.
        faces: per-triangle coverage recomputed from the logged poses, or None when the run's
            inspection is disabled.
    """

    run_dir: Path
    status: str
    error: dict | None
    spec: object
    robot: object
    target: object
    signals: dict[str, np.ndarray]
    frames: np.ndarray
    helix_W: np.ndarray
    faces: FaceCoverage | None

    @property
    def n_steps(self) -> int:
        return int(len(self.signals["t"]))

    @property
    def t(self) -> np.ndarray:
        """(N,) logged time [s]."""
        return self.signals["t"]

    @property
    def q(self) -> np.ndarray:
        """(N, nq) logged configurations (free-flyer xyz [m], quaternion xyzw, joints [rad])."""
        return self.signals["q"]

    def frame_of_time(self, t: float) -> int:
        """Index of the frame whose time is nearest ``t`` [s]."""
        times = self.t[self.frames]
        i = int(np.searchsorted(times, t))
        if i <= 0:
            return 0
        if i >= len(times):
            return len(times) - 1
        return i if times[i] - t < t - times[i - 1] else i - 1


def _spec_robot_target(reader):
    """Rebuild the run's spec, robot and target; errors name the run directory."""
    from breve.inspection import load_target
    from breve.model import robot_from_spec
    from breve.spec import load_spec

    try:
        spec = load_spec(reader.spec)
    except BreveError as exc:
        raise RunLogError(f"spec.json no longer loads as a mission spec ({exc})", reader.path) from None
    try:
        robot = robot_from_spec(spec.robot)
        target = load_target(spec.target)
    except BreveError as exc:
        raise RunLogError(f"cannot rebuild the run's robot or target from spec.json: {exc}", reader.path) from None
    return spec, robot, target


def _helix(spec, target) -> np.ndarray:
    from breve.guidance.helix import Helix

    orbit = spec.guidance.orbit
    helix = Helix(target.bounding_radius + orbit.clearance, orbit.revolutions, orbit.tilt)
    pts = np.asarray(helix.points_W)
    return pts[np.unique(np.linspace(0, len(pts) - 1, min(len(pts), HELIX_POINTS)).astype(int))]


def load_replay(run_dir: str | Path, max_frames: int = MAX_FRAMES,
                progress: Callable[[str, int, int], None] | None = None) -> Replay:
    """Read a run directory and rebuild what its replay shows.

    Args:
        run_dir: a run directory written by ``breve run`` (or :class:`~breve.runlog.RunWriter`).
        max_frames: most frames on the timeline (:func:`frame_steps`).
        progress: called as ``progress(what, done, total)`` during the slow part (the coverage
            recompute: ``what`` is ``"coverage"``, counts in markings).

    Raises:
        RunLogError: naming the path, if it is not a run directory, has no published step, lacks
            ``t`` or ``q``, or its spec no longer rebuilds the robot and target.
    """
    reader = open_run(run_dir)
    if reader.n_steps == 0:
        raise RunLogError(f"the run ({reader.status}) has no published step to view yet", reader.path)
    names = set(reader.signals())
    missing = [n for n in REQUIRED if n not in names]
    if missing:
        raise RunLogError(f"the run logs no {', '.join(missing)}: not a mission run the viewer can replay",
                          reader.path)
    signals = {n: np.asarray(reader.signal(n)) for n in REQUIRED + OPTIONAL if n in names}
    spec, robot, target = _spec_robot_target(reader)
    if signals["q"].ndim != 2 or signals["q"].shape[1] != robot.nq:
        raise RunLogError(f"logged q has shape {signals['q'].shape}, the rebuilt robot needs (N, {robot.nq})",
                          reader.path)
    faces = None
    if spec.inspection.enabled:
        report = None if progress is None else (lambda done, total: progress("coverage", done, total))
        faces = recompute_face_coverage(robot, target, spec, signals["q"], report)
    return Replay(Path(run_dir), reader.status, reader.error, spec, robot, target, signals,
                  frame_steps(reader.n_steps, max_frames), _helix(spec, target), faces)
