"""One mission state and ``breve run --resume``: a run killed, interrupted or stopped by a full disk
continues from the mission state beside its last intact segment, and the finished log is
bit-identical to the run that was never stopped (every signal's sha256).

The mission: the reference mission on its bus hardware (coverage, keep-out, thruster pulses and
the modulation's remainder, the wheels' state: every part that carries state), 30 s, 100-step
segments, so that kills land between segments at several moments. Kills are real: ``breve run``
in a child process and SIGKILL once its manifest lists the wanted steps.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _full_disk import fill, small_tmpfs  # noqa: F401 - small_tmpfs is a fixture
from conftest import SPECS

import breve
from breve.cli import main
from breve.errors import ResumeError
from breve.runlog import RunLogError, open_run
from breve.sim.state import MissionState

pytestmark = [pytest.mark.filterwarnings("ignore::breve.sim.preflight.PreflightWarning"),
              pytest.mark.filterwarnings("ignore::breve.sim.loop.StabilityWarning")]

MISSION = ["simulation.duration=30", "simulation.termination=duration", "logging.segment_steps=100",
           "metrics.window_start=5"]
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run and its signals' hashes."""
    run = breve.run(SPECS / "inspection.yaml", out=tmp_path_factory.mktemp("resume") / "uninterrupted",
                    overrides=MISSION)
    assert run.status == "complete"
    reader = open_run(run.run_dir)
    return run, reader.array_hashes()


def _child(out: Path) -> subprocess.Popen:
    args = [sys.executable, "-m", "breve.cli", "run", str(SPECS / "inspection.yaml"), "--out", str(out),
            "--no-progress", *[a for o in MISSION for a in ("--set", o)]]
    return subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _listed_steps(out: Path) -> int:
    try:
        return int(json.loads((out / "manifest.json").read_text())["n_steps"])
    except (OSError, ValueError, KeyError):
        return -1


def _stop_when(proc: subprocess.Popen, out: Path, steps: int, sig: int) -> None:
    """Send ``sig`` once the manifest lists at least ``steps`` steps (polled every 10 ms)."""
    deadline = time.monotonic() + 120
    while _listed_steps(out) < steps:
        assert proc.poll() is None, f"the run ended before {steps} steps: {proc.stderr.read().decode()[-2000:]}"
        assert time.monotonic() < deadline
        time.sleep(0.01)
    proc.send_signal(sig)
    proc.wait(timeout=60)


@pytest.mark.parametrize("at", [100, 400, 800])
def test_a_killed_run_resumes_bit_identical(reference, tmp_path, at):
    """SIGKILL once the manifest lists ``at`` steps (the child may be a segment further on); the
    resume keeps the last intact segment with its state and flies the rest: every signal's sha256
    equals the uninterrupted run's, and the summary scores the whole log the same."""
    run, hashes = reference
    out = tmp_path / "killed"
    proc = _child(out)
    _stop_when(proc, out, at, signal.SIGKILL)
    killed = open_run(out)
    assert killed.status == "incomplete" and killed.n_steps >= at
    result = breve.resume(out)
    assert result.status == "complete" and result.outcome.n_steps == 1000
    assert result.resumed_at % 100 == 0 and result.resumed_at >= at   # the speed counts the steps flown now
    assert open_run(out).summary["steps_per_s"] == pytest.approx((1000 - result.resumed_at) / result.wall_time)
    reader = open_run(out)
    assert reader.array_hashes() == hashes
    resumed = reader.manifest["resumed"]
    assert len(resumed) == 1 and resumed[0]["from_status"] == "incomplete" and resumed[0]["forced"] == []
    assert resumed[0]["step"] % 100 == 0 and resumed[0]["step"] >= at
    assert result.scorecard.to_json() == run.scorecard.to_json()
    assert sorted(p.name for p in (out / "segments").iterdir() if p.name.endswith(".parquet")) == \
        [s["name"] for s in reader.segments]   # the killed run's unlisted files are gone


def test_an_interrupted_run_resumes_bit_identical(reference, tmp_path):
    """SIGTERM: the run closes ``interrupted`` with its open segment published and its state; the
    resume goes on from there (the log then has one short segment in the middle)."""
    _, hashes = reference
    out = tmp_path / "interrupted"
    proc = _child(out)
    _stop_when(proc, out, 250, signal.SIGTERM)
    assert proc.returncode == 143
    stopped = open_run(out)
    assert stopped.status == "interrupted"
    assert stopped.segments[-1]["first_step"] + stopped.segments[-1]["n_steps"] == stopped.n_steps
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    reader = open_run(out)
    assert reader.status == "complete" and reader.array_hashes() == hashes
    assert reader.manifest["resumed"][0]["step"] == stopped.n_steps and "interrupt" not in reader.manifest


def test_a_run_stopped_by_a_full_disk_resumes_once_space_is_freed(reference, small_tmpfs):
    """The disk fills at t = 10 s: the run closes ``failed`` with the segments published so far;
    once the filler is deleted the resume completes it, bit-identical."""
    _, hashes = reference
    disk = small_tmpfs("8m")
    out = disk / "run"
    filled = {}

    def fill_at_10s(_fraction, t):
        if t >= 10.0 and not filled:
            filled["path"] = fill(disk)

    with pytest.raises(RunLogError, match="No space left on device"):
        breve.run(SPECS / "inspection.yaml", out=out, overrides=MISSION, progress=fill_at_10s)
    assert open_run(out).status == "failed"
    with pytest.raises(RunLogError):   # the disk is still full: the resume fails the same way
        breve.resume(out)
    filled["path"].unlink()
    result = breve.resume(out)
    assert result.status == "complete"
    assert open_run(out).array_hashes() == hashes


def test_a_corrupt_last_state_falls_back_to_the_one_before(reference, tmp_path):
    """The last checkpoint's bytes damaged: its sha256 fails, the resume takes the state before
    it (the writer keeps two) and still ends bit-identical."""
    run, hashes = reference
    out = tmp_path / "corrupt"
    proc = _child(out)
    _stop_when(proc, out, 500, signal.SIGKILL)
    reader = open_run(out)
    with_state = [s for s in reader.segments if "state" in s]
    assert len(with_state) == 2
    last = out / "segments" / with_state[-1]["state"]["name"]
    data = bytearray(last.read_bytes())
    data[len(data) // 2] ^= 0xFF
    last.write_bytes(bytes(data))
    breve.resume(out)
    reader = open_run(out)
    assert reader.array_hashes() == hashes
    assert reader.manifest["resumed"][0]["step"] == with_state[0]["first_step"] + with_state[0]["n_steps"]


def test_a_resume_refuses_what_it_cannot_continue_and_names_why(reference, tmp_path, capsys):
    run, _ = reference
    with pytest.raises(ResumeError, match="the run is complete; there is nothing to resume"):
        breve.resume(run.run_dir)
    # a copy whose spec.json was edited
    edited = tmp_path / "edited"
    shutil.copytree(run.run_dir, edited)
    manifest = json.loads((edited / "manifest.json").read_text())
    manifest["status"] = "running"
    (edited / "manifest.json").write_text(json.dumps(manifest))
    spec = json.loads((edited / "spec.json").read_text())
    spec["controller"]["dt"] = 0.02
    (edited / "spec.json").write_text(json.dumps(spec))
    with pytest.raises(ResumeError, match=r"its spec \(spec.json\) resolves to sha256"):
        breve.resume(edited)
    # another machine: the fingerprint names what differs; --force resumes and records it
    other = tmp_path / "other"
    shutil.copytree(run.run_dir, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["status"] = "running"
    manifest["provenance"]["machine"]["numba_cpu"] = "another-cpu"
    (other / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ResumeError, match=r"machine: numba_cpu: 'another-cpu' pinned, .* here.*--force"):
        breve.resume(other)
    assert main(["run", "--resume", str(other), "--no-progress"]) == 2
    assert "numba_cpu" in capsys.readouterr().err
    result = breve.resume(other, force=True)
    assert result.status == "complete"
    forced = open_run(other).manifest["resumed"][0]["forced"]
    assert len(forced) == 1 and forced[0].startswith("machine: numba_cpu")
    # the command line: --resume takes no spec, no --set, no --out
    assert main(["run", str(SPECS / "inspection.yaml"), "--resume", str(other)]) == 2
    assert main(["run", "--resume", str(other), "--set", "controller.dt=0.02"]) == 2
    assert "drop --set and --out" in capsys.readouterr().err


def test_a_run_killed_before_its_first_segment_has_no_checkpoint(tmp_path):
    """Killed during start-up's first segment: nothing to resume from, and the error says to run anew."""
    out = tmp_path / "early"
    proc = _child(out)
    deadline = time.monotonic() + 120
    while not (out / "manifest.json").exists():
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    if _listed_steps(out) > 0:
        pytest.skip("the child published a segment before the kill landed")
    with pytest.raises(ResumeError, match="no intact checkpoint to resume from.*run it anew"):
        breve.resume(out)


def test_a_diverged_run_is_not_resumed(tmp_path):
    from conftest import DIAGONAL

    run = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "diverged", overrides=[
        *DIAGONAL, "controller.damping=explicit", "controller.ee.gains.D_rot=2.0", "inspection.enabled=false",
        "simulation.duration=20", "simulation.termination=duration"])
    assert run.status == "diverged"   # dt mu_max 335 under explicit damping (measured: diverges in the first second)
    with pytest.raises(ResumeError, match="diverged at step"):
        breve.resume(run.run_dir)


# -- the state itself ---------------------------------------------------------------------------


@pytest.mark.parametrize("spec, overrides", [
    ("inspection.yaml", []),
    ("inspection_scan.yaml", []),
    ("inspection_ideal.yaml", ["uncertainty.enabled=true", "uncertainty.state_position_std=0.001",
                               "uncertainty.camera_angle_std=0.001", "uncertainty.force_std=0.01",
                               "controller.delay=1"]),
    ("legacy_explicit.yaml", []),
    ("inspection.yaml", ["plant.backend=mujoco"]),
], ids=["hardware", "scan", "noise_delay", "reduced_plant", "mujoco"])
def test_step_from_a_state_is_a_function_of_the_state(spec, overrides):
    """``step(state) -> (state, record)``: from one state taken mid-mission, the period flown twice
    (the mission moved on in between) gives the same record and the same next state, bit for bit;
    the state survives its bytes (the restricted unpickler builds every class it holds)."""
    from breve.inspection import load_target
    from breve.model import robot_from_spec
    from breve.sim.loop import Mission, prepare
    from breve.spec import load_spec

    spec = load_spec(SPECS / spec, overrides)
    robot, target = robot_from_spec(spec.robot), load_target(spec.target)
    mission = Mission(spec, robot, prepare(spec, robot, target))
    for _ in range(120):
        mission.step()
    s0 = MissionState.from_bytes(mission.state().to_bytes())
    s1, r1 = mission.step_from(s0)
    for _ in range(30):
        mission.step()
    s2, r2 = mission.step_from(s0)
    assert r1.keys() == r2.keys()
    for key in r1:
        assert np.array_equal(np.asarray(r1[key]), np.asarray(r2[key])), key
    assert pickle.dumps(s1) == pickle.dumps(s2)
    assert s1.step == s0.step + 1 == 121


def test_a_state_file_cannot_name_other_code():
    class Payload:
        def __reduce__(self):
            return (os.system, ("true",))

    for evil in (pickle.dumps({"format": 1, "state": Payload()}), pickle.dumps(np.memmap)):
        with pytest.raises(ValueError, match="may not name"):
            MissionState.from_bytes(evil)
    with pytest.raises(ValueError, match="not a breve mission state"):
        MissionState.from_bytes(b"not a pickle")
