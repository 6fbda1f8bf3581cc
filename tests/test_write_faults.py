"""Faults of the disk and of stored files, on real file systems: a run whose disk fills mid-run, a
report or a recording written to a full disk (a small tmpfs, :mod:`_full_disk`), and the tools on
a run with a corrupt segment."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import breve
from _full_disk import fill, leftovers, small_tmpfs  # noqa: F401 - small_tmpfs is a fixture
from breve.cli import main
from breve.runlog import RunLogError, RunWriter, open_run
from breve.runlog.writer import RESERVE_NAME

SPECS = Path(__file__).resolve().parents[1] / "specs"
SPEC = {"name": "synthetic"}


def _mission(run_dir: Path, seconds: float = 30.0, segment_steps: int = 250, progress=None):
    """The reference mission cut to ``seconds`` (1000 steps at 30 s, ~2.5 s of wall time)."""
    return breve.run(SPECS / "inspection.yaml", out=run_dir, progress=progress,
                     overrides=[f"simulation.duration={seconds}", "simulation.termination=duration",
                                f"logging.segment_steps={segment_steps}", "metrics.window_start=5"])


# ---- a disk that fills mid-run (item: the manifest stayed "running") ---------------------------

def _append_until_full(run_dir: Path, steps_before: int, before_fill=None):
    """Write 10-step segments; after ``steps_before`` steps (call ``before_fill`` and) fill the
    disk, then append until the writer raises; returns that error."""
    with pytest.raises(RunLogError) as err:
        with RunWriter(run_dir, SPEC, {}, segment_steps=10) as w:
            for k in range(10_000):
                if k == steps_before:
                    if before_fill is not None:
                        before_fill()
                    fill(run_dir.parent)
                w.append({"x": float(k), "v": np.full(3, float(k))})
    return err.value


def test_a_run_whose_disk_fills_is_closed_failed_with_the_error(small_tmpfs):
    disk = small_tmpfs("1m")
    run_dir = disk / "run"
    err = _append_until_full(run_dir, 25)
    # Steps 20-29 fill the third segment, which cannot be published; the manifest still can.
    assert str(err) == (f"{run_dir}: cannot publish segment seg_000002.parquet: [Errno 28] No space left on "
                        "device; the run is closed as failed, 20 steps published and 10 buffered steps lost")
    assert err.path == str(run_dir)
    run = open_run(run_dir)
    assert run.status == "failed"
    assert run.error == {"type": "RunLogError", "step": 30, "published_steps": 20, "unpublished_steps": 10,
                         "message": f"{run_dir}: cannot publish segment seg_000002.parquet: [Errno 28] No space "
                                    "left on device"}
    np.testing.assert_array_equal(run.signal("x"), np.arange(20.0))   # what was published is intact
    run.verify()
    assert leftovers(run_dir) == [] and not (run_dir / RESERVE_NAME).exists()


def test_when_even_the_manifest_cannot_be_written_the_error_says_so(small_tmpfs):
    """The reserve gone too (here deleted by hand before the disk is filled): the manifest cannot
    be replaced, the message says the run reads as incomplete, and it does, its data intact."""
    disk = small_tmpfs("1m")
    run_dir = disk / "run"
    err = _append_until_full(run_dir, 25, before_fill=lambda: (run_dir / RESERVE_NAME).unlink())
    assert str(err) == (f"{run_dir}: cannot publish segment seg_000002.parquet: [Errno 28] No space left on "
                        "device; manifest.json could not be updated either ([Errno 28] No space left on device): "
                        "the run is not recorded as failed and reads as incomplete")
    run = open_run(run_dir)
    assert run.status == "incomplete" and run.error is None
    np.testing.assert_array_equal(run.signal("x"), np.arange(20.0))
    assert leftovers(run_dir) == []


def test_another_error_on_a_full_disk_keeps_both_errors(small_tmpfs):
    """The block raises (ZeroDivisionError) while the disk is full: the open segment cannot be
    published at close; the manifest says failed with that error and the write error."""
    disk = small_tmpfs("1m")
    run_dir = disk / "run"
    with pytest.raises(ZeroDivisionError) as err:
        with RunWriter(run_dir, SPEC, {}, segment_steps=10) as w:
            for k in range(15):
                w.append({"x": float(k)})
            fill(disk)
            1 / 0
    assert "also failed" in err.value.__notes__[0] and "closed as failed" in err.value.__notes__[0]
    run = open_run(run_dir)
    assert run.status == "failed" and run.error["type"] == "ZeroDivisionError"
    assert run.error["write_error"] == (f"{run_dir}: cannot publish segment seg_000001.parquet: [Errno 28] No "
                                        "space left on device")
    assert (run.error["published_steps"], run.error["unpublished_steps"], run.n_steps) == (10, 5, 10)


def test_a_mission_whose_disk_fills_reads_failed_in_the_tools(small_tmpfs, tmp_path, capsys):
    """A real mission: the disk fills at t = 10 s (from the progress callback); the run raises a
    one-line error, its manifest says failed with the error, and diagnose says so."""
    disk = small_tmpfs("8m")
    run_dir = disk / "run"
    state = {"filled": False}

    def fill_at_10s(_fraction, t):
        if t >= 10.0 and not state["filled"]:
            fill(disk)
            state["filled"] = True

    with pytest.raises(RunLogError, match=r"No space left on device; the run is closed as failed, 250 steps "
                                          r"published and 250 buffered steps lost$"):
        _mission(run_dir, progress=fill_at_10s)
    run = open_run(run_dir)
    assert run.status == "failed" and run.n_steps == 250 and "No space left" in run.error["message"]
    assert leftovers(run_dir) == []
    (disk / "filler.bin").unlink()
    assert main(["diagnose", str(run_dir)]) == 0
    out = " ".join(capsys.readouterr().out.split())   # rich wraps the verdict line
    assert "The run failed (" in out and "No space left on device" in out and "250 published steps" in out


# ---- report and recording on a full disk (item: tracebacks, temp files, empty figures/) --------

@pytest.fixture(scope="module")
def mission_run(tmp_path_factory):
    """A 30 s reference mission (1000 steps in four 250-step segments of ~290 KB: 1.2 MB)."""
    run = _mission(tmp_path_factory.mktemp("faults") / "run")
    assert run.status == "complete"
    return run.run_dir


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


# leave: bytes free when the report starts. 0: the first figure cannot be written; 200 KB: a few
# of the eight figures (~490 KB in all, measured) are written before the disk is full.
@pytest.mark.parametrize("leave", [0, 200_000])
def test_report_on_a_full_disk_is_one_error_line_and_leaves_nothing(mission_run, small_tmpfs, capsys, leave):
    disk = small_tmpfs("4m")
    run = disk / "run"
    shutil.copytree(mission_run, run)
    fill(disk, leave=leave)
    assert main(["report", str(run)]) == 2
    captured = capsys.readouterr()
    line = _one_error_line(captured.err)
    assert line.startswith(f"error: {run / 'report'}: cannot write the report ([Errno 28] No space left on device)")
    assert "free space on that disk or write the report elsewhere with --out DIR" in line
    assert "Traceback" not in captured.err and "report:" not in captured.out
    assert not (run / "report").exists() and leftovers(disk) == []
    (disk / "filler.bin").unlink()   # with the space back the same command works
    assert main(["report", str(run)]) == 0 and (run / "report" / "report.html").is_file()


@pytest.mark.parametrize("out", [None, "new/folder/rec.html"])
def test_recording_on_a_full_disk_is_one_error_line_and_leaves_nothing(mission_run, small_tmpfs, capsys, out):
    """256 KiB left: the 1.27 MB recording (measured) is partly written before the disk is full."""
    disk = small_tmpfs("4m")
    run = disk / "run"
    shutil.copytree(mission_run, run)
    fill(disk, leave=256 * 1024)
    target = run / "replay.html" if out is None else disk / out
    args = ["view", str(run), "--record", "--no-progress"] + ([] if out is None else ["--out", str(target)])
    assert main(args) == 2
    captured = capsys.readouterr()
    line = _one_error_line(captured.err)
    assert line == (f"error: {target}: cannot write the recording ([Errno 28] No space left on device); nothing "
                    "of it was left behind: free space on that disk or write it elsewhere with --out FILE")
    assert not target.exists() and not (disk / "new").exists() and leftovers(disk) == []


# ---- a corrupt segment (item: the tools refused the whole run) --------------------------------

def test_tools_read_the_intact_prefix_of_a_run_with_a_corrupt_segment(mission_run, tmp_path, capsys):
    """seg_000002 (steps 500-749) truncated by one byte: diagnose and report use steps 0-499 and
    say so; the reader never hands out the corrupt segment's values."""
    run = tmp_path / "run"
    shutil.copytree(mission_run, run)
    seg = run / "segments" / "seg_000002.parquet"
    seg.write_bytes(seg.read_bytes()[:-1])
    note = ("steps 0-499 of 1000 read; segment seg_000002.parquet corrupt (sha256 mismatch, steps 500-749); "
            "250 steps of intact segments after the first corrupt one are not read (signals have no gaps)")
    intact = open_run(mission_run)
    with pytest.warns(breve.runlog.CorruptSegmentWarning):
        reader = open_run(run)
        np.testing.assert_array_equal(reader.signal("q"), intact.signal("q")[:500])
    assert reader.coverage_note == note

    assert main(["diagnose", str(run)]) == 0
    captured = capsys.readouterr()
    assert f"warning: {run}: {note}" in captured.err   # the reader's warning, one line
    out = " ".join(captured.out.split())   # rich wraps the verdict line
    # The window ends at the last step read, 499 (t = 499 * 0.03 s), not at the run's end.
    assert "14.97] s" in out and f"Corrupt segments: {note}; the steps read were diagnosed." in out

    assert main(["report", str(run), "--out", str(tmp_path / "report")]) == 0
    captured = capsys.readouterr()
    assert f"note: corrupt segments: {note}; the figures and the diagnosis use the steps read" in captured.out
    page = (tmp_path / "report" / "report.html").read_text()
    assert "500 of 1000 read (1 corrupt segments)" in page and "seg_000002.parquet corrupt" in page
