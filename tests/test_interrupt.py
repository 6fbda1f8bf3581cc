"""SIGINT and SIGTERM during a run: the loop stops at the end of a step, every step run is
published, the run is closed ``interrupted`` and the CLI says where and exits 130 / 143.

The two `breve run` subprocesses run side by side (about 10 s of wall time on two cores, most of
it start-up); the in-process tests deliver the signal from the progress callback.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import SPECS
from conftest import short

import breve
from breve.cli import main
from breve.errors import RunInterrupted
from breve.runlog import RunWriter, open_run
from breve.runlog.writer import KEEP_STATES

SEGMENT = 100
CMD = [sys.executable, "-m", "breve.cli", "run", str(SPECS / "inspection.yaml"), "--no-progress",
       "--set", "simulation.duration=900", "--set", "simulation.termination=duration",
       "--set", f"logging.segment_steps={SEGMENT}"]
LINE = re.compile(r"^interrupted by (SIG[A-Z]+) at t = (\d+\.\d) s \(step (\d+)\): (\d+) steps published in (.+)$")


def _default_sigint():
    # A child of a shell's background job inherits SIGINT ignored, and Python then installs no
    # handler for it; give the child the default so that the test sends what Ctrl-C sends.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _published_segments(run_dir) -> int:
    try:
        return len(json.loads((run_dir / "manifest.json").read_text())["segments"])
    except (OSError, ValueError, KeyError):
        return 0   # not opened yet (the manifest is replaced atomically: never half-written)


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """Start one run per signal, signal each once a segment is published; name -> what happened."""
    base = tmp_path_factory.mktemp("interrupt")
    procs = {}
    for name in ("SIGINT", "SIGTERM"):
        out = base / name.lower()
        procs[name] = (out, subprocess.Popen([*CMD, "--out", str(out)], stdout=subprocess.PIPE,
                                             stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint))
    seen = {}
    deadline = time.monotonic() + 90
    while len(seen) < len(procs):
        for name, (out, proc) in procs.items():
            if name in seen:
                continue
            n = _published_segments(out)
            if n >= 1:
                time.sleep(0.1)   # into the next segment: its completed steps are published too
                proc.send_signal(getattr(signal, name))
                seen[name] = n
            elif proc.poll() is not None:
                pytest.fail(f"{name} run ended before publishing a segment: {proc.communicate()[1]}")
        if time.monotonic() > deadline:
            for _, proc in procs.values():
                proc.kill()
            pytest.fail("no segment published within 90 s")
        time.sleep(0.02)
    result = {}
    for name, (out, proc) in procs.items():
        stdout, stderr = proc.communicate(timeout=60)
        result[name] = {"dir": out, "code": proc.returncode, "stdout": stdout, "stderr": stderr,
                        "segments_at_signal": seen[name]}
    return result


@pytest.mark.parametrize(("name", "code"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_signal_closes_the_run_interrupted_with_every_step_published(interrupted, name, code):
    r = interrupted[name]
    out = r["dir"]
    assert r["code"] == code, r["stderr"]
    assert r["stdout"] == ""
    lines = r["stderr"].strip().splitlines()
    m = LINE.match(lines[-1])
    assert m, r["stderr"]
    assert sum(bool(LINE.match(x)) for x in lines) == 1
    sig, t, step, published, where = m.group(1), float(m.group(2)), int(m.group(3)), int(m.group(4)), m.group(5)
    assert (sig, where) == (name, str(out))

    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and "error" not in manifest
    stop = manifest["interrupt"]
    assert stop["signal"] == name and stop["signum"] == getattr(signal, name)
    assert stop["step"] == step == published == manifest["n_steps"]
    dt = manifest["dt"]
    assert stop["t"] == pytest.approx(step * dt) and t == pytest.approx(step * dt, abs=0.051)
    assert published >= SEGMENT * r["segments_at_signal"]   # nothing published before the signal is lost

    reader = open_run(out)
    assert reader.status == "interrupted" and reader.interrupt == stop
    assert reader.n_steps == published
    # Every published segment reads on its own (its sha256, its step column), contiguous from 0;
    # the last may be the open segment's completed steps; no other file (no temp, no half segment).
    expected = 0
    for seg in reader.segments:
        assert seg["first_step"] == expected and 1 <= seg["n_steps"] <= SEGMENT
        steps = pq.read_table(out / "segments" / seg["name"]).column("step").to_numpy()
        np.testing.assert_array_equal(steps, np.arange(expected, expected + seg["n_steps"]))
        expected += seg["n_steps"]
    assert expected == published
    # the segments and the mission states beside the last KEEP_STATES of them (the resume's checkpoints)
    states = [s["state"]["name"] for s in reader.segments if "state" in s]
    assert states == [s["state"]["name"] for s in reader.segments[-len(states):]] and 1 <= len(states) <= KEEP_STATES
    assert sorted(p.name for p in (out / "segments").iterdir()) == sorted([s["name"] for s in reader.segments] + states)
    reader.verify()
    np.testing.assert_array_equal(reader.steps(), np.arange(published))
    for sig_name, spec in reader.schema.items():
        if spec.dtype == "float64":
            assert np.isfinite(reader.signal(sig_name)).all(), sig_name
    np.testing.assert_allclose(reader.signal("t"), dt * np.arange(published), rtol=0, atol=1e-9)
    assert reader.summary["status"] == "interrupted" and reader.summary["interrupt"] == stop


def test_diagnose_names_the_run_interrupted(interrupted, capsys):
    out = interrupted["SIGINT"]["dir"]
    assert open_run(out).n_steps >= 20
    assert main(["diagnose", str(out)]) == 0
    text = " ".join(capsys.readouterr().out.split())   # rich wraps the title and the verdict
    assert "run interrupted" in text   # the evidence table's title
    assert "The run was interrupted by SIGINT at t = " in text
    assert main(["diagnose", str(out), "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    assert j["status"] == "interrupted" and "interrupted by SIGINT" in j["verdict"]["reason"]


def _signal_at(signum, t_signal):
    """A progress callback that sends ``signum`` to this process once t passes ``t_signal``."""
    sent = []

    def progress(_fraction, t):
        if t >= t_signal and not sent:
            sent.append(t)
            os.kill(os.getpid(), signum)
    return progress


def test_api_returns_interrupted_on_sigterm_and_restores_the_handler(tmp_path):
    before = signal.getsignal(signal.SIGTERM)
    res = breve.run(SPECS / "inspection.yaml", out=tmp_path / "term", overrides=short(20),
                    progress=_signal_at(signal.SIGTERM, 3.0))
    assert res.status == "interrupted" and res.exit_code == 143
    assert res.interrupt["signal"] == "SIGTERM" and res.interrupt["step"] == res.outcome.n_steps
    assert 3.0 <= res.outcome.t_end < 20.0
    assert res.interrupt_message().startswith("interrupted by SIGTERM at t = ")
    assert signal.getsignal(signal.SIGTERM) is before
    assert open_run(res.run_dir).status == "interrupted"


def test_api_raises_run_interrupted_on_sigint_after_closing_the_run(tmp_path):
    # Python's own SIGINT handler, whatever this session inherited (ignored in a background job).
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt) as info:
            breve.run(SPECS / "inspection.yaml", out=tmp_path / "int", overrides=short(20),
                      progress=_signal_at(signal.SIGINT, 3.0))
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, inherited)
    exc = info.value
    assert isinstance(exc, RunInterrupted) and exc.signal == "SIGINT" and exc.exit_code == 130
    assert exc.result.status == "interrupted" and str(exc) == exc.result.interrupt_message()
    reader = open_run(tmp_path / "int")
    assert reader.status == "interrupted" and reader.n_steps == exc.result.outcome.n_steps


def test_writer_closes_a_keyboard_interrupt_as_interrupted_with_the_open_segment(tmp_path):
    """A KeyboardInterrupt raised anywhere in the block (not at a step's end): the accepted steps,
    the open segment's included, are published; the half-appended record is not."""
    class HalfRecord(dict):
        def __getitem__(self, key):
            if key == "b":
                raise KeyboardInterrupt
            return super().__getitem__(key)

    with pytest.raises(KeyboardInterrupt):
        with RunWriter(tmp_path / "w", {"spec": 1}, segment_steps=4) as w:
            for i in range(6):
                w.append({"a": float(i), "b": np.full(2, float(i))})
            w.append(HalfRecord(a=99.0, b=np.zeros(2)))
    reader = open_run(tmp_path / "w")
    assert reader.status == "interrupted" and reader.interrupt == {"signal": "SIGINT", "step": 6}
    assert [s["n_steps"] for s in reader.segments] == [4, 2]
    np.testing.assert_array_equal(reader.signal("a"), np.arange(6.0))


@pytest.mark.parametrize(("exc", "code", "line"), [
    (RunInterrupted("interrupted by SIGTERM at t = 1.0 s (step 33): 33 steps published in X", "SIGTERM", 143),
     143, "interrupted by SIGTERM at t = 1.0 s (step 33): 33 steps published in X"),
    (KeyboardInterrupt(), 130, "interrupted by SIGINT"),
])
def test_main_reports_an_interrupt_from_any_command(monkeypatch, capsys, exc, code, line):
    """A command that runs missions inside a larger job (replay, a synchronous campaign, ...) ends
    with the run's RunInterrupted; `main` says so and exits with the signal's code."""
    import breve.cli as cli

    def interrupted(*_a, **_k):
        raise exc
    monkeypatch.setattr(cli, "check_command", interrupted)
    assert main(["check", "whatever.yaml"]) == code
    assert capsys.readouterr().err.strip().splitlines()[-1] == line


def test_report_names_the_run_interrupted(interrupted, tmp_path):
    from breve.diagnostics.report import write_report

    paths = write_report(interrupted["SIGTERM"]["dir"], tmp_path / "report", embed=False)
    page, md = paths.html.read_text(), paths.markdown.read_text()
    assert 'data-run-status="interrupted"' in page and "Run INTERRUPTED" in md
    assert "(SIGTERM at t = " in md and "a signal (SIGINT or SIGTERM) stopped the run" in md


_SIGINT_INSIDE_TRIMESH = r"""
import importlib.abc, os, signal, sys

class SigintOnImport(importlib.abc.MetaPathFinder):
    # Ctrl-C at the instant trimesh imports its optional 'path' part, inside its own
    # try/except BaseException: the KeyboardInterrupt Python raises there is swallowed.
    def find_spec(self, name, path, target=None):
        if name == "trimesh.path":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None

sys.meta_path.insert(0, SigintOnImport())
from breve.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_ctrl_c_during_start_up_is_honoured_even_where_a_library_swallows_it(tmp_path):
    """SIGINT while trimesh imports its optional parts (under ``except BaseException``, so the
    KeyboardInterrupt is caught there: before the fix the run went on and completed with exit 0):
    `breve run` exits 130 with one line, and no run directory appears."""
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", _SIGINT_INSIDE_TRIMESH, "run", str(SPECS / "inspection.yaml"),
                           "--no-progress", *[a for o in short(3) for a in ("--set", o)], "--out", str(out)],
                          capture_output=True, text=True, timeout=300, preexec_fn=_default_sigint)
    assert proc.returncode == 130, proc.stderr
    assert "interrupted by SIGINT during start-up, before the run directory opened: nothing written" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    assert not any(tmp_path.iterdir()), list(tmp_path.iterdir())  # no staging folder left either
