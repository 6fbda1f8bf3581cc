"""The CLI is thin: its commands are importable functions; exit codes follow the contract."""

from __future__ import annotations

import json
import subprocess
import sys

from breve.cli import main, nominal_conditioning, robot_report
from breve.model import load_robot


def test_robot_report_prints_summary_and_conditioning():
    text = robot_report("ur3_box")
    assert "total mass = 15.6800 kg" in text
    assert "s_min(Gamma)" in text and "s_min(J_e)" in text


def test_robot_report_json_matches_the_dynamics():
    report = json.loads(robot_report("ur3_box", as_json=True))
    cond = nominal_conditioning(load_robot("ur3_box"))
    assert report["conditioning"]["s_min_G"] == cond.s_min_G
    assert report["conditioning"]["s_min_J"] == cond.s_min_J
    assert abs(report["mass"] - 15.68) < 1e-12
    # The nominal configuration is chosen well away from singularity (measured 0.0996).
    assert 0.05 < cond.s_min_G < 1.0


def test_bad_robot_exits_2_with_a_message(tmp_path, capsys):
    missing = tmp_path / "nope.urdf"
    assert main(["robot", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "robot file not found" in err and str(missing) in err


def test_console_script_runs_in_a_subprocess():
    out = subprocess.run(
        [sys.executable, "-m", "breve.cli", "robot", "ur3_box", "--json"],
        capture_output=True, text=True, check=True,
    )
    assert json.loads(out.stdout)["nv"] == 12


def test_version_flag(capsys):
    import breve

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"breve {breve.__version__}"


def test_check_validates_without_running_and_round_trips(tmp_path, capsys):
    from pathlib import Path

    from breve.spec import load_spec, load_spec_text

    spec = Path(__file__).resolve().parents[1] / "specs" / "legacy_explicit.yaml"
    assert main(["check", str(spec)]) == 0
    out = capsys.readouterr()
    assert load_spec_text(out.out) == load_spec(spec)  # the printed spec is the resolved one
    assert "# ok: legacy_explicit" in out.err
    assert main(["check", str(spec), "-q", "--set", "guidance.camera.standoff=3.0"]) == 2
    assert "guidance.camera.standoff" in capsys.readouterr().err


def test_breve_warnings_are_one_line_without_a_source_line(tmp_path):
    """A deprecated key and the dt * mu_max warning reach the user as `warning: ...` lines: the
    message, not the place in breve that raised it."""
    from pathlib import Path

    spec = Path(__file__).resolve().parents[1] / "specs" / "legacy_truth.yaml"
    proc = subprocess.run([sys.executable, "-m", "breve.cli", "run", str(spec), "--no-progress",
                           "--out", str(tmp_path / "r"), "--set", "simulation.dt=0.03",
                           "--set", "simulation.duration=1", "--set", "inspection.enabled=false"],
                          capture_output=True, text=True, check=True)
    lines = proc.stderr.splitlines()
    assert "warning: --set: 'simulation.dt' is deprecated; write 'controller.dt' instead" in lines
    assert any(line.startswith("warning: dt * mu_max = 3.86 > 2") for line in lines), proc.stderr
    assert ".py:" not in proc.stderr, proc.stderr


def test_a_shipped_robot_file_describes_the_same_robot_as_its_name(tmp_path):
    """`breve robot <the shipped URDF>` is `breve robot ur3_box` (frames, nominal arm), and a copy
    of the file elsewhere (zero arm angles: a singular pose) is said to be singular."""
    import shutil
    from pathlib import Path

    import breve.model.reference_robot as rr

    by_name = json.loads(robot_report("ur3_box", as_json=True))
    by_path = json.loads(robot_report(str(Path(rr.ROBOTS_DIR) / "ur3_box.urdf"), as_json=True))
    assert by_path["frames"] == by_name["frames"] and by_path["q_nominal"] == by_name["q_nominal"]
    assert by_path["conditioning"] == by_name["conditioning"]
    copy = tmp_path / "arm.urdf"
    shutil.copy(Path(rr.ROBOTS_DIR) / "ur3_box.urdf", copy)
    text = robot_report(str(copy))
    assert "warning: the nominal configuration is singular" in text
    assert "warning" not in robot_report("ur3_box")
