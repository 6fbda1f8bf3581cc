"""The orbit planned from the target (guidance.orbit.revolutions: auto) and the coverage
prediction it rests on."""

from __future__ import annotations

import math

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
    assert chosen.coverage_visible >= plan.gate + MARGIN[plan.aim] and chosen.t_gate is not None
    assert below.t_gate is None or below.coverage_visible < plan.gate + MARGIN[plan.aim]
    within("plan's prediction - a fresh one", abs(plan.prediction.coverage_visible - chosen.coverage_visible),
           0.0, 0.0)
    record = plan.record()
    assert record["asked"] == {"guidance.orbit.revolutions": "auto"} and record["revolutions"] == n
    assert f"{n:g} turns about the axis tilted 0 deg" in plan.line()
    assert all(t[1] == 0.0 for t in plan.tried)   # the tilt was given (0): only the turns were planned


def test_auto_turns_need_a_camera_and_bad_values_name_the_key():
    spec = load_spec(SPECS / "inspection.yaml", ["guidance.orbit.revolutions=auto", "inspection.enabled=false"])
    with pytest.raises(SpecError) as err:
        plan_orbit(spec, load_target(spec.target))
    assert err.value.key == "guidance.orbit.revolutions"
    with pytest.raises(SpecError) as err:
        load_spec(SPECS / "inspection.yaml", ["guidance.orbit.revolutions=often"])
    assert "guidance.orbit.revolutions" in str(err.value)


def test_check_prints_the_plan_and_warns_when_no_count_passes(capsys):
    """`breve check` on the user-made box and cylinder (3.5 m): the scan aim's plan is 3 turns
    (predicted 1.0000 of the visible area by 262 s); with 200 s for the mission no count passes,
    and the warning names what to change."""
    from breve.cli import check_command

    base = ["target.mesh=" + str(SPECS / "targets" / "box_cylinder.stl"), "target.size=3.5", "target.recentre=true",
            "guidance.orbit.revolutions=auto", "guidance.camera.aim=scan"]
    assert check_command(str(SPECS / "inspection.yaml"), base, quiet=True) == 0
    err = capsys.readouterr().err
    assert "# planned orbit: 3 turns about the axis tilted 0 deg, predicted to cover 1.0000 of the visible area" \
        in err, err
    # a line per candidate as its rollout ends (a hard target's plan takes a minute)
    assert "# planning the orbit: 3 turns about the axis tilted 0 deg: predicted 1.0000 of the visible area, " \
        "passes at 262 s" in err, err
    assert check_command(str(SPECS / "inspection.yaml"), base + ["simulation.duration=200"], quiet=True) == 0
    err = capsys.readouterr().err
    assert "warning: planned orbit: no orbit tried (3/0, 4/0, " in err and "is predicted to pass" in err, err
    # the aim is already scan: only the duration and the speed are left to change
    assert "try a longer simulation.duration or a faster guidance.orbit.cruise_speed" in err, err


def test_auto_tilt_tries_the_second_axis_when_the_first_falls_short():
    """The Kepler model (3.5 m) with the inward aim and 7 turns: about z it is predicted to fall
    short (0.9843 of the visible area), about the axis tilted 90 deg to pass (0.9957 by 677 s)."""
    spec = load_spec(SPECS / "inspection.yaml", [
        "target.mesh=" + str(SPECS / "targets" / "kepler_v009.stl"), "target.size=3.5", "target.recentre=true",
        "guidance.orbit.revolutions=7", "guidance.orbit.tilt=auto"])
    flown, plan = plan_orbit(spec, load_target(spec.target))
    assert [(t[0], t[1]) for t in plan.tried] == [(7.0, 0.0), (7.0, math.pi / 2)]
    assert plan.passes and flown.guidance.orbit.tilt == math.pi / 2 and flown.guidance.orbit.revolutions == 7.0
    within("predicted coverage about z, 7 turns - 0.9843", abs(plan.tried[0][2] - 0.9843), 5e-4, 2.2e-5)
    within("predicted coverage about the tilted axis - 0.9957", abs(plan.tried[1][2] - 0.9957), 5e-4, 2.2e-5)
    assert plan.record()["asked"] == {"guidance.orbit.tilt": "auto"}


def test_breve_run_reports_the_plan_as_it_goes_and_notes_it(tmp_path, capsys):
    """`breve run` with `auto` on a 30 s mission: a line per candidate on stderr before the loop
    (the rollouts end at the duration: no count passes, each sees 0.2381 or less of the visible
    area, and 5 turns less than 4: more will not help), the warning, and the plan in the run's
    manifest."""
    from breve.cli import run_command
    from breve.runlog import open_run

    overrides = ["target.mesh=" + str(SPECS / "targets" / "box_cylinder.stl"), "target.size=3.5",
                 "target.recentre=true", "guidance.orbit.revolutions=auto", "simulation.duration=30"]
    run_command(str(SPECS / "inspection.yaml"), overrides, str(tmp_path / "run"), False, False, True)
    err = " ".join(capsys.readouterr().err.split())
    plan = open_run(tmp_path / "run").manifest["plan"]
    assert not plan["passes"] and [x["revolutions"] for x in plan["tried"]] == [3.0, 4.0, 5.0]
    assert "no orbit tried (3/0, 4/0, 5/0, turns/tilt deg)" in err, err
    for x in plan["tried"]:  # a line per candidate, its number as the manifest holds it
        assert (f"planning the orbit: {x['revolutions']:g} turns about the axis tilted 0 deg: predicted "
                f"{x['coverage_visible']:.4f} of the visible area, never passes") in err, err
    covered = [x["coverage_visible"] for x in plan["tried"]]
    within("3 turns' prediction at 30 s - 0.2381", abs(covered[0] - 0.2381), 5e-4, 2.8e-5)
    assert covered[2] < covered[1]
