"""The closed-loop period map on a mission's flown states: ``breve stability RUN_DIR``'s re-flight.

The run is flown again from its start (the whole mission: guidance, coverage, keep-out, noise;
nothing logged) and :class:`~breve.diagnostics.period_map.MissionPeriodMap` is taken at the
start of a few of its periods. Beside :mod:`breve.diagnostics.period_map` because it flies the
mission (:class:`breve.sim.loop.Mission`), which the period map's own module must not import:
the controller's tuning reads that module.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from breve.diagnostics.period_map import MissionPeriodMap, verdict
from breve.sim.loop import Mission


#: Points of a run at which ``breve stability RUN_DIR`` takes the map on the flown states.
FLOWN_POINTS = 8


@dataclass(frozen=True)
class FlownPeriodMaps:
    """The period map at states of a mission as flown (:func:`flown_period_maps`).

    Attributes:
        step: (K,) the periods at whose start each map is taken; t: (K,) their times [s].
        radius: (K,) spectral radius at each; task: (K,) the largest multiplier's task at each.
        worst: index of the largest radius among the points off the joint stops.
        outside_limits: indices of points with a joint at or past a stop.
        log_gap: the largest ``|q - q_logged|`` over the points (the run re-flown against its
            log; 0 on the machine that wrote it: the flight is bit-identical), or None without a log.
    """

    step: np.ndarray
    t: np.ndarray
    radius: np.ndarray
    task: tuple[str, ...]
    worst: int
    outside_limits: tuple[int, ...]
    log_gap: float | None

    def record(self) -> dict:
        return {"points": len(self.step), "step": self.step.tolist(), "t": self.t.tolist(),
                "radius": self.radius.tolist(), "task": list(self.task), "worst": self.worst,
                "outside_limits": list(self.outside_limits), "log_gap": self.log_gap}

    def line(self) -> str:
        """One line for ``breve stability``."""
        i = self.worst
        r = float(self.radius[i])
        gap = ("" if self.log_gap is None else
               "; the states re-flown bit for bit" if self.log_gap == 0.0 else
               f"; the re-flown states differ from the log by up to {self.log_gap:.2g} (another machine's rounding)")
        return (f"closed-loop period map on the flown states ({len(self.step)} points, the mission's own step "
                f"from each): largest spectral radius {r:.5g} at t = {self.t[i]:.4g} s ({self.task[i]}); "
                f"{verdict(r)}{gap}")


def flown_period_maps(spec, robot, setup, steps, reader=None,
                      progress=None) -> FlownPeriodMaps | None:
    """The period map (:class:`~breve.diagnostics.period_map.MissionPeriodMap`) at the start of each period of ``steps``, the
    mission flown to each (the whole mission as it flies: guidance, coverage, keep-out, noise;
    nothing logged). With the run's log (``reader``) each state is compared with the logged ``q``.

    Args:
        spec, robot, setup: the mission (``breve.sim.loop.prepare``'s setup, not yet flown).
        steps: period indices (sorted and deduplicated here); those past the mission's end are
            dropped.
        reader: the run's log, or None.
        progress: called as ``progress(done, total)`` after each map.

    Returns None when no point can be taken (the seed's reduced plant: its held rates are
    not a coordinate of the map).
    """
    if setup.plant.name == "reduced":
        return None
    want = sorted({int(k) for k in steps if int(k) >= 0})
    logged = None if reader is None else reader.signal("q")
    if logged is not None:
        want = [k for k in want if k < len(logged)]
    mission = Mission(spec, robot, setup)
    rows, gap = [], (0.0 if logged is not None else None)
    for n, k in enumerate(want):
        ended = False
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # the flight's own warnings were the run's to give
            while mission.k < k:
                if mission.step(record=False) is None:
                    ended = True
                    break
        if ended:
            break
        if logged is not None:
            gap = max(gap, float(np.abs(mission.q - np.asarray(logged[k], dtype=float)).max()))
        res = MissionPeriodMap(mission).take()
        rows.append((k, k * mission.dt, res.radius, res.task(0), bool(res.outside_limits)))
        if progress is not None:
            progress(n + 1, len(want))
    if not rows:
        return None
    radius = np.array([r[2] for r in rows])
    outside = tuple(i for i, r in enumerate(rows) if r[4])
    ok = [i for i in range(len(rows)) if i not in outside] or list(range(len(rows)))
    return FlownPeriodMaps(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), radius,
                           tuple(r[3] for r in rows), max(ok, key=lambda i: radius[i]), outside, gap)
