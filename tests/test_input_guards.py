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
    base = load_spec(SPECS / "inspection_ideal.yaml")   # its per-axis limits are the file's, not the defaults
    over = load_spec(SPECS / "inspection_ideal.yaml", ["controller={dt: 0.01}"])
    assert over.controller.dt == 0.01
    # the keys the mapping does not give keep the file's values (they were silently null)
    assert over.controller.base.torque_limit == base.controller.base.torque_limit == 0.05
    assert over.controller.base.thrust_limit == base.controller.base.thrust_limit == 2.0
    assert over.controller.ee == base.controller.ee
    # exactly what a child file gives under extends (one merge)
    child = tmp_path / "child.yaml"
    child.write_text(f"extends: {SPECS / 'inspection_ideal.yaml'}\ncontroller:\n  dt: 0.01\n", encoding="utf-8")
    assert spec_hash(load_spec(child)) == spec_hash(over)


def test_set_with_a_nested_mapping_and_into_a_list_item():
    base = load_spec(SPECS / "inspection_ideal.yaml")   # the idealised bus has per-axis limits to merge into
    over = load_spec(SPECS / "inspection_ideal.yaml", ["controller={base: {torque_limit: 0.1}}",
                                                 "metrics.gates[0]={limit: 0.5}"])
    assert over.controller.base.torque_limit == 0.1
    assert over.controller.base.thrust_limit == 2.0 and over.controller.base.gains == base.controller.base.gains
    g0, b0 = over.metrics.gates[0], base.metrics.gates[0]
    assert g0.limit == 0.5 and (g0.name, g0.signal, g0.reduction, g0.op) == (b0.name, b0.signal, b0.reduction, b0.op)


def test_a_bad_value_inside_a_merged_mapping_is_blamed_on_the_override():
    with pytest.raises(SpecError) as info:
        load_spec(SPECS / "inspection_ideal.yaml", ["controller={dt: fast}"])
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
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection_ideal.yaml"), "-q", *_sets(INSIDE))
    assert code == 2
    assert "[guidance.orbit.clearance]" in err and "now 0.01 m" in err
    # the numbers: the camera's signed distance (measured -0.2247 m) and the clearance at which
    # it clears keep_out.distance, 0.3 + 0.275 + 0.04 = 0.615 m on a sphere
    assert "0.225 m inside the target" in err and "camera" in err
    assert "to 0.615 m or more" in err and "keep_out.distance = 0.3 m" in err


@pytest.mark.parametrize("clearance, ok", [("0.614", False), ("0.615", True)])
def test_the_proposed_clearance_is_the_first_that_passes(capsys, clearance, ok):
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection_ideal.yaml"), "-q",
                        *_sets(["target.mesh=sphere", f"guidance.orbit.clearance={clearance}"]))
    assert (code == 0) == ok, err
    if not ok:
        assert "0.299 m from the target's surface" in err and "to 0.615 m or more" in err


def test_run_refuses_it_too_and_writes_nothing(tmp_path, capsys):
    import breve

    code, _, err = _cli(capsys, "run", str(SPECS / "inspection_ideal.yaml"), "--out", str(tmp_path / "r"),
                        *_sets(INSIDE + QUICK))
    assert code == 2 and "[guidance.orbit.clearance]" in err and "to 0.615 m or more" in err
    assert not (tmp_path / "r").exists()
    with pytest.raises(SpecError) as info:
        breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "r2", overrides=INSIDE + QUICK)
    assert info.value.key == "guidance.orbit.clearance" and not (tmp_path / "r2").exists()


def test_inside_the_target_is_refused_even_with_the_keep_out_off(capsys):
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection_ideal.yaml"), "-q",
                        *_sets(INSIDE + ["keep_out.enabled=false"]))
    assert code == 2 and "inside the target" in err and "where the start clears the surface" in err
    # outside the target but within keep_out.distance is fine when the keep-out is off
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection_ideal.yaml"), "-q",
                        *_sets(["target.mesh=sphere", "guidance.orbit.clearance=0.4", "keep_out.enabled=false"]))
    assert code == 0, err


# -- run prints check's warnings before it starts --------------------------------------------------


def test_run_prints_the_warnings_check_prints_before_the_run_starts(tmp_path, capsys):
    short = ["simulation.duration=3", "simulation.termination=duration", "plant.model=reduced"]
    code, _, check_err = _cli(capsys, "check", str(SPECS / "inspection_ideal.yaml"), "-q", *_sets(short))
    assert code == 0
    warned = [line for line in check_err.splitlines() if line.startswith("warning: ")]
    assert any("no step is scored" in w and "metrics.window_start (60 s)" in w for w in warned), check_err
    code, out, err = _cli(capsys, "run", str(SPECS / "inspection_ideal.yaml"), "--out", str(tmp_path / "r"), *_sets(short))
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
    spec = load_spec(SPECS / "inspection_ideal.yaml", short)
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


@pytest.mark.parametrize("override, key, hint, exit_code", [
    # a 30 s period also makes the true loop unstable: check fails it (exit 1) besides the warning
    ("controller.dt=30", "controller.dt is 30 s", "write controller.dt=0.03", 1),
    ("inspection.camera.h_fov_deg=1.05", "inspection.camera.h_fov_deg is 1.05 deg",
     "write inspection.camera.h_fov_deg=60.16", 0),
    ("inspection.camera.v_fov_deg=0.785", "inspection.camera.v_fov_deg is 0.785 deg",
     "write inspection.camera.v_fov_deg=44.98", 0),
    ("guidance.orbit.tilt=30", "guidance.orbit.tilt is 30 rad", "write guidance.orbit.tilt=0.5236", 0),
])
def test_check_warns_of_a_likely_unit_slip(capsys, override, key, hint, exit_code):
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection_ideal.yaml"), "-q", "--set", override)
    assert code == exit_code, err
    line = next((x for x in err.splitlines() if x.startswith("warning: ") and key in x), None)
    assert line is not None and hint in line, err


def test_the_shipped_specs_read_no_unit_slip():
    from breve.sim.preflight import unit_slip_warnings

    for path in SPECS.glob("*.yaml"):
        assert unit_slip_warnings(load_spec(path)) == [], path


def test_a_control_period_of_seconds_that_leaves_a_few_commands_is_refused(tmp_path, capsys):
    over = ["controller.dt=30", "simulation.duration=60", "simulation.termination=duration", "plant.model=reduced"]
    for command in ("check", "run"):
        code, _, err = _cli(capsys, command, str(SPECS / "inspection_ideal.yaml"), *_sets(over),
                            *(["--out", str(tmp_path / "r")] if command == "run" else ["-q"]))
        assert code == 2, err
        assert "[controller.dt]" in err and "only 2 commands" in err and "controller.dt=0.03" in err
    assert not (tmp_path / "r").exists()
    # a short test mission at the reference's period is not refused (three steps)
    code, _, err = _cli(capsys, "check", str(SPECS / "inspection_ideal.yaml"), "-q", "--set", "simulation.duration=0.09")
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
    for command in (["robot", str(path)], ["check", str(SPECS / "inspection_ideal.yaml"), "-q", "--set", f"robot.model={path}"]):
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


# -- campaign --workers --------------------------------------------------------------------------------


@pytest.mark.parametrize("n", ["-3", "0"])
def test_campaign_workers_below_one_exit_2_naming_the_option(tmp_path, n):
    """-3 made a cluster of no workers that waited forever; 0 silently meant one per core."""
    import subprocess
    import sys

    out = tmp_path / "c"
    proc = subprocess.run([sys.executable, "-m", "breve.cli", "campaign", str(SPECS / "campaigns" / "omega_ripple.yaml"),
                           "--workers", n, "--out", str(out), "--no-progress"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "Invalid value for '--workers'" in proc.stderr and "greater than or equal to 1" in proc.stderr
    assert not out.exists()


def _one_case_campaign(tmp_path, name: str, base: str, *overrides: str) -> Path:
    """A campaign of one 1 s case of ``base`` (inspection off) at dt 0.03 s, with ``overrides``."""
    path = tmp_path / f"{name}.yaml"
    lines = "".join(f"  - {o}\n" for o in ("simulation.duration=1", "simulation.termination=duration", *overrides,
                                            "inspection.enabled=false"))
    path.write_text(f"name: {name}\nbase: {SPECS / base}\noverrides:\n{lines}grid:\n  controller.dt: [0.03]\n",
                    encoding="utf-8")
    return path


def _tiny_campaign(tmp_path) -> Path:
    """One 1 s case on the reduced plant (so that code which does not refuse finishes quickly)."""
    return _one_case_campaign(tmp_path, "tiny", "inspection_ideal.yaml", "plant.model=reduced")


@pytest.mark.parametrize("n", [0, 1.5, True])
def test_run_campaign_refuses_workers_below_one_before_writing(tmp_path, n):
    from breve.campaign import run_campaign
    from breve.campaign._files import CampaignError

    with pytest.raises(CampaignError, match=r"workers \(--workers N\) must be a whole number >= 1, got"):
        run_campaign(_tiny_campaign(tmp_path), tmp_path / "c", workers=n)
    assert not (tmp_path / "c").exists()


def test_run_campaign_with_negative_workers_does_not_hang(tmp_path):
    """In a subprocess: the unguarded code waits forever for a cluster of no workers."""
    import subprocess
    import sys

    code = ("import sys\nfrom breve.campaign import run_campaign\nfrom breve.campaign._files import CampaignError\n"
            "try:\n    run_campaign(sys.argv[1], sys.argv[2], workers=-3)\nexcept CampaignError as e:\n"
            "    print(e)\n    sys.exit(2)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(_tiny_campaign(tmp_path)), str(tmp_path / "c")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "got -3" in proc.stdout, proc.stderr
    assert not (tmp_path / "c").exists()


# -- breve's warnings as one line from the campaign driver and the example ----------------------------


def _ripple_campaign(tmp_path) -> Path:
    """One 1 s case of the legacy explicit law (dt * mu_max = 3.86: a StabilityWarning at once)."""
    return _one_case_campaign(tmp_path, "ripple", "legacy_explicit.yaml")


def _assert_one_line_warnings(stderr: str) -> None:
    lines = stderr.splitlines()
    assert any(x.startswith("warning: dt * mu_max = 3.86 > 2 at t = 0.00 s") for x in lines), stderr
    assert "StabilityWarning" not in stderr and ".py:" not in stderr, stderr


@pytest.mark.parametrize("scheduler", ["synchronous", "cluster"])
def test_campaign_prints_breve_warnings_as_one_line(tmp_path, scheduler):
    import subprocess
    import sys

    where = ["--scheduler", "synchronous"] if scheduler == "synchronous" else ["--workers", "1"]
    proc = subprocess.run([sys.executable, "-m", "breve.cli", "campaign", str(_ripple_campaign(tmp_path)),
                           "--out", str(tmp_path / "c"), "--no-progress", *where],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    _assert_one_line_warnings(proc.stderr)


def test_run_case_prints_breve_warnings_as_one_line_outside_the_cli(tmp_path):
    """The campaign driver as a library (no `breve` entry point installing the format)."""
    import subprocess
    import sys

    code = ("import sys\nfrom breve.campaign import run_campaign\n"
            "r = run_campaign(sys.argv[1], sys.argv[2], scheduler='synchronous')\nsys.exit(0 if r.ok else 1)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(_ripple_campaign(tmp_path)), str(tmp_path / "c")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    _assert_one_line_warnings(proc.stderr)


def test_one_line_warnings_leaves_other_warnings_and_restores_the_handler(capsys):
    import warnings

    from breve.console import one_line_warnings
    from breve.sim.loop import StabilityWarning

    seen = []

    def before(message, category, *args, **kwargs):   # the handler in place before (Python's, pytest's)
        seen.append((str(message), category))

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = before
        with one_line_warnings(), one_line_warnings():   # nested: one line, not two
            warnings.warn("from breve", StabilityWarning)
            warnings.warn("from elsewhere", UserWarning)
        assert warnings.showwarning is before
    assert capsys.readouterr().err == "warning: from breve\n"
    assert seen == [("from elsewhere", UserWarning)]   # handed to the handler it found


@pytest.mark.slow
def test_the_seed_ripple_example_prints_breve_warnings_as_one_line(tmp_path):
    """The example end to end (about 30 s of CPU: the legacy mission and the causal reruns)."""
    import subprocess
    import sys

    example = Path(__file__).resolve().parents[1] / "examples" / "seed_ripple.py"
    proc = subprocess.run([sys.executable, str(example), "--out", str(tmp_path / "seed")],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert any(x.startswith("warning: dt * mu_max = 3.86 > 2") for x in lines), proc.stderr
    assert "StabilityWarning" not in proc.stderr and ".py:" not in proc.stderr, proc.stderr


# -- diagnose and report windows -----------------------------------------------------------------------

#: dt 0.0051 s does not divide 20 s: the loop runs floor(20 / 0.0051) = 3921 periods, the last
#: logged step starts at 3920 * 0.0051 = 19.992 s and ends at 19.9971 s, short of the duration.
ODD_DT = ["controller.dt=0.0051", "simulation.duration=20", "simulation.termination=duration",
          "plant.model=reduced", "inspection.enabled=false", "metrics.window_start=5"]


@pytest.fixture(scope="module")
def odd_run(tmp_path_factory):
    import breve

    res = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path_factory.mktemp("odd") / "run", overrides=ODD_DT)
    assert res.status == "complete" and res.outcome.n_steps == 3921
    return res.run_dir


def test_a_window_may_end_at_the_runs_duration(odd_run, capsys):
    import json

    from breve.diagnostics import window_end
    from breve.runlog import open_run

    t = open_run(odd_run).signal("t")
    assert abs(t[-1] - 19.992) < 1e-9 and window_end(t, 0.0051, 20.0) == 20.0
    code, out, err = _cli(capsys, "diagnose", str(odd_run), "--window", "10:20", "--json")
    assert code == 0, err
    w = json.loads(out)["window"]
    assert abs(w["t1"] - 19.992) < 1e-9 and w["n_steps"] == 3920 - 1961 + 1   # steps at 10.0011 .. 19.992 s
    code, _, err = _cli(capsys, "diagnose", str(odd_run), "--window", "10:20.01")
    assert code == 2 and "reaches outside the run" in err and "may end at t = 20 s at the latest" in err


def test_a_run_that_ended_before_its_duration_may_be_windowed_to_its_last_steps_end(odd_run):
    """Only a run that reached its duration may be windowed up to it: with simulation.duration
    past the run (the guard's or a signal's early end), the run ends at its last step's end."""
    from breve.diagnostics import window_end
    from breve.runlog import open_run

    t = open_run(odd_run).signal("t")
    assert abs(window_end(t, 0.0051, 900.0) - 19.9971) < 1e-9


@pytest.mark.parametrize("window", ["5:3", "10:20.01", "100-150"])
def test_report_refuses_the_windows_diagnose_refuses_with_the_same_message(odd_run, tmp_path, capsys, window):
    code, _, diagnose_err = _cli(capsys, "diagnose", str(odd_run), "--window", window)
    assert code == 2 and diagnose_err.startswith("error: --window")
    out = tmp_path / "report"
    code, stdout, err = _cli(capsys, "report", str(odd_run), "--window", window, "--out", str(out))
    assert code == 2 and err == diagnose_err and stdout == ""
    assert not out.exists()
    # the library refuses it too (write_report, not only the command), before writing anything
    from breve.diagnostics import DiagnosisError
    from breve.diagnostics.diagnose import parse_window
    from breve.diagnostics.report import write_report

    with pytest.raises(DiagnosisError) as exc:
        write_report(odd_run, out, window=parse_window(window))
    assert f"error: {exc.value}" == diagnose_err.strip() and not out.exists()


# -- diagnose: the cold-start line, a line per causal rerun --------------------------------------------


def test_diagnose_says_when_it_compiles_the_kernels(odd_run, tmp_path):
    """On an empty kernel cache (NUMBA_CACHE_DIR) the first stderr line is breve run's cold-start
    line; the process and the warm-up's processes it started are stopped once it is read (the
    compile itself takes twenty seconds or more)."""
    import os
    import signal
    import subprocess
    import sys
    import threading

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty-cache")}
    proc = subprocess.Popen([sys.executable, "-m", "breve.cli", "diagnose", str(odd_run)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    first: list[str] = []
    reader = threading.Thread(target=lambda: first.append(proc.stderr.readline()), daemon=True)
    reader.start()
    reader.join(timeout=120)
    os.killpg(proc.pid, signal.SIGKILL)   # the warm-up's group processes too
    proc.wait()
    assert first and first[0].startswith("breve: compiling ") and \
        "kernels (first use after an install or an edit; about twenty seconds on two cores, cached afterwards)" \
        in first[0], first


def test_diagnose_causal_prints_a_line_per_rerun_unless_no_progress(odd_run, capsys):
    import re

    window = ["--window", "10:20"]
    code, out, err = _cli(capsys, "diagnose", str(odd_run), "--causal", "--no-progress", *window)
    assert code == 0 and "conclusion:" in out
    assert "causal rerun" not in err
    code, out, err = _cli(capsys, "diagnose", str(odd_run), "--causal", *window)   # the rerun is reused
    assert code == 0 and "(reused)" in out
    lines = [x for x in err.splitlines() if x.startswith("causal rerun")]
    # the reduced plant's implicit law: only the multibody rerun is run (the others are skipped)
    assert lines[0] == "causal rerun 1/1: multibody" and re.fullmatch(r"causal reruns: 1 in \d+\.\d s", lines[1]), err
