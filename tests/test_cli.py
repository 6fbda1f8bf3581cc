"""The CLI is thin: its commands are importable functions; exit codes follow the contract."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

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


def test_the_command_line_imports_no_numerics_until_a_command_needs_them():
    """``breve --help`` and the CLI's import load none of the numerical stack (numpy, numba,
    Pinocchio, SciPy, trimesh, pydantic): they are imported by the command that uses them, so the
    help stays light (bench/startup.py: 0.48 s before, 0.25 s after)."""
    heavy = ("numpy", "numba", "pinocchio", "scipy", "trimesh", "pydantic", "pyarrow")
    code = ("import sys, breve.cli\n"
            "from typer.testing import CliRunner\n"
            "res = CliRunner().invoke(breve.cli.app, ['--help'])\n"
            "assert res.exit_code == 0 and 'run' in res.output, res.output\n"
            f"print(','.join(m for m in {heavy!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"breve --help imported {out}"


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
    by_mjcf = json.loads(robot_report(str(Path(rr.ROBOTS_DIR) / "ur3_box.xml"), as_json=True))
    for key in ("frames", "q_nominal", "joints"):  # the MJCF twin is the same robot
        assert by_mjcf[key] == by_name[key], key
    # ... up to the rounding of its joint placements (quaternions there, rpy in the URDF): measured
    # 1.1e-15 relative on cond(Gamma)
    assert by_mjcf["conditioning"] == pytest.approx(by_name["conditioning"], rel=1e-13)
    copy = tmp_path / "arm.urdf"
    shutil.copy(Path(rr.ROBOTS_DIR) / "ur3_box.urdf", copy)
    text = robot_report(str(copy))
    assert "warning: the nominal configuration is singular" in text
    assert "warning" not in robot_report("ur3_box")


# --- first use: help, default output folders, the scorecard's dt * mu_max note, the README ----

REPO = Path(__file__).resolve().parents[1]


def _command_paths():
    """Every command path of the CLI: (), ("run",), ..., ("baseline", "pin"), ..."""
    import typer

    from breve.cli import app

    def walk(cmd, path):
        yield path
        for name, sub in getattr(cmd, "commands", {}).items():
            yield from walk(sub, (*path, name))

    return list(walk(typer.main.get_command(app), ()))


def _collapse(text: str) -> str:
    """Rendered help without the panels' borders and line wraps, to find a help string in it."""
    for ch in "│┃╭╮╰╯─":
        text = text.replace(ch, " ")
    return " ".join(text.split())


@pytest.mark.parametrize("path", _command_paths(), ids=lambda p: " ".join(p) or "breve")
def test_help_shows_switches_and_argument_names(path, capsys, monkeypatch):
    """No `--json <bool>` or `{spec} <str>`: switches bare, arguments by name, valued options by
    metavar; -h is --help; every help text survives rich markup (`[s]` was read as a style)."""
    import typer

    from breve.cli import app

    monkeypatch.setenv("COLUMNS", "100")
    assert main([*path, "--help"]) == 0
    out = capsys.readouterr().out
    assert main([*path, "-h"]) == 0
    assert capsys.readouterr().out == out
    assert "<bool>" not in out and "<str>" not in out and "<int>" not in out and "list[" not in out, out
    usage = next(line for line in out.splitlines() if "Usage:" in line)
    assert "{" not in usage, usage
    cmd = typer.main.get_command(app)
    for name in path:
        cmd = cmd.commands[name]
    flat = _collapse(out)
    assert _collapse(cmd.help.split("\n\n")[0]) in flat
    for param in cmd.params:
        if param.help:
            assert _collapse(param.help) in flat, (param.name, flat)
        if getattr(param, "is_flag", False):
            assert f"{param.opts[0]} " in out   # a bare switch
        elif param.param_type_name == "argument":
            assert param.metavar and param.metavar == param.metavar.upper() and param.metavar in usage
    assert "-h" in out and "--help" in out


def test_run_help_reads_as_documented(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    assert main(["run", "-h"]) == 0
    out = capsys.readouterr().out
    assert "Usage: breve run [OPTIONS] [SPEC]" in out
    flat = _collapse(out)
    for text in ("--set KEY=VALUE", "--out DIR", "--json Print", "--strict Exit 1", "--no-progress No progress",
                 "logging.out_dir defaults to runs", "--resume RUN_DIR Continue a killed", "--force With --resume"):
        assert text in flat, (text, flat)
    assert main(["diagnose", "-h"]) == 0
    flat = _collapse(capsys.readouterr().out)
    assert "--window T0:T1 Time window in seconds" in flat and "[default: v_breve]" in flat


def test_no_arguments_prints_the_command_list_and_exits_0(capsys):
    """`breve` alone is help (exit 0, as docker and cargo); usage errors stay exit 2."""
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "Usage: breve [OPTIONS] COMMAND" in out
    assert all(name in out for name in ("run", "check", "diagnose", "stability", "baseline"))
    assert main(["baseline"]) == 0
    out = capsys.readouterr().out
    assert "pin" in out and "check" in out
    assert main(["run"]) == 2
    assert "breve run takes a spec to run, or --resume RUN_DIR" in capsys.readouterr().err
    assert main(["no-such-command"]) == 2


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """One second of the reference mission (implicit damping) and of the legacy one (explicit)."""
    import warnings

    import breve

    base = tmp_path_factory.mktemp("tiny")
    cut = ["simulation.duration=1", "simulation.termination=duration", "metrics.window_start=0", "controller.gains=spec",
           "inspection.enabled=false"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the explicit law warns about dt * mu_max > 2, by design
        return {name: breve.run(REPO / "specs" / f"{name}.yaml", out=base / name, overrides=cut)
                for name in ("inspection", "legacy_explicit")}


def test_dt_mu_max_row_says_what_it_means_under_the_runs_damping(tiny_runs):
    from breve.runlog import open_run

    implicit = tiny_runs["inspection"].scorecard.row("dt_mu_max_peak")
    explicit = tiny_runs["legacy_explicit"].scorecard.row("dt_mu_max_peak")
    for row, result in ((implicit, tiny_runs["inspection"]), (explicit, tiny_runs["legacy_explicit"])):
        assert row.label == "peak dt * mu_max" and row.op is None and row.status == "report"
        assert row.value == float(open_run(result.run_dir).signal("dt_mu_max").max())  # the value is as before
    assert implicit.note.startswith("implicit damping: stable at any value for the law's own model; above 1 the "
                                    "fastest mode")
    assert explicit.note.startswith("explicit damping: stable below 2")
    # ... and what the loop as flown measured (the multibody plant's period map at the start; the
    # legacy spec flies the reduced plant, which has none)
    assert implicit.note.endswith("the loop as flown, its period map at the start: radius 0.9981 (CoM): stable")
    assert "period map" not in explicit.note
    assert "explicit" not in implicit.note and "explicit" not in implicit.label
    assert implicit.note in _collapse(tiny_runs["inspection"].scorecard.render())
    # Only the dt * mu_max rows get the law's note.
    for result in tiny_runs.values():
        assert [r.name for r in result.scorecard.rows if "damping" in r.note] == ["dt_mu_max_peak"]


def test_stability_and_baselines_default_under_runs(tiny_runs, tmp_path, monkeypatch, capsys):
    """Nothing lands in the current folder but `runs/`: stability/<name>/, baselines/."""
    from breve.cli import stability_command

    monkeypatch.chdir(tmp_path)
    assert stability_command(str(REPO / "specs" / "legacy_explicit.yaml"), samples=8, as_json=True) == 0
    assert (tmp_path / "runs" / "stability" / "legacy_explicit" / "stability.json").is_file()
    run = str(tiny_runs["inspection"].run_dir)
    assert main(["baseline", "pin", run, "ref"]) == 0
    assert (tmp_path / "runs" / "baselines" / "ref.json").is_file()
    assert main(["baseline", "check", "ref", "--run", run]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]
    assert main(["baseline", "pin", run, "ref", "--store", "mine"]) == 0   # --store still wins
    assert (tmp_path / "mine" / "ref.json").is_file()
    capsys.readouterr()
    from breve.campaign.commands import default_campaign_dir

    assert default_campaign_dir("specs/campaigns/omega_ripple.yaml") == Path("runs/campaigns/omega_ripple")


def test_seed_ripple_example_defaults_under_runs():
    import importlib.util

    spec = importlib.util.spec_from_file_location("seed_ripple", REPO / "examples" / "seed_ripple.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.default_out_dir()
    assert out.parts[:2] == ("runs", "seed_ripple") and len(out.parts) == 3


def _readme_python_blocks() -> list[str]:
    import re

    text = (REPO / "README.md").read_text()
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_readme_python_snippets_run(tmp_path, monkeypatch, capsys):
    """Every ```python block of the README runs as written, from a folder holding the specs; the
    first flies a mission that passes its gates, into runs/ there."""
    blocks = _readme_python_blocks()
    assert len(blocks) >= 2
    (tmp_path / "specs").symlink_to(REPO / "specs")
    monkeypatch.chdir(tmp_path)
    spaces = []
    for block in blocks:
        namespace = {"__name__": "__readme__"}
        exec(compile(block, "README.md", "exec"), namespace)
        spaces.append(namespace)
    result = spaces[0]["result"]
    assert result.scorecard.passed and result.status == "complete"
    assert result.run_dir.resolve().parent == (tmp_path / "runs").resolve()
    assert "overall: PASS" in capsys.readouterr().out


def test_check_warns_where_the_outcome_is_predictable(capsys):
    """`breve check` passes a valid spec (exit 0) but says what will go wrong: the legacy law's
    bus mode ripples (dt mu 3.86), the reference gains under explicit damping diverge (camera
    rotation, dt mu 33.48), a run shorter than the scoring window scores nothing; the reference
    mission itself gets no warning."""
    from pathlib import Path

    specs = Path(__file__).resolve().parents[1] / "specs"
    assert main(["check", str(specs / "inspection.yaml"), "-q"]) == 0
    assert "warning:" not in capsys.readouterr().err
    assert main(["check", str(specs / "legacy_explicit.yaml"), "-q"]) == 0
    err = capsys.readouterr().err
    assert "the bus rate mode has dt * mu = 3.86 > 2" in err and "ripple at the control rate" in err, err
    # the sampled law past its limit on the multibody plant: the true loop is unstable, check fails it
    assert main(["check", str(specs / "inspection.yaml"), "-q", "--set", "controller.damping=explicit",
                 "--set", "controller.gains=spec", "--set", "simulation.duration=30"]) == 1
    err = capsys.readouterr().err
    assert "the camera rotation mode has dt * mu = 33.48 > 2" in err and "diverge within seconds" in err, err
    assert "ends before metrics.window_start" in err and "the orbit needs about 655 s" in err, err
