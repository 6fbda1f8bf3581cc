"""The orbit planned from the target: how many helix turns it takes to see what can be seen.

``guidance.orbit.revolutions: auto`` asks for the fewest whole turns, from :data:`MIN_TURNS` to
:data:`MAX_TURNS`, whose planned camera poses are predicted to pass the coverage gate
(:func:`breve.inspection.predict.predict_coverage`: the dynamics-free rollout of the mission's
own guidance and camera, against the visible area) with :data:`MARGIN` to spare, within
``simulation.duration``. More turns put the helix's passes closer together, so their camera
footprints overlap more, but make the path longer; the rollout decides, so the choice accounts
for the target's own shape (what is seen only from some latitudes, from oblique directions,
through gaps) rather than a footprint formula that knows none of it. When no count passes, the
plan keeps the one predicted to see most and says so (``OrbitPlan.passes`` False; ``breve
check`` and ``breve run`` warn).

The planned spec is the one that flies and is written to the run directory (``spec.yaml``: its
``revolutions`` is the number chosen), so a run replays without planning again; the manifest's
``plan`` records what was asked and every count tried.

Cost: one rollout per count tried, about 1-3 s each (the count's path length).
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: Turns tried, fewest first.
MIN_TURNS, MAX_TURNS = 3, 12
#: The prediction must pass the gate by this much (the flown coverage of the visible area has
#: come within 1e-3 of the prediction on the reference satellite and the NASA models).
MARGIN = 0.002


@dataclass(frozen=True)
class OrbitPlan:
    """The turns chosen and why.

    Attributes:
        revolutions: the turns chosen.
        passes: whether their prediction passes the gate with the margin.
        tried: ``(turns, predicted coverage of the visible area, time it passes the gate [s] or
            None)`` for every count tried, in order.
        gate: the coverage gate's limit; aim: ``guidance.camera.aim``.
        prediction: the chosen count's :class:`~breve.inspection.predict.CoveragePrediction`.
    """

    revolutions: float
    passes: bool
    gate: float
    prediction: object
    aim: str = "inward"
    tried: list[tuple[float, float, float | None]] = field(default_factory=list)

    def record(self) -> dict:
        """What a run's manifest says of the plan."""
        return {"asked": {"guidance.orbit.revolutions": "auto"}, "revolutions": self.revolutions,
                "passes": self.passes, "gate": self.gate, "margin": MARGIN, "aim": self.aim,
                "tried": [{"revolutions": n, "coverage_visible": c, "t_gate_s": t} for n, c, t in self.tried]}

    def line(self) -> str:
        """One line for ``breve check`` / ``breve run``."""
        return plan_text(self.record())


def plan_text(record: dict) -> str:
    """The line of an :meth:`OrbitPlan.record` (a run manifest's ``plan``)."""
    tried = record["tried"]
    if record["passes"]:
        chosen = next(r for r in tried if r["revolutions"] == record["revolutions"])
        return (f"planned orbit: {record['revolutions']:g} turns, predicted to cover {chosen['coverage_visible']:.4f} "
                f"of the visible area (gate {record['gate']:g}) by {chosen['t_gate_s']:.0f} s; tried "
                + ", ".join(f"{r['revolutions']:g}" for r in tried))
    best = max(tried, key=lambda r: r["coverage_visible"])
    return (f"planned orbit: no helix of {MIN_TURNS}-{MAX_TURNS} turns is predicted to pass the coverage gate "
            f"{record['gate']:g} within simulation.duration; flying {best['revolutions']:g} turns, predicted "
            f"{best['coverage_visible']:.4f} of the visible area: try "
            + ("guidance.camera.aim: scan, " if record.get("aim", "inward") == "inward" else "")
            + "a longer simulation.duration or a faster guidance.orbit.cruise_speed")


def planned(spec, revolutions: float):
    """``spec`` with ``guidance.orbit.revolutions`` set (a validated copy)."""
    orbit = spec.guidance.orbit.model_copy(update={"revolutions": float(revolutions)})
    guidance = spec.guidance.model_copy(update={"orbit": orbit})
    return spec.model_copy(update={"guidance": guidance})


def plan_orbit(spec, target):
    """``(spec to fly, OrbitPlan or None)``: ``spec`` unchanged (and None) unless its
    ``guidance.orbit.revolutions`` is ``auto`` (module docstring).

    Raises:
        SpecError (key ``guidance.orbit.revolutions``) with inspection disabled: nothing to plan for.
    """
    from breve.errors import SpecError
    from breve.inspection.predict import coverage_gate, predict_coverage

    if spec.guidance.orbit.revolutions != "auto":
        return spec, None
    if not spec.inspection.enabled:
        raise SpecError("'auto' plans the turns from the predicted coverage, and inspection.enabled is false: "
                        "give a number of turns", key="guidance.orbit.revolutions")
    gate = coverage_gate(spec)
    tried, predictions = [], {}
    for n in range(MIN_TURNS, MAX_TURNS + 1):
        pred = predictions[n] = predict_coverage(planned(spec, n), target)
        tried.append((float(n), pred.coverage_visible, pred.t_gate))
        if pred.t_gate is not None and pred.coverage_visible >= gate + MARGIN:
            return planned(spec, n), OrbitPlan(float(n), True, gate, pred, spec.guidance.camera.aim, tried)
        if pred.t_end >= spec.simulation.duration and pred.coverage_visible < max(c for _, c, _ in tried):
            break  # the path no longer ends within the duration and sees less: more turns will not help
    best = max(tried, key=lambda r: r[1])
    return planned(spec, best[0]), OrbitPlan(best[0], False, gate, predictions[int(best[0])],
                                             spec.guidance.camera.aim, tried)
