"""Run directories: round trip, schema and finiteness guards (R8), SIGKILL safety (R10) and
bit-for-bit determinism (R11): figures of docs/reliability.md."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _runlog_writer_child import SIGNAL_NAMES, expected
from breve.errors import BreveError
from breve.runlog import (
    CorruptSegmentWarning,
    NonFiniteRecordError,
    RecordSchemaError,
    RunLogError,
    RunWriter,
    open_run,
    provenance,
)

CHILD = Path(__file__).with_name("_runlog_writer_child.py")
SPEC = {"name": "synthetic", "simulation": {"dt": 0.03, "seed": 7}}


def synthetic_records(n: int, seed: int = 0) -> list[dict]:
    """Records of every supported kind: float/int/bool scalars, vectors, a matrix, int and bool
    vectors."""
    rng = np.random.default_rng(seed)
    return [
        {
            "t": 0.03 * k,
            "x": float(rng.standard_normal()),
            "q": rng.standard_normal(13),
            "R": rng.standard_normal((3, 3)),
            "v1": rng.standard_normal(1),
            "n_iter": int(rng.integers(0, 50)),
            "saturated": bool(rng.integers(0, 2)),
            "idx": rng.integers(-5, 5, size=4),
            "flags": rng.integers(0, 2, size=3).astype(bool),
        }
        for k in range(n)
    ]


def write_run(run_dir: Path, records, segment_steps: int, status: str = "complete", **kw):
    with RunWriter(run_dir, SPEC, {"seed": 7, "integrator": "imex_euler", "dt": 0.03},
                   segment_steps=segment_steps, **kw) as w:
        for rec in records:
            w.append(rec)
        w.close(status, summary={"ok": True})
    return open_run(run_dir)


def non_finite_count(run_dir: Path) -> int:
    """Foundnan-style scan: non-finite values in every segment file present (listed or not)."""
    bad = 0
    for path in sorted((run_dir / "segments").glob("*.parquet")):
        table = pq.read_table(path)
        for column in table.columns:
            arr = column.combine_chunks()
            while pa.types.is_fixed_size_list(arr.type):
                arr = arr.flatten()
            if pa.types.is_floating(arr.type):
                bad += int(np.count_nonzero(~np.isfinite(arr.to_numpy(zero_copy_only=False))))
    return bad


# ---- round trip ---------------------------------------------------------------------------------

def test_round_trip_of_two_and_a_half_segments(tmp_path):
    records = synthetic_records(250)
    run = write_run(tmp_path / "run", records, segment_steps=100, spec_yaml="name: synthetic\n")

    assert run.status == "complete" and run.n_steps == 250
    assert [(s["name"], s["first_step"], s["n_steps"]) for s in run.segments] == [
        ("seg_000000.parquet", 0, 100), ("seg_000001.parquet", 100, 100), ("seg_000002.parquet", 200, 50)]
    assert run.signals() == list(records[0])
    np.testing.assert_array_equal(run.steps(), np.arange(250))
    for name in records[0]:
        want = np.array([rec[name] for rec in records])
        got = run.signal(name)
        assert got.shape == want.shape, name
        assert got.dtype == {"f": np.float64, "i": np.int64, "b": np.bool_}[want.dtype.kind], name
        np.testing.assert_array_equal(got, want, err_msg=name)   # exact, not close
    assert run.signal("R").shape == (250, 3, 3) and run.signal("v1").shape == (250, 1)
    assert run.signal("x").shape == (250,)

    assert run.spec == SPEC
    assert (tmp_path / "run" / "spec.yaml").read_text() == "name: synthetic\n"
    assert run.summary == {"ok": True}
    m = run.manifest
    assert (m["seed"], m["integrator"], m["dt"], m["n_steps"]) == (7, "imex_euler", 0.03, 250)
    assert m["schema"]["R"] == {"dtype": "float64", "shape": [3, 3]}
    assert "created" in m and "closed" in m and "error" not in m

    # Column layout as documented in breve.runlog.schema.
    table = pq.read_table(tmp_path / "run" / "segments" / "seg_000002.parquet")
    assert table.schema.field("step").type == pa.int64()
    assert table.schema.field("x").type == pa.float64()
    assert table.schema.field("n_iter").type == pa.int64()
    assert table.schema.field("saturated").type == pa.bool_()
    assert table.schema.field("q").type == pa.list_(pa.float64(), 13)
    assert table.schema.field("R").type == pa.list_(pa.float64(), 9)
    assert json.loads(table.schema.field("R").metadata[b"shape"]) == [3, 3]


@pytest.mark.parametrize("status", ["complete", "interrupted"])
def test_each_full_segment_is_listed_by_its_own_manifest_and_the_last_by_the_final_one(tmp_path, monkeypatch,
                                                                                      status):
    """The order of publication (breve.runlog.writer's docstring): each full segment, its state,
    then a manifest listing both; at close the open partial segment, summary.json, then the final
    manifest, the first to list it (one manifest fewer a run: two fsyncs and an encoding). The
    last segment has a state beside it only where a resume may continue the run (interrupted,
    not complete: two fsyncs and the checkpoint fewer). Every publication is the real one,
    recorded on its way."""
    from breve.runlog import writer

    published = []

    def recording(path, data):
        published.append(path.name)
        publish(path, data)

    publish = writer.publish_bytes
    monkeypatch.setattr(writer, "publish_bytes", recording)
    state = iter(range(100))
    run = write_run(tmp_path / "run", synthetic_records(250), segment_steps=100, status=status,
                    checkpoint=lambda: f"state {next(state)}".encode())
    last = ["seg_000002.state"] if status == "interrupted" else []
    assert published == ["seg_000000.parquet", "seg_000000.state", "manifest.json",
                         "seg_000001.parquet", "seg_000001.state", "manifest.json",
                         "seg_000002.parquet", *last, "summary.json", "manifest.json"]
    # the final manifest lists all three segments and the last two states (KEEP_STATES); a state
    # no longer listed is deleted once the manifest is published
    states = ["seg_000000.state", "seg_000001.state", *last][-2:]
    assert [s["state"]["name"] for s in run.segments if "state" in s] == states
    assert sorted(p.name for p in (tmp_path / "run" / "segments").iterdir()) == sorted(
        ["seg_000000.parquet", "seg_000001.parquet", "seg_000002.parquet", *states])
    assert run.status == status and run.n_steps == 250


_json_scalars = st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False) | st.text()
_json_values = st.recursive(_json_scalars, lambda inner: st.lists(inner, max_size=4)
                            | st.dictionaries(st.text(max_size=5), inner, max_size=4), max_leaves=20)


@given(st.dictionaries(st.text(max_size=6) | st.integers(), _json_values, max_size=6), st.integers(0, 3))
@settings(max_examples=300, deadline=None)
def test_manifest_json_is_the_standard_librarys_indented_text(obj, repeats):
    """json_bytes keeps each entry's indented text by its compact text: the bytes are
    json.dumps(obj, indent=2)'s, on any JSON mapping (int keys, unicode, nesting, -0.0, 1 against
    1.0 against true), the first time and when every entry is kept."""
    from breve.runlog._atomic import json_bytes

    want = (json.dumps(obj, indent=2, allow_nan=False) + "\n").encode()
    for _ in range(1 + repeats):
        assert json_bytes(obj) == want


def test_manifest_json_refuses_what_strict_json_refuses():
    from breve.runlog._atomic import json_bytes

    for bad in ({"x": float("nan")}, {"x": [1.0, float("inf")]}, {"x": {1, 2}}, {(1, 2): 0}):
        with pytest.raises((ValueError, TypeError)):
            json_bytes(bad)
    assert json_bytes({"one": 1}) != json_bytes({"one": 1.0}) != json_bytes({"one": True})


def test_the_opening_files_are_written_and_synced_together(tmp_path):
    """write_all_synced (the run directory's opening: three files and two folders fsynced from a
    thread each) writes every file's bytes, and an error (a folder that is not there) is raised
    once every fsync has finished, with no descriptor left open."""
    from breve.runlog._atomic import write_all_synced

    files = [(tmp_path / f"f{i}", bytes([i]) * (1000 * i + 1)) for i in range(3)]
    write_all_synced(files, [tmp_path])
    assert [p.read_bytes() for p, _ in files] == [data for _, data in files]
    open_fds = len(os.listdir("/proc/self/fd"))
    with pytest.raises(FileNotFoundError):
        write_all_synced(files, [tmp_path, tmp_path / "missing"])
    assert len(os.listdir("/proc/self/fd")) == open_fds
    # a forked child inherits the pool without its threads: it makes its own (else it would hang)
    pid = os.fork()
    if pid == 0:
        try:
            write_all_synced([(tmp_path / "child", b"c")], [tmp_path])
        finally:
            os._exit(0 if (tmp_path / "child").read_bytes() == b"c" else 1)
    deadline = time.monotonic() + 60.0   # the inherited pool's hang (measured: forever) fails, not blocks
    while (done := os.waitpid(pid, os.WNOHANG))[0] == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    if done[0] == 0:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        pytest.fail("the forked child's fsyncs hung")
    assert os.waitstatus_to_exitcode(done[1]) == 0


def test_reader_arrays_are_read_only(tmp_path):
    run = write_run(tmp_path / "run", synthetic_records(5), segment_steps=2)
    with pytest.raises(ValueError):
        run.signal("q")[0, 0] = 1.0


def test_a_zero_step_run_reads_back_empty(tmp_path):
    with RunWriter(tmp_path / "run", SPEC, {}):
        pass
    run = open_run(tmp_path / "run")
    assert run.status == "complete" and run.n_steps == 0 and run.signals() == []
    assert run.summary is None and run.segments == []


def test_a_campaign_session_asks_git_once_per_directory_and_outside_one_every_time(tmp_path):
    """A real repository: inside ``session_git`` a commit made after the first read is not seen
    (the answer is reused, no git call); outside the block, and in another session, it is."""
    import subprocess

    from breve.runlog.provenance import session_git

    def git(*args):
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path, check=True,
                       capture_output=True)

    git("init", "-q")
    (tmp_path / "a.txt").write_text("1")
    git("add", "a.txt")
    git("commit", "-qm", "one")
    with session_git("s1"):
        first = provenance(tmp_path)["git_revision"]
        git("commit", "-qm", "two", "--allow-empty")
        assert provenance(tmp_path)["git_revision"] == first
    second = provenance(tmp_path)["git_revision"]
    assert len(first) == 40 and second != first
    with session_git("s2"):
        assert provenance(tmp_path)["git_revision"] == second


def test_provenance_has_versions_and_survives_outside_git(tmp_path):
    p = provenance(tmp_path)   # tmp_path is not inside a git checkout
    for key in ("python", "numpy", "pinocchio", "pyarrow", "breve"):
        assert isinstance(p[key], str) and p[key], key
    assert p["git_revision"] is None and p["git_dirty"] is None
    here = provenance(Path(__file__).parent)
    assert here["git_revision"] is None or len(here["git_revision"]) == 40
    json.dumps(p, allow_nan=False)


# ---- guards -------------------------------------------------------------------------------------

def test_schema_changes_are_refused_with_a_clear_error(tmp_path):
    rec = synthetic_records(1)[0]
    with RunWriter(tmp_path / "run", SPEC, {}, segment_steps=10) as w:
        w.append(rec)
        cases = {
            "missing ['x']": {k: v for k, v in rec.items() if k != "x"},
            "extra ['y']": {**rec, "y": 1.0},
            "shape (13,)": {**rec, "q": np.zeros(12)},
            "float64 of shape ()": {**rec, "q": 1.0},
            "int64 of shape ()": {**rec, "x": 3, "n_iter": 2.5},   # a float would truncate in an int signal
            "bool": {**rec, "saturated": 1},
            "shape (3, 3)": {**rec, "R": np.zeros(9)},
        }
        for fragment, bad in cases.items():
            with pytest.raises(RecordSchemaError) as err:
                w.append(bad)
            assert fragment in str(err.value), (fragment, str(err.value))
            assert "step 1" in str(err.value)
        w.append({**rec, "x": 3})   # an int in a float signal is accepted
        assert w.n_steps == 2
    run = open_run(tmp_path / "run")
    assert run.n_steps == 2 and run.signal("x")[1] == 3.0


def test_reserved_names_and_keys_are_refused(tmp_path):
    with RunWriter(tmp_path / "a", SPEC, {}) as w:
        with pytest.raises(RecordSchemaError, match="reserved"):
            w.append({"step": 1.0})
    with pytest.raises(RunLogError, match="reserved"):
        RunWriter(tmp_path / "b", SPEC, {"status": "mine"})
    with pytest.raises(RunLogError, match="strict JSON"):
        RunWriter(tmp_path / "c", {"dt": float("nan")}, {})
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists()


def test_non_empty_run_dir_is_refused_and_empty_one_is_used(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(RunLogError, match="not empty") as err:
        RunWriter(tmp_path / "full", SPEC, {})
    assert str(tmp_path / "full") in str(err.value)
    (tmp_path / "empty").mkdir()
    with RunWriter(tmp_path / "empty", SPEC, {}) as w:
        w.append({"x": 1.0})
    assert open_run(tmp_path / "empty").n_steps == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "full"]   # no staging left over


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_record_is_never_published_and_run_closes_diverged(tmp_path, bad):
    records = synthetic_records(150)
    poisoned = {**records[0], "q": records[0]["q"].copy()}
    poisoned["q"][4] = bad
    with RunWriter(tmp_path / "run", SPEC, {}, segment_steps=100) as w:
        for rec in records:
            w.append(rec)
        with pytest.raises(NonFiniteRecordError) as err:
            w.append(poisoned)
        e = err.value
        assert (e.field, e.index, e.step) == ("q", 4, 150)
        assert "'q'" in str(e) and "index 4" in str(e) and "step 150" in str(e)
        assert isinstance(e, BreveError)
        assert w.n_steps == 150
        with pytest.raises(NonFiniteRecordError, match="'x'.*step 150"):
            w.append({**records[0], "x": bad})
        w.close("diverged", error=e.to_error())
    run = open_run(tmp_path / "run")
    assert run.status == "diverged" and run.n_steps == 150
    assert run.error == {"field": "q", "index": 4, "step": 150, "message": e.reason}
    for name in records[0]:   # the published steps are exactly the good records
        np.testing.assert_array_equal(run.signal(name), np.array([r[name] for r in records]))
    assert non_finite_count(tmp_path / "run") == 0


def test_non_finite_first_record_fixes_no_schema(tmp_path):
    with RunWriter(tmp_path / "run", SPEC, {}) as w:
        with pytest.raises(NonFiniteRecordError, match="'a'.*index 0.*step 0"):
            w.append({"a": float("nan"), "b": 1.0})
        assert w.schema is None
        w.append({"c": 2.0})
    run = open_run(tmp_path / "run")
    assert run.signals() == ["c"] and run.n_steps == 1


def test_non_finite_error_escaping_the_block_closes_diverged(tmp_path):
    with pytest.raises(NonFiniteRecordError):
        with RunWriter(tmp_path / "run", SPEC, {}, segment_steps=3) as w:
            for k in range(5):
                w.append({"v": np.array([1.0, float(k)])})
            w.append({"v": np.array([1.0, np.inf])})
    run = open_run(tmp_path / "run")
    assert run.status == "diverged" and run.n_steps == 5
    assert (run.error["field"], run.error["index"], run.error["step"]) == ("v", 1, 5)


def test_exception_in_with_block_closes_failed_and_reraises(tmp_path):
    with pytest.raises(ZeroDivisionError):
        with RunWriter(tmp_path / "run", SPEC, {}, segment_steps=4) as w:
            for k in range(6):
                w.append({"x": float(k)})
            1 / 0
    run = open_run(tmp_path / "run")
    assert run.status == "failed" and run.n_steps == 6   # the open partial segment is kept
    assert run.error["type"] == "ZeroDivisionError" and "division by zero" in run.error["message"]
    assert run.error["step"] == 6


def test_close_rules(tmp_path):
    w = RunWriter(tmp_path / "run", SPEC, {})
    with pytest.raises(RunLogError, match="status must be one of"):
        w.close("ok")
    w.append({"x": 1.0})
    w.close("complete")
    with pytest.raises(RunLogError, match="twice"):
        w.close("complete")
    with pytest.raises(RunLogError, match="after close"):
        w.append({"x": 1.0})


# ---- reader errors ------------------------------------------------------------------------------

def test_reader_on_missing_or_corrupt_directory_names_the_path(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(RunLogError, match="does not exist") as err:
        open_run(missing)
    assert str(missing) in str(err.value) and err.value.path == str(missing)
    (tmp_path / "empty").mkdir()
    with pytest.raises(RunLogError, match="manifest.json is missing"):
        open_run(tmp_path / "empty")
    write_run(tmp_path / "run", synthetic_records(3), segment_steps=2)
    (tmp_path / "run" / "manifest.json").write_text("{ not json")
    with pytest.raises(RunLogError, match="corrupt") as err:
        open_run(tmp_path / "run")
    assert "manifest.json" in str(err.value)


def test_format_versions_older_read_newer_refused(tmp_path):
    """A version-1 manifest (before ``interrupted``) still reads; a newer version than this
    breve knows is refused with what to do, and so is a manifest without a version."""
    import json

    write_run(tmp_path / "run", synthetic_records(3), segment_steps=2)
    path = tmp_path / "run" / "manifest.json"
    manifest = json.loads(path.read_text())
    assert manifest["format_version"] == 2
    for version, error in ((1, None), (3, "newer than this breve reads .* upgrade breve"),
                           (None, "no valid format_version")):
        manifest["format_version"] = version
        path.write_text(json.dumps(manifest))
        if error is None:
            np.testing.assert_array_equal(open_run(tmp_path / "run").steps(), np.arange(3))
        else:
            with pytest.raises(RunLogError, match=error):
                open_run(tmp_path / "run")


def _flip_a_byte(path: Path) -> bytes:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    return bytes(data)


def test_corrupt_segment_reads_the_intact_prefix_and_names_every_corrupt_one(tmp_path):
    """Five 10-step segments, the second with a flipped byte and the fourth truncated: the reader
    returns steps 0-9 (bit-identical to what was written), names both corrupt segments and says
    that the intact ones after the gap are not read; never a value of a corrupt segment."""
    records = synthetic_records(50)
    write_run(tmp_path / "run", records, segment_steps=10)
    segments = tmp_path / "run" / "segments"
    _flip_a_byte(segments / "seg_000001.parquet")
    truncated = segments / "seg_000003.parquet"
    truncated.write_bytes(truncated.read_bytes()[:-1])
    run = open_run(tmp_path / "run")
    assert run.n_steps_listed == 50   # the manifest alone: no segment read, no warning
    with pytest.warns(CorruptSegmentWarning, match=r"steps 0-9 of 50 read; segment seg_000001\.parquet corrupt"):
        q = run.signal("q")
    assert q.shape == (10, 13) and run.n_steps == 10 and not run.intact
    np.testing.assert_array_equal(q, np.stack([r["q"] for r in records[:10]]))
    np.testing.assert_array_equal(run.steps(), np.arange(10))
    assert [(c.name, c.first_step, c.n_steps, c.reason) for c in run.corrupt_segments] == [
        ("seg_000001.parquet", 10, 10, "sha256 mismatch"), ("seg_000003.parquet", 30, 10, "sha256 mismatch")]
    assert run.coverage_note == (
        "steps 0-9 of 50 read; segment seg_000001.parquet corrupt (sha256 mismatch, steps 10-19); "
        "segment seg_000003.parquet corrupt (sha256 mismatch, steps 30-39); 20 steps of intact segments "
        "after the first corrupt one are not read (signals have no gaps)")
    # Strictness where it matters: verify, the bit-identity hashes and a strict reader refuse.
    with pytest.raises(RunLogError, match="seg_000001.parquet corrupt") as err:
        run.verify()
    assert "seg_000003.parquet" in str(err.value) and str(tmp_path / "run") in str(err.value)
    with pytest.raises(RunLogError, match="sha256"):
        run.array_hashes()
    strict = open_run(tmp_path / "run", strict=True)
    for access in (lambda: strict.signal("x"), strict.steps, lambda: strict.n_steps):
        with pytest.raises(RunLogError, match="steps 0-9 of 50 read"):
            access()
    assert len(strict.corrupt_segments) == 2   # naming them never raises

    (segments / "seg_000000.parquet").unlink()   # the first one missing: nothing is read
    with pytest.warns(CorruptSegmentWarning):
        run = open_run(tmp_path / "run")
        assert run.signal("R").shape == (0, 3, 3)
    assert run.corrupt_segments[0].reason == "missing"
    assert run.coverage_note.startswith("no step of 50 read; segment seg_000000.parquet corrupt (missing, steps 0-9)")


def test_intact_run_reads_as_before(tmp_path):
    """No corrupt segment: every step read, no warning, the hashes as ever."""
    import warnings

    records = synthetic_records(25)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = write_run(tmp_path / "run", records, segment_steps=10)
        assert run.n_steps == run.n_steps_listed == 25 and run.intact and run.coverage_note is None
        assert run.corrupt_segments == () and len(run.array_hashes()) == len(records[0])
        open_run(tmp_path / "run", strict=True).verify()


def test_unlisted_segment_from_a_crash_is_ignored(tmp_path):
    """A crash between the segment rename and the manifest update leaves an unlisted file."""
    w = RunWriter(tmp_path / "run", SPEC, {}, segment_steps=10)
    for k in range(25):
        w.append({"x": float(k)})
    segments = tmp_path / "run" / "segments"
    (segments / "seg_000002.parquet").write_bytes(b"half-written garbage")
    (segments / ".seg_000003.parquet.tmp").write_bytes(b"temp")
    run = open_run(tmp_path / "run")   # the writer object is still alive: manifest says running
    assert run.status == "incomplete" and run.n_steps == 20
    np.testing.assert_array_equal(run.signal("x"), np.arange(20.0))


# ---- R10 of docs/reliability.md: SIGKILL at random times ----------------------------------------

KILL_SEGMENT = 100
KILL_CHILD_STEPS = 4000   # ~4.5 s of run at 1 ms per step; every kill comes well before its end
KILL_SLEEP = 0.001        # [s] per step
KILL_BATCH = 4            # children run concurrently (they sleep most of the time)


def _progress(path: Path) -> int | None:
    """Last complete count the child reported, or None if it reported nothing yet."""
    try:
        lines = path.read_bytes().split(b"\n")[:-1]   # a line without "\n" may be half-written
    except FileNotFoundError:
        return None
    return int(lines[-1]) if lines else None


def _kill_plan(rng: np.random.Generator) -> list[tuple[str, float]]:
    """("time", seconds after spawn) or ("step", reported count) at which to SIGKILL."""
    plan = [("time", 0.0),                      # before the interpreter is up
            ("time", float(rng.uniform(0.0, 0.3))),   # during imports / spec writing
            ("step", 0),                        # as soon as the run directory is open
            ("step", int(rng.integers(1, KILL_SEGMENT))),   # inside the first segment
            ("step", KILL_SEGMENT - 1)]         # on the first flush
    while len(plan) < 24:
        if len(plan) % 2:
            plan.append(("time", float(rng.uniform(0.0, 2.5))))
        else:
            plan.append(("step", int(rng.integers(0, 2000))))
    return plan


def _run_batch(tmp_path: Path, batch: list[tuple[int, tuple[str, float]]]) -> list[dict]:
    children = []
    for i, (kind, at) in batch:
        run_dir, progress = tmp_path / f"run{i:02d}", tmp_path / f"progress{i:02d}"
        proc = subprocess.Popen(
            [sys.executable, str(CHILD), str(run_dir), str(progress), str(KILL_CHILD_STEPS),
             str(KILL_SEGMENT), str(KILL_SLEEP)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        )
        children.append({"i": i, "kind": kind, "at": at, "proc": proc, "t0": time.monotonic(),
                         "run_dir": run_dir, "progress": progress, "killed": False})
    while not all(c["killed"] for c in children):
        for c in children:
            if c["killed"]:
                continue
            if c["kind"] == "time":
                due = time.monotonic() - c["t0"] >= c["at"]
            else:
                reported = _progress(c["progress"])
                due = reported is not None and reported >= c["at"]
            if due:
                c["proc"].send_signal(signal.SIGKILL)
                c["killed"] = True
        time.sleep(0.0005)
    for c in children:
        c["proc"].wait(timeout=30)
        stderr = c["proc"].stderr.read().decode()
        c["proc"].stderr.close()
        assert c["proc"].returncode == -signal.SIGKILL, (c["i"], c["proc"].returncode, stderr)
        c["reported"] = _progress(c["progress"])
    return children


def _check_killed_run(c: dict) -> tuple[int, int]:
    """Assert the R10 figures (docs/reliability.md) for one killed child; return (segments checked,
    steps lost)."""
    run_dir, reported = c["run_dir"], c["reported"]
    if not run_dir.exists():
        # Killed before the run directory was published: nothing half-made is visible and a
        # re-run at the same path starts clean.
        assert reported is None, c
        with pytest.raises(RunLogError, match="does not exist"):
            open_run(run_dir)
        with RunWriter(run_dir, SPEC, {}) as w:
            w.append({"x": 1.0})
        assert open_run(run_dir).status == "complete"
        return 0, 0
    run = open_run(run_dir)
    assert run.status == "incomplete", (c, run.manifest["status"])
    assert run.signals() == (SIGNAL_NAMES if run.n_steps else [])
    run.verify()   # every listed segment loads and its sha256 matches
    for seg in run.segments:
        data = (run_dir / "segments" / seg["name"]).read_bytes()
        assert hashlib.sha256(data).hexdigest() == seg["sha256"]
    steps = run.steps()
    np.testing.assert_array_equal(steps, np.arange(run.n_steps))   # contiguous from 0
    for name in run.signals():
        np.testing.assert_array_equal(run.signal(name), expected(name, steps), err_msg=name)
    assert non_finite_count(run_dir) == 0
    appended = reported or 0
    lost = appended - run.n_steps
    # The child reports k after append k returned: the open segment (< segment_steps) may be
    # lost, and a kill between a flush inside append k and the report of k shows lost = -1.
    assert -1 <= lost < KILL_SEGMENT, (c, run.n_steps)
    return len(run.segments), max(lost, 0)


def test_sigkill_at_random_times_loses_at_most_one_segment(tmp_path):
    rng = np.random.default_rng(20260510)
    plan = list(enumerate(_kill_plan(rng)))
    t_start = time.monotonic()
    killed = []
    for b in range(0, len(plan), KILL_BATCH):
        killed += _run_batch(tmp_path, plan[b:b + KILL_BATCH])
    figures = [_check_killed_run(c) for c in killed]
    n_segments = sum(f[0] for f in figures)
    max_lost = max(f[1] for f in figures)
    max_published = max((open_run(c["run_dir"]).n_steps for c in killed if c["reported"] is not None), default=0)
    print(f"\n[R10] {len(killed)} SIGKILLs, {n_segments} segments checked, max steps lost {max_lost} "
          f"(segment {KILL_SEGMENT}), {sum(c['reported'] is None for c in killed)} before open, "
          f"longest run {max_published} steps, {time.monotonic() - t_start:.1f} s")
    assert len(killed) >= 20
    assert n_segments >= 50   # the plan reaches well into the run, not only its start


# ---- R11 of docs/reliability.md: determinism ----------------------------------------------------

def test_identical_records_give_identical_hashes_and_files(tmp_path):
    records = synthetic_records(230, seed=3)
    a = write_run(tmp_path / "a", records, segment_steps=100)
    b = write_run(tmp_path / "b", records, segment_steps=100)
    assert a.array_hashes() == b.array_hashes()
    assert [s["sha256"] for s in a.segments] == [s["sha256"] for s in b.segments]
    c = write_run(tmp_path / "c", synthetic_records(230, seed=4), segment_steps=100)
    assert a.array_hashes()["q"] != c.array_hashes()["q"]   # the hash does see the data
    assert a.array_hashes()["q"] == hashlib.sha256(a.signal("q").tobytes()).hexdigest()


@pytest.mark.filterwarnings("ignore:the matrix subclass:PendingDeprecationWarning")  # np.matrix on purpose
def test_fast_row_fill_stores_what_the_checked_path_stores(tmp_path, monkeypatch):
    """The one-concatenation fill of a row (arrays of the stored dtype and shape, scalars of an
    accepted type) stores the same values as the signal-by-signal path, and a record it cannot
    take (an int array in a float signal, a list, a NumPy scalar, an ndarray subclass such as
    np.matrix, which the concatenation would not flatten) falls back to that path."""
    records = synthetic_records(230, seed=5)
    for k in range(0, 230, 7):  # values only the checked path takes
        records[k]["q"] = records[k]["q"].astype(np.float32).astype(float).tolist()
        records[k]["x"] = np.float32(records[k]["x"])
        records[k]["idx"] = records[k]["idx"].astype(np.int16)
    for k in range(3, 230, 11):  # ndarray subclasses: converted by the checked path, never raw
        records[k]["R"] = np.asmatrix(records[k]["R"])
    n_checked = len(set(range(0, 230, 7)) | set(range(3, 230, 11)))
    took = {"fast": 0, "checked": 0}
    fast, checked = RunWriter._fill_fast, RunWriter._fill_checked

    def counted_fast(self, record, i):
        ok = fast(self, record, i)
        took["fast"] += ok
        return ok

    def counted_checked(self, record, i):
        took["checked"] += 1
        return checked(self, record, i)

    monkeypatch.setattr(RunWriter, "_fill_fast", counted_fast)
    monkeypatch.setattr(RunWriter, "_fill_checked", counted_checked)
    a = write_run(tmp_path / "fast", records, segment_steps=100)
    assert took == {"fast": 230 - n_checked, "checked": n_checked}
    monkeypatch.setattr(RunWriter, "_fill_fast", lambda self, record, i: False)
    b = write_run(tmp_path / "checked", records, segment_steps=100)
    assert a.array_hashes() == b.array_hashes()
    assert [s["sha256"] for s in a.segments] == [s["sha256"] for s in b.segments]
    np.testing.assert_array_equal(a.signal("R")[3], records[3]["R"])   # a matrix through the fast path


def test_separate_processes_write_identical_files(tmp_path):
    runs = []
    for name in ("p1", "p2"):
        subprocess.run([sys.executable, str(CHILD), str(tmp_path / name), str(tmp_path / f"{name}.progress"),
                        "250", "100", "0"], check=True)
        runs.append(open_run(tmp_path / name))
    assert runs[0].status == runs[1].status == "complete" and runs[0].n_steps == 250
    assert runs[0].array_hashes() == runs[1].array_hashes()
    assert [s["sha256"] for s in runs[0].segments] == [s["sha256"] for s in runs[1].segments]


