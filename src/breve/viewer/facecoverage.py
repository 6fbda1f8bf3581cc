"""Per-triangle coverage of a run, recomputed from its logged poses.

The run log holds the coverage *fractions* (``coverage``, ``coverage_twice``), not which triangles
were seen. The viewer recomputes that with the mission's own code: at every step ``k`` with
``k % inspection.mark_every == 0`` it places the camera by forward kinematics of the logged
``q[k]`` (the state at the start of step ``k``, the one the loop marked from) and casts the
spec's :class:`~breve.inspection.PinholeCamera` into a :class:`~breve.inspection.CoverageMap`.
Ray casting is deterministic, so the same run gives the same map every time, and it works on
any run directory (old runs included) without logging more.

One difference is known and reported, not hidden: with camera-pose uncertainty on
(``uncertainty.camera_*``), the mission marked from the *perturbed* pose while the recompute
uses the achieved one; :attr:`FaceCoverage.coverage` then differs from the logged fraction, and
the viewer shows both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from breve.inspection import CoverageMap
from breve.inspection.camera import camera_from_spec

#: ``first_step`` / ``second_step`` of a triangle never seen (once / twice).
NEVER = np.iinfo(np.int64).max


@dataclass(frozen=True)
class FaceCoverage:
    """When each target triangle was seen for the first and the second time.

    Attributes:
        first_step: (T,) int64 step index of the first marking that saw the triangle
            (:data:`NEVER` if none did).
        second_step: (T,) int64 step index of the second such marking (:data:`NEVER`).
        areas: (T,) triangle areas [m^2].
        mark_steps: (M,) the step indices that were marked.
        hidden: (T,) bool, the triangles no camera on the mission's band can see
            (:mod:`breve.inspection.visibility`; none of their sample points visible).
    """

    first_step: np.ndarray
    second_step: np.ndarray
    areas: np.ndarray
    mark_steps: np.ndarray
    hidden: np.ndarray

    def state(self, step: int) -> np.ndarray:
        """(T,) int8 per triangle at the end of step ``step``: 0 unseen, 1 seen once, 2 seen twice
        or more (the marking of step ``step`` itself included, as the logged fraction is)."""
        return (self.first_step <= step).astype(np.int8) + (self.second_step <= step).astype(np.int8)

    def shown_state(self, step: int) -> np.ndarray:
        """(T,) int8 as the viewer colours the triangles at the end of step ``step``: 0 unseen, 1
        seen once, 2 seen twice or more, 3 unseen and no camera on the mission's band can see it
        (:attr:`hidden`)."""
        state = self.state(step)
        state[self.hidden & (state == 0)] = 3
        return state

    def coverage(self, step: int) -> tuple[float, float]:
        """(seen once, seen twice) area fractions in [0, 1] at the end of step ``step``, eq. (1) of
        :mod:`breve.inspection.coverage`."""
        total = float(self.areas.sum())
        return (float(self.areas[self.first_step <= step].sum() / total),
                float(self.areas[self.second_step <= step].sum() / total))


def recompute_face_coverage(robot, target, spec, q: np.ndarray,
                            progress: Callable[[int, int], None] | None = None) -> FaceCoverage:
    """Replay the mission's coverage markings from logged configurations.

    Args:
        robot: the run's :class:`~breve.model.RobotModel`.
        target: the run's inspection target (``ray_caster``, ``triangle_areas``, ``total_area``).
        spec: the run's ``MissionSpec`` (``inspection.mark_every`` and the camera).
        q: (N, nq) logged configurations, step ``k`` in row ``k``.
        progress: called as ``progress(done, total)`` in markings, about 100 times.

    Returns:
        the :class:`FaceCoverage` of the N steps.
    """
    from breve.inspection.visibility import mission_visibility

    camera = camera_from_spec(spec)
    visibility = mission_visibility(target, spec)
    cover = CoverageMap(target, visibility)
    n_tri = len(np.asarray(target.triangle_areas))
    first = np.full(n_tri, NEVER, dtype=np.int64)
    second = np.full(n_tri, NEVER, dtype=np.int64)
    every = int(spec.inspection.mark_every)
    steps = np.arange(0, len(q), every, dtype=np.int64)
    model, data, frame = robot.model, robot.create_data(), robot.camera_frame_id
    report = max(1, len(steps) // 100)
    for i, k in enumerate(steps):
        pin.framesForwardKinematics(model, data, np.asarray(q[k], dtype=float))
        M = data.oMf[frame]
        before = cover.counts.copy()
        cover.mark(camera, M.rotation, M.translation)
        counts = cover.counts
        first[(before == 0) & (counts >= 1)] = k
        second[(before <= 1) & (counts >= 2)] = k
        if progress is not None and (i % report == 0 or i == len(steps) - 1):
            progress(i + 1, len(steps))
    return FaceCoverage(first, second, np.asarray(target.triangle_areas, dtype=float), steps,
                        np.asarray(visibility.fraction_visible) == 0.0)
