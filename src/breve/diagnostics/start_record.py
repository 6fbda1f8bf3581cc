"""The period map at the start that a run's summary records: taken on a freshly prepared setup,
and kept in the process by what it depends on.

The map at the start (:func:`~breve.diagnostics.period_map.start_period_map`) holds what the
coordinates of the map leave out (the wheels' momenta, the controller's caches) at their values
in the setup it is given. Taken on the setup a run has just flown, those are the run's last ones:
the recorded spectral radius then moved with the run's history (by up to 1.5e-9 with the seed
and the length of a run of the reference mission with noise) and differed from ``breve check``'s. On a fresh setup it is the
start's, the same for ``breve check`` and for every seed: a pure function of the spec less its
seed and name, the robot and the target, which a campaign's cases mostly share. The record is
kept by those (about 25 ms a case on the reference mission; a fresh setup costs ~10 ms more on
a miss).
"""

from __future__ import annotations

import copy

from breve._kept import Kept
from breve.model.fingerprint import robot_fingerprint

#: The records of the last few (spec less seed and name, robot, target) this process took.
_RECORDS: Kept[dict | None] = Kept(4)


def start_record_key(spec, robot, target) -> tuple | None:
    """What the start's record depends on, or None (a target without a fingerprint: not kept)."""
    fingerprint = getattr(target, "fingerprint", None)
    if fingerprint is None:
        return None
    return (spec.model_dump_json(exclude={"name": True, "simulation": {"seed"}}), robot_fingerprint(robot),
            fingerprint())


def start_period_map_record(spec, robot, target) -> dict | None:
    """The record of the period map at the mission's start (None where there is none or it
    cannot be taken), on a setup freshly prepared from ``spec`` (the planned one: its orbit
    resolved); a copy of the kept one when this process took it already (module docstring)."""

    def take():
        from breve.diagnostics.period_map import start_period_map, untaken
        from breve.sim.loop import prepare

        res, _ = untaken(start_period_map, spec, prepare(spec, robot, target), robot)
        return None if res is None else res.record()

    return copy.deepcopy(_RECORDS.get(start_record_key(spec, robot, target), take))
