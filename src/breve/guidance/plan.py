"""The orbit planned from the target: how many helix turns, about which axis, it takes to see
what can be seen.

``guidance.orbit.revolutions: auto`` asks for the fewest whole turns, from :data:`MIN_TURNS` to
:data:`MAX_TURNS`, and ``guidance.orbit.tilt: auto`` for the polar axis's tilt, from
:data:`TILTS` (the target's z axis, then its y axis), whose planned camera poses are predicted to
pass the coverage gate
(:func:`breve.inspection.predict.predict_coverage`: the dynamics-free rollout of the mission's
own guidance and camera, against the visible area) with :data:`MARGIN` to spare (0.002 for the
inward aim, 0.005 for the scan aim), within
``simulation.duration``. More turns put the helix's passes closer together, so their camera
footprints overlap more, but make the path longer; the rollout decides, so the choice accounts
for the target's own shape (what is seen only from some latitudes, from oblique directions,
through gaps) rather than a footprint formula that knows none of it: on the Kepler model the
inward aim passes with 6 turns about the tilted axis and with no count of 3-6 about z. Candidates are tried
in order of turns, each count with every tilt asked for, the first tilt first. When none passes,
the plan keeps the one predicted to see most and says so (``OrbitPlan.passes`` False; ``breve
check`` and ``breve run`` warn).

The planned spec is the one that flies and is written to the run directory (``spec.yaml``: its
``revolutions`` is the number chosen), so a run replays without planning again; the manifest's
``plan`` records what was asked and every candidate tried.

Cost: one rollout per candidate tried, about 1-3 s each (the count's path length).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

#: Turns tried, fewest first.
MIN_TURNS, MAX_TURNS = 3, 12
#: Tilts of the helix's polar axis about world x tried for ``tilt: auto`` [rad]: the polar axis
#: along z, then along -y.
TILTS = (0.0, math.pi / 2)
#: The prediction must pass the gate by this much, per ``guidance.camera.aim``. The inward aim's
#: poses do not depend on what was seen, and its flown coverage of the visible area has matched
#: the prediction to 1e-4 (to the bit on the reference satellite, the TDRS, Juno and box models).
#: The scan aim re-plans from the coverage map, which the flown camera's sub-millimetre tracking
#: error makes differ from the predicted one, and the re-plans then part: flown against predicted
#: on the real-target campaign -3.1e-3 (Kepler, 3 turns about z) to +1e-4.
MARGIN = {"inward": 0.002, "scan": 0.005}


@dataclass(frozen=True)
class OrbitPlan:
    """The orbit chosen and why.

    Attributes:
        revolutions, tilt: the turns and the polar axis's tilt [rad] chosen.
        passes: whether their prediction passes the gate with the margin.
        gate: the coverage gate's limit; aim: ``guidance.camera.aim``; asked: the keys that were
            ``auto``.
        prediction: the chosen candidate's :class:`~breve.inspection.predict.CoveragePrediction`.
        tried: ``(turns, tilt, predicted coverage of the visible area, time it passes the gate [s]
            or None)`` for every candidate tried, in order.
    """

    revolutions: float
    tilt: float
    passes: bool
    gate: float
    aim: str
    asked: tuple[str, ...]
    prediction: object
    tried: list[tuple[float, float, float, float | None]] = field(default_factory=list)

    def record(self) -> dict:
        """What a run's manifest says of the plan."""
        return {"asked": {f"guidance.orbit.{k}": "auto" for k in self.asked}, "revolutions": self.revolutions,
                "tilt": self.tilt, "passes": self.passes, "gate": self.gate, "margin": MARGIN[self.aim], "aim": self.aim,
                "tried": [{"revolutions": n, "tilt": a, "coverage_visible": c, "t_gate_s": t}
                          for n, a, c, t in self.tried]}

    def line(self) -> str:
        """One line for ``breve check`` / ``breve run``."""
        return plan_text(self.record())


def _orbit_text(revolutions: float, tilt: float) -> str:
    return f"{revolutions:g} turns about the axis tilted {math.degrees(tilt):g} deg"


def plan_text(record: dict) -> str:
    """The line of an :meth:`OrbitPlan.record` (a run manifest's ``plan``)."""
    tried = record["tried"]
    names = ", ".join(f"{r['revolutions']:g}/{math.degrees(r['tilt']):g}" for r in tried)
    if record["passes"]:
        chosen = next(r for r in tried if (r["revolutions"], r["tilt"]) == (record["revolutions"], record["tilt"]))
        return (f"planned orbit: {_orbit_text(record['revolutions'], record['tilt'])}, predicted to cover "
                f"{chosen['coverage_visible']:.4f} of the visible area (gate {record['gate']:g}) by "
                f"{chosen['t_gate_s']:.0f} s; tried (turns/tilt deg) {names}")
    best = max(tried, key=lambda r: r["coverage_visible"])
    return (f"planned orbit: no orbit tried ({names}, turns/tilt deg) is predicted to pass the coverage gate "
            f"{record['gate']:g} within simulation.duration; flying {_orbit_text(best['revolutions'], best['tilt'])}, "
            f"predicted {best['coverage_visible']:.4f} of the visible area: try "
            + ("guidance.camera.aim: scan, " if record.get("aim", "inward") == "inward" else "")
            + "a longer simulation.duration or a faster guidance.orbit.cruise_speed")


def planned(spec, revolutions: float, tilt: float | None = None):
    """``spec`` with ``guidance.orbit.revolutions`` (and ``tilt``, if given) set (a validated copy)."""
    update = {"revolutions": float(revolutions)}
    if tilt is not None:
        update["tilt"] = float(tilt)
    orbit = spec.guidance.orbit.model_copy(update=update)
    guidance = spec.guidance.model_copy(update={"orbit": orbit})
    return spec.model_copy(update={"guidance": guidance})


def plan_orbit(spec, target, report: Callable[[str], None] | None = None):
    """``(spec to fly, OrbitPlan or None)``: ``spec`` unchanged (and None) unless its
    ``guidance.orbit.revolutions`` or ``tilt`` is ``auto`` (module docstring). ``report`` is
    called with a line per candidate as its rollout ends (a hard target takes a minute).

    Raises:
        SpecError (key ``guidance.orbit.revolutions`` or ``tilt``) with inspection disabled:
        nothing to plan for.
    """
    from breve.errors import SpecError
    from breve.inspection.predict import coverage_gate, predict_coverage

    orbit = spec.guidance.orbit
    asked = tuple(k for k in ("revolutions", "tilt") if getattr(orbit, k) == "auto")
    if not asked:
        return spec, None
    if not spec.inspection.enabled:
        raise SpecError("'auto' plans the orbit from the predicted coverage, and inspection.enabled is false: "
                        "give a number", key=f"guidance.orbit.{asked[0]}")
    turns = range(MIN_TURNS, MAX_TURNS + 1) if "revolutions" in asked else [float(orbit.revolutions)]
    tilts = TILTS if "tilt" in asked else (float(orbit.tilt),)
    gate, aim = coverage_gate(spec), spec.guidance.camera.aim
    tried, predictions = [], {}
    for n in turns:
        best_before = max((c for _, _, c, _ in tried), default=-1.0)
        ran_out = True
        for tilt in tilts:
            pred = predictions[(float(n), tilt)] = predict_coverage(planned(spec, n, tilt), target)
            tried.append((float(n), tilt, pred.coverage_visible, pred.t_gate))
            if report is not None:
                when = "never passes" if pred.t_gate is None else f"passes at {pred.t_gate:.0f} s"
                report(f"planning the orbit: {_orbit_text(float(n), tilt)}: predicted "
                       f"{pred.coverage_visible:.4f} of the visible area, {when}")
            if pred.t_gate is not None and pred.coverage_visible >= gate + MARGIN[aim]:
                return (planned(spec, n, tilt),
                        OrbitPlan(float(n), tilt, True, gate, aim, asked, pred, tried))
            ran_out &= pred.t_end >= spec.simulation.duration and pred.coverage_visible < best_before
        if ran_out:
            break  # every tilt's path outlasts the duration and sees less: more turns will not help
    n, tilt, _, _ = max(tried, key=lambda r: r[2])
    return planned(spec, n, tilt), OrbitPlan(n, tilt, False, gate, aim, asked, predictions[(n, tilt)], tried)
