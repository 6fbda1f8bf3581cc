"""Guards on user input: what a spec, a robot file or a command line gets wrong is said before
(or instead of) a run that would silently mean something else.

Real files and real runs throughout (short missions on the reduced plant where a run is needed).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from breve.errors import SpecError
from breve.spec import load_spec, spec_hash

SPECS = Path(__file__).resolve().parents[1] / "specs"


# -- --set with a mapping value merges like extends ------------------------------------------------


def test_set_with_a_mapping_merges_into_the_section_like_extends(tmp_path):
    base = load_spec(SPECS / "inspection.yaml")
    over = load_spec(SPECS / "inspection.yaml", ["controller={dt: 0.01}"])
    assert over.controller.dt == 0.01
    # the keys the mapping does not give keep the file's values (they were silently null)
    assert over.controller.base.torque_limit == base.controller.base.torque_limit == 0.05
    assert over.controller.base.thrust_limit == base.controller.base.thrust_limit == 2.0
    assert over.controller.ee == base.controller.ee
    # exactly what a child file gives under extends (one merge)
    child = tmp_path / "child.yaml"
    child.write_text(f"extends: {SPECS / 'inspection.yaml'}\ncontroller:\n  dt: 0.01\n", encoding="utf-8")
    assert spec_hash(load_spec(child)) == spec_hash(over)


def test_set_with_a_nested_mapping_and_into_a_list_item():
    base = load_spec(SPECS / "inspection.yaml")
    over = load_spec(SPECS / "inspection.yaml", ["controller={base: {torque_limit: 0.1}}",
                                                 "metrics.gates[0]={limit: 0.5}"])
    assert over.controller.base.torque_limit == 0.1
    assert over.controller.base.thrust_limit == 2.0 and over.controller.base.gains == base.controller.base.gains
    g0, b0 = over.metrics.gates[0], base.metrics.gates[0]
    assert g0.limit == 0.5 and (g0.name, g0.signal, g0.reduction, g0.op) == (b0.name, b0.signal, b0.reduction, b0.op)


def test_a_bad_value_inside_a_merged_mapping_is_blamed_on_the_override():
    with pytest.raises(SpecError) as info:
        load_spec(SPECS / "inspection.yaml", ["controller={dt: fast}"])
    assert info.value.key == "controller.dt" and info.value.location == "--set"


# -- a mission that starts inside the keep-out is refused by check and run --------------------------

#: A sphere target (radius 1 m) with the orbit 0.01 m above it: the camera's sphere (radius 0.04 m)
#: starts 0.275 m (the standoff) below the orbit, i.e. inside the target.
INSIDE = ["target.mesh=sphere", "guidance.orbit.clearance=0.01"]
#: Overrides that make a run short and cheap (the reduced plant), so that the unguarded code
#: finishes it quickly instead of flying the whole orbit.
QUICK = ["simulation.duration=3", "simulation.termination=duration", "plant.model=reduced", "metrics.window_start=0"]


def _cli(capsys, *args: str) -> tuple[int, str, str]:
    from breve.cli import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def _sets(overrides: list[str]) -> list[str]:
    return [a for o in overrides for a in ("--set", o)]


def test_check_refuses_a_robot_starting_inside_the_target_naming_the_clearance(capsys):
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection.yaml"), "-q", *_sets(INSIDE))
    assert code == 2
    assert "[guidance.orbit.clearance]" in err and "now 0.01 m" in err
    # the numbers: the camera's signed distance (measured -0.2247 m) and the clearance at which
    # it clears keep_out.distance, 0.3 + 0.275 + 0.04 = 0.615 m on a sphere
    assert "0.225 m inside the target" in err and "camera" in err
    assert "to 0.615 m or more" in err and "keep_out.distance = 0.3 m" in err


@pytest.mark.parametrize("clearance, ok", [("0.614", False), ("0.615", True)])
def test_the_proposed_clearance_is_the_first_that_passes(capsys, clearance, ok):
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection.yaml"), "-q",
                        *_sets(["target.mesh=sphere", f"guidance.orbit.clearance={clearance}"]))
    assert (code == 0) == ok, err
    if not ok:
        assert "0.299 m from the target's surface" in err and "to 0.615 m or more" in err


def test_run_refuses_it_too_and_writes_nothing(tmp_path, capsys):
    import breve

    code, _, err = _cli(capsys, "run", str(SPECS / "inspection.yaml"), "--out", str(tmp_path / "r"),
                        *_sets(INSIDE + QUICK))
    assert code == 2 and "[guidance.orbit.clearance]" in err and "to 0.615 m or more" in err
    assert not (tmp_path / "r").exists()
    with pytest.raises(SpecError) as info:
        breve.run(SPECS / "inspection.yaml", out=tmp_path / "r2", overrides=INSIDE + QUICK)
    assert info.value.key == "guidance.orbit.clearance" and not (tmp_path / "r2").exists()


def test_inside_the_target_is_refused_even_with_the_keep_out_off(capsys):
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection.yaml"), "-q",
                        *_sets(INSIDE + ["keep_out.enabled=false"]))
    assert code == 2 and "inside the target" in err and "where the start clears the surface" in err
    # outside the target but within keep_out.distance is fine when the keep-out is off
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection.yaml"), "-q",
                        *_sets(["target.mesh=sphere", "guidance.orbit.clearance=0.4", "keep_out.enabled=false"]))
    assert code == 0, err


# -- run prints check's warnings before it starts --------------------------------------------------


def test_run_prints_the_warnings_check_prints_before_the_run_starts(tmp_path, capsys):
    short = ["simulation.duration=3", "simulation.termination=duration", "plant.model=reduced"]
    code, _, check_err = _cli(capsys, "check", str(SPECS / "inspection.yaml"), "-q", *_sets(short))
    assert code == 0
    warned = [line for line in check_err.splitlines() if line.startswith("warning: ")]
    assert any("no step is scored" in w and "metrics.window_start (60 s)" in w for w in warned), check_err
    code, out, err = _cli(capsys, "run", str(SPECS / "inspection.yaml"), "--out", str(tmp_path / "r"), *_sets(short))
    assert code == 0 and "scorecard" in out
    lines = err.splitlines()
    for w in warned:
        assert w in lines, err
    # before the run starts: above the progress bar, which the loop's first report draws
    assert max(lines.index(w) for w in warned) < next(i for i, line in enumerate(lines) if line.startswith("mission"))


def test_breve_run_warns_the_preflight_lines_as_preflight_warnings(tmp_path):
    import breve
    from breve.inspection import load_target
    from breve.model import load_robot
    from breve.sim.loop import prepare
    from breve.sim.preflight import PreflightWarning, preflight_warnings

    short = ["simulation.duration=3", "simulation.termination=duration", "plant.model=reduced"]
    spec = load_spec(SPECS / "inspection.yaml", short)
    robot, target = load_robot(spec.robot.model), load_target(spec.target)
    expected = preflight_warnings(spec, prepare(spec, robot, target), robot)
    assert len(expected) == 1 and "no step is scored" in expected[0]
    with pytest.warns(PreflightWarning) as record:
        breve.run(spec, out=tmp_path / "r")
    assert [str(w.message) for w in record if w.category is PreflightWarning] == expected


# -- the progress bar starts with the run; a campaign file given to run says so ----------------------


@pytest.mark.parametrize("case", ["typo", "missing"])
def test_bad_input_to_run_draws_no_progress_bar(tmp_path, capsys, case):
    spec = tmp_path / "m.yaml"
    if case == "typo":
        spec.write_text("robot:\n  modle: ur3_box\n", encoding="utf-8")
    code, out, err = _cli(capsys, "run", str(spec), "--out", str(tmp_path / "r"))
    assert code == 2 and err.startswith("error: ")
    assert "mission" not in err and "%" not in err and out == ""
    assert ("did you mean 'model'" if case == "typo" else "spec file not found") in err


def test_run_on_a_campaign_file_points_to_breve_campaign(tmp_path, capsys):
    campaign = SPECS / "campaigns" / "omega_ripple.yaml"
    for command in ("run", "check"):
        code, _, err = _cli(capsys, command, str(campaign), *(["--out", str(tmp_path / "r")] if command == "run" else []))
        assert code == 2
        assert "this is a campaign file" in err and f"`breve campaign {campaign}`" in err
        assert "unknown key" not in err
    assert not (tmp_path / "r").exists()


# -- unit slips --------------------------------------------------------------------------------------


@pytest.mark.parametrize("override, key, hint", [
    ("controller.dt=30", "controller.dt is 30 s", "write controller.dt=0.03"),
    ("inspection.camera.h_fov_deg=1.05", "inspection.camera.h_fov_deg is 1.05 deg",
     "write inspection.camera.h_fov_deg=60.16"),
    ("inspection.camera.v_fov_deg=0.785", "inspection.camera.v_fov_deg is 0.785 deg",
     "write inspection.camera.v_fov_deg=44.98"),
    ("guidance.orbit.tilt=30", "guidance.orbit.tilt is 30 rad", "write guidance.orbit.tilt=0.5236"),
])
def test_check_warns_of_a_likely_unit_slip(capsys, override, key, hint):
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection.yaml"), "-q", "--set", override)
    assert code == 0
    line = next((x for x in err.splitlines() if x.startswith("warning: ") and key in x), None)
    assert line is not None and hint in line, err


def test_the_shipped_specs_read_no_unit_slip():
    from breve.sim.preflight import unit_slip_warnings

    for path in SPECS.glob("*.yaml"):
        assert unit_slip_warnings(load_spec(path)) == [], path


def test_a_control_period_of_seconds_that_leaves_a_few_commands_is_refused(tmp_path, capsys):
    over = ["controller.dt=30", "simulation.duration=60", "simulation.termination=duration", "plant.model=reduced"]
    for command in ("check", "run"):
        code, _, err = _cli(capsys, command, str(SPECS / "inspection.yaml"), *_sets(over),
                            *(["--out", str(tmp_path / "r")] if command == "run" else ["-q"]))
        assert code == 2, err
        assert "[controller.dt]" in err and "only 2 commands" in err and "controller.dt=0.03" in err
    assert not (tmp_path / "r").exists()
    # a short test mission at the reference's period is not refused (three steps)
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection.yaml"), "-q", "--set", "simulation.duration=0.09")
    assert code == 0, err


# -- physically impossible inertias are refused by the loader -----------------------------------------

ROBOTS = Path(__file__).resolve().parents[1] / "src" / "breve" / "model" / "robots"
SHOULDER = '<inertia ixx="0.0047625" ixy="0" ixz="0" iyy="0.0047625" iyz="0" izz="0.002025"/>'


def _ur3_with_shoulder(tmp_path, ixx: float, iyy: float, izz: float) -> Path:
    text = (ROBOTS / "ur3_box.urdf").read_text(encoding="utf-8")
    assert text.count(SHOULDER) == 1
    path = tmp_path / "bad_inertia.urdf"
    path.write_text(text.replace(SHOULDER, f'<inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/>'),
                    encoding="utf-8")
    return path


def test_a_urdf_inertia_breaking_the_triangle_inequality_is_refused(tmp_path, capsys):
    from breve.errors import ModelError
    from breve.model import load_robot

    path = _ur3_with_shoulder(tmp_path, 0.001, 0.001, 0.01)   # izz 0.01 > ixx + iyy 0.002; SPD
    with pytest.raises(ModelError) as info:
        load_robot(str(path))
    msg = str(info.value)
    assert info.value.path == str(path) and msg.startswith(f"{path}: link 'shoulder_link'")
    assert "triangle inequality" in msg and "the largest, 0.01, exceeds the sum of the other two, 0.002" in msg
    for command in (["robot", str(path)], ["check", str(SPECS / "inspection.yaml"), "-q", "--set", f"robot.model={path}"]):
        code, _, err = _cli(capsys, *command)
        assert code == 2 and f"{path}: link 'shoulder_link'" in err and "triangle inequality" in err


@pytest.mark.parametrize("izz, ok", [(0.002, True), (0.002 * (1 + 5e-5), True), (0.002 * (1 + 2e-4), False)])
def test_the_triangle_inequality_allows_a_flat_body_and_round_off(tmp_path, izz, ok):
    """A flat disc (izz = ixx + iyy) is a body; past it by the round-off of five significant digits
    (TRIANGLE_RTOL = 1e-4 relative) it is still read as one, past that it is not."""
    from breve.errors import ModelError
    from breve.model import load_robot

    path = _ur3_with_shoulder(tmp_path, 0.001, 0.001, izz)
    if ok:
        assert load_robot(str(path)).n_arm == 6
    else:
        with pytest.raises(ModelError, match="triangle inequality"):
            load_robot(str(path))


def test_an_mjcf_diaginertia_breaking_the_triangle_inequality_is_refused(tmp_path):
    import re

    from breve.errors import ModelError
    from breve.model import load_robot

    text = (ROBOTS / "ur3_box.xml").read_text(encoding="utf-8")
    head, tail = text.split('<body name="shoulder_link"', 1)
    tail = re.sub(r'(fullinertia|diaginertia)="[^"]*"', 'diaginertia="0.001 0.001 0.01"', tail, count=1)
    path = tmp_path / "bad_inertia.xml"
    path.write_text(head + '<body name="shoulder_link"' + tail, encoding="utf-8")
    with pytest.raises(ModelError, match=r"body 'shoulder_link' has principal moments .* triangle inequality") as info:
        load_robot(str(path))
    assert info.value.path == str(path)
