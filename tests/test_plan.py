"""The orbit planned from the target (guidance.orbit.revolutions: auto) and the coverage
prediction it rests on."""

from __future__ import annotations

import pytest
from conftest import SPECS
from tolerance import within

from breve.errors import SpecError
from breve.guidance.plan import MARGIN, MIN_TURNS, plan_orbit, planned
from breve.inspection import load_target
from breve.inspection.predict import predict_coverage
from breve.spec import load_spec


def test_a_spec_that_gives_its_turns_is_flown_as_given():
    spec = load_spec(SPECS / "inspection.yaml")
    same, plan = plan_orbit(spec, load_target(spec.target))
    assert same is spec and plan is None


def test_auto_turns_on_the_reference_satellite_are_the_fewest_predicted_to_pass():
    """The reference satellite: 3 and 4 turns leave gaps between the turns unseen (predicted
    0.9807 and 0.9817 of the visible area), 5 (the reference spec's own) pass with the margin
    (0.9988); the count below the plan's does not."""
    spec = load_spec(SPECS / "inspection.yaml", ["guidance.orbit.revolutions=auto"])
    target = load_target(spec.target)
    flown, plan = plan_orbit(spec, target)
    n = plan.revolutions
    assert plan.passes and flown.guidance.orbit.revolutions == n and n > MIN_TURNS   # measured 5
    assert [t[0] for t in plan.tried] == list(range(MIN_TURNS, int(n) + 1))
    chosen = predict_coverage(planned(spec, n), target)
    below = predict_coverage(planned(spec, n - 1), target)
    assert chosen.coverage_visible >= plan.gate + MARGIN and chosen.t_gate is not None
    assert below.t_gate is None or below.coverage_visible < plan.gate + MARGIN
    within("plan's prediction - a fresh one", abs(plan.prediction.coverage_visible - chosen.coverage_visible),
           0.0, 0.0)
    record = plan.record()
    assert record["asked"] == {"guidance.orbit.revolutions": "auto"} and record["revolutions"] == n
    assert f"{n:g} turns" in plan.line()


def test_auto_turns_need_a_camera_and_bad_values_name_the_key():
    spec = load_spec(SPECS / "inspection.yaml", ["guidance.orbit.revolutions=auto", "inspection.enabled=false"])
    with pytest.raises(SpecError) as err:
        plan_orbit(spec, load_target(spec.target))
    assert err.value.key == "guidance.orbit.revolutions"
    with pytest.raises(SpecError) as err:
        load_spec(SPECS / "inspection.yaml", ["guidance.orbit.revolutions=often"])
    assert "guidance.orbit.revolutions" in str(err.value)
