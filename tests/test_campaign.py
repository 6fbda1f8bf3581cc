"""Campaigns on a real Dask LocalCluster: specs, results, R11 serial vs parallel, R12 worker death
(figures of docs/reliability.md).

The shipped ``omega_ripple`` campaign is shortened to 30 s of mission with a stronger reaction-wheel
limit (``controller.base.torque_limit=0.2``): the wheel limit bounds the explicit period-2 cycle,
and at the shipped 0.05 N m the ripple's share of the last 40 % of a 30 s run is too small to be
the dominant SVD direction (lag-1 measured -0.72 at 30 s but -0.44 at 40 s, -0.27 at 60 s); at
0.2 N m it dominates from 20 s on (measured -0.91, -0.83, -0.93, -0.96 at 20, 30, 40, 60 s, on
the sphere target). A *smaller* limit, the other way round, hides it (+0.98 at 0.02 N m). The
other three cases read +1.00 either way. Each test says what it measured when its bound was set.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from breve.campaign import (
    CampaignError,
    SeedCount,
    campaign_report,
    load_campaign,
    local_cluster,
    plan_cases,
    replay_case,
    ripple_verdict,
    run_campaign,
)
from breve.campaign.commands import campaign_command, replay_command
from breve.errors import SpecError
from breve.runlog import RunWriter, open_run

ROOT = Path(__file__).resolve().parents[1]
OMEGA = ROOT / "specs" / "campaigns" / "omega_ripple.yaml"
SWEEP = ROOT / "specs" / "campaigns" / "gain_dt_sweep.yaml"
SHORT = ["simulation.duration=30", "controller.base.torque_limit=0.2", "metrics.window_start=10"]
RIPPLE_CASE = "c000-dt=0.03-damping=explicit"

pytestmark = pytest.mark.filterwarnings("ignore::breve.sim.loop.StabilityWarning")


def _hashes(campaign_dir: Path) -> dict[str, dict[str, str]]:
    cases = Path(campaign_dir) / "cases"
    return {p.name: open_run(p).array_hashes() for p in sorted(cases.iterdir()) if not p.name.startswith(".")}


def _hidden(campaign_dir: Path) -> list[str]:
    return [p.name for p in (Path(campaign_dir) / "cases").iterdir() if p.name.startswith(".")]


@pytest.fixture(scope="module")
def cluster():
    """One 2-worker LocalCluster (processes, 1 thread each) shared by the tests of this module."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cl = local_cluster(2)
    try:
        yield cl
    finally:
        cl.close()


@pytest.fixture(scope="module")
def parallel(cluster, tmp_path_factory):
    """The shortened omega_ripple campaign on the 2-worker cluster, with its progress calls."""
    calls = []
    out = tmp_path_factory.mktemp("omega") / "parallel"
    t0 = time.perf_counter()
    result = run_campaign(OMEGA, out, scheduler=cluster.scheduler_address, extra_overrides=SHORT,
                          progress=lambda done, total, rec: calls.append((done, total, rec and rec["case_id"])))
    result.test_wall = time.perf_counter() - t0
    result.calls = calls
    return result


# --------------------------------------------------------------------------------------------
# Specs (no runs)
# --------------------------------------------------------------------------------------------


def test_shipped_campaigns_plan_stable_readable_cases():
    omega = plan_cases(load_campaign(OMEGA))
    assert [c.case_id for c in omega] == [
        "c000-dt=0.03-damping=explicit", "c001-dt=0.03-damping=implicit",
        "c002-dt=0.01-damping=explicit", "c003-dt=0.01-damping=implicit"]
    assert all(c.spec.simulation.duration == 150 and c.spec.simulation.termination == "duration" for c in omega)
    assert omega[2].spec.controller.dt == 0.01 and omega[2].spec.controller.damping == "explicit"
    sweep = plan_cases(load_campaign(SWEEP))
    assert len(sweep) == 9 and sweep[5].case_id == "c005-gains.D=2-dt=0.01"
    assert {c.spec.controller.damping for c in sweep} == {"explicit"}
    assert sweep[7].spec.controller.base.gains.D == 4 and sweep[7].spec.controller.dt == 0.02
    # Planning twice gives the same ids, seeds and spec hashes.
    assert [(c.case_id, c.seed, c.spec_sha256) for c in plan_cases(load_campaign(SWEEP))] == \
        [(c.case_id, c.seed, c.spec_sha256) for c in sweep]


def test_seeds_come_from_the_campaign_entropy(tmp_path):
    base = str(ROOT / "specs" / "inspection_ideal.yaml")
    spec = load_campaign({"name": "s", "base": base, "grid": {"controller.dt": [0.03, 0.01]},
                          "seeds": {"count": 3}, "entropy": 12345})
    cases = plan_cases(spec)
    assert isinstance(spec.seeds, SeedCount) and len(cases) == 6
    children = np.random.SeedSequence(12345).spawn(6)
    for case, child in zip(cases, children):
        assert case.seed == int(child.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
        assert case.spec.simulation.seed == case.seed and case.spawn_key == child.spawn_key
    assert cases[4].case_id == "c004-dt=0.01-rep=1"
    assert len({c.seed for c in cases}) == 6
    # A listed seed axis sets exactly those seeds; the default entropy follows the name.
    listed = plan_cases(load_campaign({"name": "s", "base": base, "seeds": [7, 11]}))
    assert [(c.case_id, c.seed) for c in listed] == [("c000-seed=7", 7), ("c001-seed=11", 11)]
    assert load_campaign({"name": "s", "base": base}).resolved_entropy != \
        load_campaign({"name": "t", "base": base}).resolved_entropy


@pytest.mark.parametrize("text, key, line", [
    ("name: x\nbase: ../specs/inspection_ideal.yaml\ngrdi: {controller.dt: [0.01]}\n", "grdi", 3),
    ("name: x\nbase: ../specs/inspection_ideal.yaml\nzip:\n  controller.dt: [0.01, 0.02]\n"
     "  controller.damping: [implicit]\n", "zip", 3),
    ("name: x\nbase: ../specs/inspection_ideal.yaml\ngrid:\n  controller.dt: []\n", "grid.controller.dt", 4),
    ("name: x\nbase: ../specs/inspection_ideal.yaml\nseeds: {cnt: 3}\n", "seeds.cnt", 3),
    ("name: x\nbase: ../specs/nope.yaml\n", "base", 2),
    ("base: ../specs/inspection_ideal.yaml\n", "name", 1),
])
def test_bad_campaign_specs_name_the_key_and_file(tmp_path, text, key, line):
    folder = tmp_path / "campaigns"
    folder.mkdir()
    (tmp_path / "specs").symlink_to(ROOT / "specs")
    path = folder / "bad.yaml"
    path.write_text(text)
    with pytest.raises(SpecError) as info:
        load_campaign(path)
    assert info.value.key == key, str(info.value)
    assert info.value.location.startswith(f"{path}:{line}:"), str(info.value)


def test_campaign_level_and_case_level_spec_errors():
    base = str(ROOT / "specs" / "inspection_ideal.yaml")
    # A misspelt axis key makes every case invalid: a campaign error naming the key.
    with pytest.raises(SpecError, match="gainz"):
        plan_cases(load_campaign({"name": "x", "base": base, "grid": {"controller.base.gainz.D": [1, 2]}}))
    # A bad common override names itself.
    with pytest.raises(SpecError, match=r"overrides\[0\]"):
        plan_cases(load_campaign({"name": "x", "base": base, "overrides": ["controller.dt=-1"]}))
    # An extra override may not set a varied key.
    with pytest.raises(SpecError, match="varies"):
        plan_cases(load_campaign({"name": "x", "base": base, "grid": {"controller.dt": [0.01]}}),
                   ["controller.dt=0.02"])
    # One bad value is a case failure only.
    cases = plan_cases(load_campaign({"name": "x", "base": base, "grid": {"controller.base.gains.D": [2, -1]}}))
    assert cases[0].error is None and "controller.base.gains.D" in cases[1].error and cases[1].spec is None


def test_jobqueue_is_optional_and_the_folder_is_locked(tmp_path):
    from breve.campaign import jobqueue_cluster
    from breve.campaign._files import DirLock

    try:
        import dask_jobqueue  # noqa: F401
    except ImportError:
        with pytest.raises(CampaignError, match="pip install dask-jobqueue"):
            jobqueue_cluster("slurm", cores=1, memory="1GB")
    spec = {"name": "locked", "base": str(ROOT / "specs" / "inspection_ideal.yaml")}
    (tmp_path / "out").mkdir()
    with DirLock(tmp_path / "out"):
        with pytest.raises(CampaignError, match="another campaign driver"):
            run_campaign(spec, tmp_path / "out", scheduler="synchronous")


_UNGUARDED = """
import sys
from breve.campaign import run_campaign
run_campaign({"name": "g", "base": sys.argv[2], "grid": {"simulation.seed": [0, 1]},
              "overrides": ["simulation.duration=0.1", "simulation.termination=duration"]},
             out_dir=sys.argv[1], workers=1)
"""


def test_a_script_calling_run_campaign_unguarded_is_told_to_guard_it(tmp_path):
    """A real LocalCluster's worker process imports the driving script again (as ``__mp_main__``):
    called at the script's top level, run_campaign would start a second driver there, which used
    to stop on the folder's lock ("another campaign driver is running"). It now names the script
    and the fix, and the driver exits non-zero (measured 2.4 s)."""
    script = tmp_path / "unguarded.py"
    script.write_text(_UNGUARDED)
    done = subprocess.run([sys.executable, str(script), str(tmp_path / "out"), str(ROOT / "specs" / "inspection.yaml")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    assert f"{script}: run_campaign was called while a worker process imported this script" in done.stderr
    assert 'put the call under `if __name__ == "__main__":`' in done.stderr


def test_ripple_verdict_reads_the_coefficient_not_the_autocorrelation(tmp_path):
    """A growing period-2 (rho = -1.05) reads lag-1 = -1.000 (the classical autocorrelation would
    read 1/rho = -0.95 only because |rho| is close to 1); a slow sine reads +1.000."""
    k = np.arange(400)
    for name, s in (("p2", (-1.05) ** k * 1e-3), ("smooth", np.sin(0.01 * k))):
        with RunWriter(tmp_path / name, {"name": name}) as w:
            for i in k:
                w.append({"t": 0.03 * i, "v_breve": s[i] * np.array([0.2, 1.0, 0.1]), "dt_mu_max": 1.0 + i / 400})
        out = ripple_verdict(tmp_path / name)
        assert out["n_window"] == 160 and out["dt_mu_max_peak"] == pytest.approx(1.0 + 399 / 400)
        expect = ("period-2", -1.0) if name == "p2" else ("smooth", 1.0)
        assert out["verdict"] == expect[0] and out["lag1"] == pytest.approx(expect[1], abs=1e-3)


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------


def test_omega_ripple_period2_only_above_the_limit_under_explicit(parallel):
    """The seed's causal test: measured lag-1 -0.96 (0.03, explicit; -0.83 on the sphere target
    before the reference mission moved to the satellite) and +1.000 for the other three."""
    lag = {r["case_id"]: r["ripple"]["lag1"] for r in parallel.records}
    verdict = {r["case_id"]: r["ripple"]["verdict"] for r in parallel.records}
    assert verdict.pop(RIPPLE_CASE) == "period-2", lag
    assert lag[RIPPLE_CASE] < -0.6, lag
    assert set(verdict.values()) == {"smooth"}, lag
    assert min(v for k, v in lag.items() if k != RIPPLE_CASE) > 0.99, lag
    peaks = {r["values"]["controller.dt"]: r["dt_mu_max_peak"] for r in parallel.records}
    assert peaks[0.03] == pytest.approx(3.86, abs=0.02) and peaks[0.01] == pytest.approx(1.287, abs=0.01)


def test_results_table_manifest_and_layout(parallel):
    out = parallel.out_dir
    table = pq.read_table(out / "results.parquet")
    rows = table.to_pylist()
    assert [r["case_id"] for r in rows] == [c.case_id for c in parallel.cases]
    for col in ("controller.dt", "controller.damping", "seed", "status", "attempts", "wall_time_s", "n_steps",
                "camera_position_error_p99", "bus_pointing_error_p99", "dt_mu_max_peak", "ripple_lag1",
                "ripple_verdict", "dt_mu_max_peak_gate"):
        assert col in table.column_names, col
    assert all(r["status"] == "complete" and r["attempts"] == 1 for r in rows)
    assert [r["n_steps"] for r in rows] == [1000, 1000, 3000, 3000]
    # The ripple shows in the pointing error: measured 18.7 deg vs 0.017 deg at dt 0.03.
    assert rows[0]["bus_pointing_error_p99"] > 100 * rows[1]["bus_pointing_error_p99"]
    assert (out / "results.csv").read_text().splitlines()[0].startswith('"case_id","controller.dt"')
    manifest = json.loads((out / "campaign.json").read_text())
    assert manifest["entropy"] == load_campaign(OMEGA).resolved_entropy
    assert manifest["entropy_source"] == "sha256(name)[:16]"
    assert [c["seed"] for c in manifest["cases"]] == [r["seed"] for r in rows]
    assert all(len(c["spec_sha256"]) == 64 for c in manifest["cases"])
    assert manifest["provenance"]["numpy"] == np.__version__
    assert manifest["sessions"][-1]["n_run"] == 4
    for rec in parallel.records:   # each case's run log carries its seed and spec hash
        reader = open_run(out / "cases" / rec["case_id"])
        assert reader.manifest["seed"] == rec["seed"] and reader.manifest["spec_sha256"] == rec["spec_sha256"]
    assert json.loads((out / "failures.json").read_text()) == []
    assert _hidden(out) == []
    assert parallel.calls[0] == (0, 4, None) and parallel.calls[-1][:2] == (4, 4)
    assert sorted(c[2] for c in parallel.calls[1:]) == [c.case_id for c in parallel.cases]


def test_serial_and_parallel_give_identical_hashes(parallel, tmp_path):
    """R11 (d) of docs/reliability.md: the synchronous path (in this process, case after case) vs 2
    worker processes."""
    serial = run_campaign(OMEGA, tmp_path / "serial", scheduler="synchronous", extra_overrides=SHORT)
    assert serial.ok and serial.n_run == 4
    a, b = _hashes(parallel.out_dir), _hashes(serial.out_dir)
    assert a == b and len(a) == 4 and all(len(h) > 20 for h in a.values())


def test_replay_reproduces_the_case_bit_for_bit(parallel, tmp_path):
    """R11 (c) and R12 of docs/reliability.md: a case replayed alone from its archived spec and seed
    gives the same arrays."""
    run_dir = replay_case(parallel.out_dir, RIPPLE_CASE, out=tmp_path / "replay")
    assert open_run(run_dir).array_hashes() == open_run(parallel.run_dir(RIPPLE_CASE)).array_hashes()
    assert open_run(run_dir).manifest["seed"] == parallel.record(RIPPLE_CASE)["seed"]
    with pytest.raises(CampaignError, match="no case"):
        replay_case(parallel.out_dir, "c999-nope")


def test_resume_skips_published_cases(parallel, tmp_path, cluster):
    out = tmp_path / "resume"
    shutil.copytree(parallel.out_dir, out)
    again = run_campaign(OMEGA, out, scheduler=cluster.scheduler_address, extra_overrides=SHORT)
    # Nothing ran: counted, not timed (tests never assert wall-clock time).
    assert again.n_run == 0 and again.n_resumed == 4 and again.ok
    assert all(r["resumed"] for r in again.records)
    # One case removed: exactly that one runs again, to the same hashes.
    before = _hashes(out)
    shutil.rmtree(out / "cases" / RIPPLE_CASE)
    third = run_campaign(OMEGA, out, scheduler=cluster, extra_overrides=SHORT)   # a cluster object
    assert third.n_run == 1 and third.n_resumed == 3 and not third.record(RIPPLE_CASE)["resumed"]
    assert _hashes(out) == before
    # Another campaign (different overrides) into the same folder is refused, nothing is run.
    with pytest.raises(CampaignError, match="different campaign"):
        run_campaign(OMEGA, out, scheduler="synchronous", extra_overrides=[*SHORT[:2], "metrics.window_start=5"])


def test_resume_reruns_a_published_case_whose_segment_is_corrupt(parallel, tmp_path, capsys):
    """One finished case's segment truncated by a byte: resume checks every published case's
    segments against its manifest, moves that case aside, runs it again to the same hashes and
    says so; replay then works on it."""
    out = tmp_path / "corrupt"
    shutil.copytree(parallel.out_dir, out)
    before = _hashes(out)
    seg = sorted((out / "cases" / RIPPLE_CASE / "segments").glob("*.parquet"))[-1]
    seg.write_bytes(seg.read_bytes()[:-1])
    code = campaign_command(str(OMEGA), str(out), scheduler="synchronous", overrides=SHORT, show_progress=False,
                            report=False)
    printed = capsys.readouterr().out
    assert code == 0 and "4/4 complete, 1 run (1 of them corrupt, run again), 3 resumed" in printed
    aside = [p for p in (out / "cases").iterdir() if p.name.startswith(f".{RIPPLE_CASE}.corrupt-")]
    assert len(aside) == 1 and (aside[0] / "segments" / seg.name).stat().st_size == seg.stat().st_size - 1
    assert (f"note: {RIPPLE_CASE}: {seg.name} corrupt (sha256 mismatch, steps " in printed
            and f"run again, the corrupt copy moved aside to {aside[0]} (delete it when done)" in printed)
    assert _hashes(out) == before   # the rerun is bit-identical to the original, intact, case
    results = pq.read_table(out / "results.parquet").to_pylist()
    assert {r["case_id"]: r["resumed"] for r in results}[RIPPLE_CASE] is False
    assert replay_command(str(out), RIPPLE_CASE, str(tmp_path / "replay")) == 0
    again = run_campaign(OMEGA, out, scheduler="synchronous", extra_overrides=SHORT)   # now all intact
    assert again.n_run == 0 and again.n_resumed == 4 and again.reruns == []


def test_worker_killed_mid_case_is_retried_to_the_same_hashes(parallel, cluster, tmp_path):
    """R12 of docs/reliability.md: SIGKILL the worker running a dt 0.01 case (about 2 s of wall time
    each) 0.4 s into it."""
    from distributed import Client

    out = tmp_path / "killed"
    box: dict = {}

    def drive():
        try:
            box["result"] = run_campaign(OMEGA, out, scheduler=cluster.scheduler_address, extra_overrides=SHORT)
        except BaseException as exc:   # noqa: BLE001 - re-raised in the test thread
            box["error"] = exc

    with Client(cluster.scheduler_address, set_as_default=False) as client:
        worker_pids = set(client.run(os.getpid).values())
        driver = threading.Thread(target=drive, daemon=True)
        driver.start()
        victim = None
        deadline = time.monotonic() + 60
        while victim is None and time.monotonic() < deadline and driver.is_alive():
            for p in (out / "cases").glob(".c00[23]-*.attempt-*") if (out / "cases").is_dir() else []:
                time.sleep(0.4)
                pid = int(p.name.rsplit("-", 2)[-2])
                if p.exists() and pid in worker_pids:   # still running: not yet published
                    os.kill(pid, signal.SIGKILL)
                    victim = (p.name.split(".attempt-")[0][1:], pid)
                break
            time.sleep(0.02)
        # While the retry runs, every visible case folder is a finished run: never a partial one.
        seen = set()
        deadline = time.monotonic() + 120
        while driver.is_alive() and time.monotonic() < deadline:
            for p in (out / "cases").iterdir():
                if not p.name.startswith(".") and p.name not in seen:
                    assert open_run(p).status == "complete", p
                    seen.add(p.name)
            time.sleep(0.05)
        driver.join(timeout=5)
        assert not driver.is_alive(), "the campaign did not finish within 120 s after the kill"
        assert victim is not None, "no dt 0.01 case was seen running"
        client.wait_for_workers(2, timeout=60)   # the nanny restarted the killed worker
    if "error" in box:
        raise box["error"]
    result = box["result"]
    case_id, pid = victim
    assert result.ok and all(r["status"] == "complete" for r in result.records), result.records
    assert result.record(case_id)["attempts"] == 2, (victim, result.records)
    assert str(pid) not in result.record(case_id)["worker"]
    assert _hashes(out) == _hashes(parallel.out_dir)
    assert _hidden(out) == [], "the dead attempt's folder must be gone"
    assert json.loads((out / "failures.json").read_text()) == []


def test_deterministic_failures_are_recorded_once_on_an_embedded_cluster(tmp_path):
    """No scheduler given: the embedded LocalCluster. A spec error (gains.D = -1), a model error
    (missing URDF, raised on the worker) and a divergence (huge explicit damping, no wheel limit)
    are each recorded once with attempts == 1; the valid case completes."""
    spec = {
        "name": "failing", "base": str(ROOT / "specs" / "inspection_ideal.yaml"),
        "overrides": ["simulation.duration=20", "simulation.termination=duration", "logging.segment_steps=50",
                      "controller.gains=spec"],
        "zip": {"controller.base.gains.D": [2, -1, 2, 2],
                "robot.model": ["ur3_box", "ur3_box", str(tmp_path / "missing.urdf"), "ur3_box"],
                "controller.damping": ["implicit", "implicit", "implicit", "explicit"],
                "controller.ee.gains.D_rot": [0.2, 0.2, 0.2, 5.0],
                "controller.base.torque_limit": [0.05, 0.05, 0.05, None]},
    }
    result = run_campaign(spec, tmp_path / "out", workers=2)
    status = [r["status"] for r in result.records]
    assert status == ["complete", "failed", "failed", "diverged"], result.records
    assert [r["attempts"] for r in result.records] == [1, 1, 1, 1]
    failures = json.loads((tmp_path / "out" / "failures.json").read_text())
    assert [(f["case_id"][:4], f["kind"], f["attempts"], f["retried"]) for f in failures] == [
        ("c001", "SpecError", 1, False), ("c002", "ModelError", 1, False), ("c003", "diverged", 1, False)]
    assert "controller.base.gains.D" in failures[0]["message"] and "missing.urdf" in failures[1]["message"]
    published = sorted(p.name[:4] for p in (tmp_path / "out" / "cases").iterdir())
    assert published == ["c000", "c003"], "a failed case leaves no published folder; a diverged one does"
    assert open_run(tmp_path / "out" / "cases" / result.records[3]["case_id"]).status == "diverged"


def test_campaign_joins_an_external_scheduler(tmp_path, monkeypatch):
    """``dask scheduler`` and ``dask worker`` on loopback as subprocesses, joined through
    DASK_SCHEDULER_ADDRESS; both are killed (their process groups) whatever happens."""
    from distributed import Client

    dask_cli = str(Path(sys.executable).with_name("dask"))
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "2"}
    procs = []
    try:
        procs.append(subprocess.Popen([dask_cli, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                       "--scheduler-file", str(sched_file)], env=env, start_new_session=True,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        # The scheduler creates its file and then writes it: poll until it parses (reading it
        # the moment it exists once found it empty: JSONDecodeError at char 0).
        deadline, address = time.monotonic() + 60, None
        while address is None and time.monotonic() < deadline:
            try:
                address = json.loads(sched_file.read_text())["address"]
            except (FileNotFoundError, json.JSONDecodeError, KeyError):
                time.sleep(0.1)
        assert address is not None, f"the dask scheduler wrote no address to {sched_file} within 60 s"
        procs.append(subprocess.Popen([dask_cli, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                       "--no-dashboard", "--host", "127.0.0.1"], env=env, start_new_session=True,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address, set_as_default=False, timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
        monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", address)
        spec = {"name": "external", "base": str(ROOT / "specs" / "inspection_ideal.yaml"),
                "overrides": ["simulation.duration=10", "simulation.termination=duration"],
                "grid": {"controller.dt": [0.03, 0.02]}}
        result = run_campaign(spec, tmp_path / "out")
        assert result.ok and result.n_run == 2
        session = json.loads((tmp_path / "out" / "campaign.json").read_text())["sessions"][-1]
        assert session["scheduler"] == f"scheduler {address}"
    finally:
        for proc in reversed(procs):
            for sig in (signal.SIGTERM, signal.SIGKILL):
                if proc.poll() is not None:
                    break
                try:
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    continue


def test_report_and_commands(parallel, tmp_path, capsys):
    out = tmp_path / "report"
    shutil.copytree(parallel.out_dir, out)
    paths = campaign_report(out)
    names = [p.name for p in paths]
    assert names == ["ripple_vs_dt.png", "metrics_vs_controller.dt.png", "metrics_vs_controller.damping.png", "report.md"]
    assert all(p.stat().st_size > 10_000 for p in paths[:-1])
    report = (out / "report.md").read_text()
    assert "figures/ripple_vs_dt.png" in report and RIPPLE_CASE in report and "period-2" in report
    # The command functions: a resumed campaign (no work) exits 0 and prints the table.
    capsys.readouterr()
    assert campaign_command(str(OMEGA), str(out), scheduler="synchronous", overrides=SHORT, show_progress=False) == 0
    text = capsys.readouterr().out
    assert "omega_ripple: 4/4 complete, 0 run, 4 resumed" in text and "period-2" in text
    assert campaign_command(str(OMEGA), str(out), scheduler="synchronous", overrides=SHORT, as_json=True,
                            report=False) == 0
    assert json.loads(capsys.readouterr().out)["n_resumed"] == 4
    assert replay_command(str(out), RIPPLE_CASE, str(tmp_path / "replay")) == 0
    assert "arrays identical to the original" in capsys.readouterr().out


# --------------------------------------------------------------------------------------------
# Rough edges: the printed table and progress bar, the lock, replay prefixes, a mission spec
# --------------------------------------------------------------------------------------------


def _significant(token: str) -> int | None:
    """Significant digits of a printed decimal number (None if ``token`` is not one)."""
    try:
        float(token)
    except ValueError:
        return None
    if "." not in token or "e" in token.lower():
        return None
    return len(token.lstrip("+-").replace(".", "").lstrip("0")) or 1


def test_printed_table_and_progress_fit_a_terminal(parallel, tmp_path, capsys):
    """The summary is about 110 columns for 12 scorecard rows at 120 (it was 236, with ids
    wrapped over three lines): whole ids, no axis columns, 3 significant digits, scorecard
    columns that do not fit named in the caption; the progress bar fits 80 columns."""
    import io

    from rich.console import Console

    from breve.campaign.commands import campaign_progress

    csv_columns = (parallel.out_dir / "results.csv").read_text().splitlines()[0].replace('"', "").split(",")
    assert {"controller.dt", "controller.damping", "dt_mu_max_peak_gate", "spec_sha256"} <= set(csv_columns)
    for width in (120, 80):
        text = parallel.render(width=width)
        lines = text.splitlines()
        assert max(len(line) for line in lines) <= width, text
        assert "…" not in text and "controller.dt" not in text and "damping " not in text, text
        for case in parallel.cases:   # one line per case, its id whole
            assert sum(line.startswith(case.case_id + " ") for line in lines) == 1, text
        ripple = next(line for line in lines if line.startswith(RIPPLE_CASE))
        assert f"{parallel.record(RIPPLE_CASE)['ripple']['lag1']:+.2f}" in ripple.split() and "period-2" in ripple
        digits = [_significant(tok) for line in lines if line.startswith("c00") for tok in line.split()[2:]]
        assert max(d for d in digits if d is not None) <= 3, text
        if "not shown" in text:   # the columns left out are in the full table
            named = " ".join(text.split("not shown (see results.csv):")[1].split())
            assert all(name in csv_columns for name in named.split(", ")), named
    assert "not shown" in parallel.render(width=80)
    # The command: piped output is sized to 120 columns, with the progress bar on stderr.
    out = tmp_path / "resumed"
    shutil.copytree(parallel.out_dir, out)
    capsys.readouterr()
    assert campaign_command(str(OMEGA), str(out), scheduler="synchronous", overrides=SHORT, report=False) == 0
    printed = capsys.readouterr()
    assert max(len(line) for line in printed.out.splitlines()) <= 120, printed.out
    assert f"full table: {out / 'results.csv'}" in printed.out and "* resumed" in printed.out
    assert "4/4" in printed.err
    # The progress bar at 80 columns with a 96-character id and failures: nothing cut.
    bar, progress = campaign_progress(Console(file=io.StringIO(), width=80))
    progress(0, 9999, None)
    for status in ("failed", "diverged"):
        progress(9998, 9999, {"case_id": "c9997-" + "x" * 90, "status": status})
    console = Console(file=io.StringIO(), width=80, record=True, color_system=None)
    console.print(bar.make_tasks_table(bar.tasks))
    line = console.export_text().rstrip("\n")
    assert "\n" not in line and len(line) <= 80 and "…" not in line, line
    assert line.startswith("cases ") and "9998/9999" in line and line.endswith("c9997 diverged, 2 not ok"), line


def test_the_lock_is_held_while_the_driver_runs_and_removed_after(parallel, tmp_path, monkeypatch):
    from breve.campaign._files import DirLock

    assert not (parallel.out_dir / ".campaign.lock").exists()
    out = tmp_path / "locked"
    shutil.copytree(parallel.out_dir, out)
    lock = out / ".campaign.lock"
    lock.write_text("4194304\n")   # left by a driver that was killed: no flock on it
    seen = []

    def progress(done, total, rec):   # runs inside the driver: a second driver is refused
        seen.append(lock.read_text() == f"{os.getpid()}\n")
        with pytest.raises(CampaignError, match="another campaign driver"):
            run_campaign(OMEGA, out, scheduler="synchronous", extra_overrides=SHORT)

    result = run_campaign(OMEGA, out, scheduler="synchronous", extra_overrides=SHORT, progress=progress)
    assert result.ok and result.n_resumed == 4 and seen == [True]
    assert not lock.exists(), "the lock stays after a successful campaign"
    with pytest.raises(CampaignError, match="different campaign"):
        run_campaign(OMEGA, out, scheduler="synchronous", extra_overrides=[*SHORT[:2], "metrics.window_start=5"])
    assert not lock.exists(), "the lock stays after a failed campaign"
    # A driver that opened the file just before its holder removed it locks a removed file: it
    # must open the path again rather than run beside the next driver.
    real_open, calls = os.open, []

    def open_then_holder_leaves(path, *args):
        fd = real_open(path, *args)
        if Path(path) == lock and not calls:
            os.unlink(path)
        calls.append(path)
        return fd

    monkeypatch.setattr(os, "open", open_then_holder_leaves)
    with DirLock(out) as held:
        monkeypatch.setattr(os, "open", real_open)
        assert len(calls) == 2 and os.stat(lock).st_ino == os.fstat(held._fd).st_ino
        with pytest.raises(CampaignError, match="another campaign driver"):
            DirLock(out).__enter__()
    assert not lock.exists()


def test_replay_takes_a_unique_prefix_of_a_case_id(parallel, tmp_path, capsys):
    from breve.campaign import resolve_case_id
    from breve.cli import main

    out = parallel.out_dir
    assert resolve_case_id(out, "c000") == RIPPLE_CASE == resolve_case_id(out, RIPPLE_CASE)
    assert resolve_case_id(out, "c002-dt=0.01-d") == "c002-dt=0.01-damping=explicit"
    capsys.readouterr()
    assert main(["replay", str(out), "c00"]) == 2
    err = capsys.readouterr().err
    assert "'c00' is ambiguous, 4 case ids begin with it" in err
    assert all(f"\n  {c.case_id}" in err for c in parallel.cases), err
    assert main(["replay", str(out), "c9"]) == 2 and "no case 'c9'" in capsys.readouterr().err
    assert not (out / "replays").exists()
    assert main(["replay", str(out), "c000", "--out", str(tmp_path / "replay")]) == 0
    assert f"replayed {RIPPLE_CASE} into" in capsys.readouterr().out
    assert open_run(tmp_path / "replay").array_hashes() == open_run(parallel.run_dir(RIPPLE_CASE)).array_hashes()


def test_a_mission_spec_given_as_a_campaign_is_one_clear_error(tmp_path, capsys, monkeypatch):
    from breve.cli import main

    monkeypatch.chdir(ROOT)

    for name in ("inspection_ideal.yaml", "legacy_explicit.yaml"):   # sections; extends + sections
        path = ROOT / "specs" / name
        with pytest.raises(SpecError) as info:
            load_campaign(path)
        text = str(info.value)
        assert "\n" not in text and "unknown key" not in text, text
        assert f"this is a mission spec, not a campaign; run it with `breve run {path}`" in text
        assert f"write a campaign with `base: {path}`" in text
    with pytest.raises(SpecError, match="mission spec"):
        load_campaign({"name": "only a name"})
    capsys.readouterr()
    assert main(["campaign", "specs/inspection_ideal.yaml", "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "breve run specs/inspection_ideal.yaml" in err, err
    assert not (tmp_path / "out").exists()
    # A campaign keeps its own errors, with a hint for a mission section written into it.
    base = str(ROOT / "specs" / "inspection_ideal.yaml")
    with pytest.raises(SpecError, match=r"'controller' is a mission section: put it in the base file"):
        load_campaign({"name": "x", "base": base, "controller": {"dt": 0.01}})
    with pytest.raises(SpecError, match="required key 'base' is missing"):
        load_campaign({"name": "x", "grid": {"controller.dt": [0.01]}})


# --------------------------------------------------------------------------------------------
# Campaign figures (issue 14), read through their matplotlib objects
# --------------------------------------------------------------------------------------------


def test_metric_panels_one_per_metric_with_units_and_points_on_a_categorical_axis(parallel):
    from breve.campaign.report import _metric_plot, metric_columns, metric_infos
    from breve.campaign.results import read_results

    out = parallel.out_dir
    rows, keys = read_results(out), ["controller.dt", "controller.damping"]
    infos = metric_infos(out, rows)
    metrics = metric_columns(rows, keys)
    assert "dt_mu_max_peak_gate" in metrics and "dt_mu_max_peak" in metrics   # the same metric, twice
    for key in keys:
        fig = _metric_plot(rows, keys, key, metrics, infos)
        axes = [a for a in fig.axes if a.get_title()]
        titles = [a.get_title() for a in axes]
        assert len(titles) == len(set(titles))
        idents = [infos[m].identity for m in metrics if any(t.split(" (")[0] == m.replace("_", " ") for t in titles)]
        assert len(idents) == len(set(idents)) == len(axes)   # no two panels share a metric
        assert not any(t.startswith("dt mu max peak gate") for t in titles)
        for ax in axes:
            assert re.search(r"\[[^\]]+\]$", ax.get_ylabel()), ax.get_title()
        ylabel = {a.get_title().split(" (")[0]: a.get_ylabel() for a in axes}
        assert ylabel["camera position error p99"] == "pe_err p99 [m]"
        assert ylabel["bus pointing error p99"] == "z_b_err_deg p99 [deg]"
        assert ylabel["dt mu max peak"] == "dt_mu_max max [-]"
        if key == "controller.damping":   # categorical: each value a tick, points only
            for ax in axes:
                assert ax.get_lines() == [], ax.get_title()
                assert [t.get_text() for t in ax.get_xticklabels()] == ["explicit", "implicit"]
            assert axes[0].get_xlabel() == "controller.damping"
        else:   # numeric: a line per damping law through its 2 dt values
            lines = axes[0].get_lines()
            assert len(lines) == 2 and all(len(ln.get_xdata()) == 2 for ln in lines)
            assert axes[0].get_xlabel() == "controller.dt [s]"


def _lag_panel(fig):
    return next(a for a in fig.axes if a.get_ylabel().startswith("lag-1"))


def _points_by_verdict(ax) -> dict[str, np.ndarray]:
    return {c.get_label().split(" (")[0]: np.asarray(c.get_offsets()) for c in ax.collections
            if "verdict" in c.get_label()}


def _ripple_span(ax) -> tuple[float, float]:
    """The y extent [-] of the shaded ripple side (an axhspan: x in axes, y in data coordinates)."""
    patch = next(p for p in ax.patches if p.get_label().startswith("ripple side"))
    ys = [patch.get_y(), patch.get_y() + patch.get_height()]
    return float(min(ys)), float(max(ys))


def test_ripple_figure_period2_cases_on_the_side_labelled_ripple(parallel):
    from breve.campaign.report import _ripple_plot, ripple_evidence
    from breve.campaign.results import read_results
    from breve.diagnostics.signals import RIPPLE_LAG1

    rows = read_results(parallel.out_dir)
    evidence = ripple_evidence(parallel.out_dir, rows)
    assert set(evidence) == {r["case_id"] for r in rows}
    ax = _lag_panel(_ripple_plot(rows, ["controller.dt", "controller.damping"], evidence))
    lo, hi = _ripple_span(ax)
    assert hi == pytest.approx(RIPPLE_LAG1) and lo < -1.0
    side = {t.get_text(): t.get_position()[1] for t in ax.texts if t.get_text() in ("ripple", "no ripple")}
    assert side["ripple"] < RIPPLE_LAG1 < side["no ripple"]
    pts = _points_by_verdict(ax)
    assert len(pts["period-2"]) == 1 and pts["period-2"][0, 0] == 0.03
    # Measured on these 30 s cases: the rippling jump direction -0.991; the other three -0.30 .. +0.97.
    assert np.all(pts["period-2"][:, 1] < RIPPLE_LAG1) and np.all(pts["smooth"][:, 1] > RIPPLE_LAG1)


def test_ripple_figure_reads_the_jumps_when_the_signal_lag1_looks_smooth(tmp_path):
    """The gain_dt_sweep case D 4, dt 0.01 (a period-2 read +0.48 on v_breve's own dominant
    direction, above any lag-1 threshold) in miniature: a slow sine of amplitude 1 carries the
    signal, a 0.3 period-2 rides on another axis; its jumps alternate."""
    from breve.campaign.report import _ripple_plot, campaign_report, ripple_evidence
    from breve.campaign.results import case_metrics, read_results, results_table, write_results
    from breve.diagnostics.signals import RIPPLE_LAG1

    k = np.arange(1000)
    cases = {"c000-dt=0.01": (0.01, 0.3), "c001-dt=0.02": (0.02, 0.0)}
    records = []
    for cid, (dt, ripple) in cases.items():
        with RunWriter(tmp_path / "cases" / cid, {"name": cid}, {"name": cid, "dt": dt}) as w:
            for i in k:
                v = np.array([np.sin(0.004 * i), ripple * (-1.0) ** i, 0.0, 0.0])
                w.append({"t": dt * i, "v_breve": v, "dt_mu_max": 1.0 + ripple * 10})
        records.append({**case_metrics(tmp_path / "cases" / cid), "case_id": cid, "values": {"controller.dt": dt},
                        "seed": 1, "attempts": 1, "resumed": False})
    write_results(results_table(records, ["controller.dt"]), tmp_path)
    (tmp_path / "campaign.json").write_text(json.dumps({"name": "mini", "axis_keys": ["controller.dt"]}))
    rows = read_results(tmp_path)
    assert [r["ripple_verdict"] for r in rows] == ["period-2", "smooth"]
    assert rows[0]["ripple_lag1"] > 0.9   # the table's dominant-direction lag-1: on the smooth side
    evidence = ripple_evidence(tmp_path, rows)
    assert evidence["c000-dt=0.01"]["ripples"] and evidence["c000-dt=0.01"]["lag1"] < -0.99
    ax = _lag_panel(_ripple_plot(rows, ["controller.dt"], evidence))
    pts = _points_by_verdict(ax)
    assert pts["period-2"].tolist() == [[0.01, pytest.approx(evidence["c000-dt=0.01"]["lag1"])]]
    assert pts["period-2"][0, 1] < RIPPLE_LAG1 and _ripple_span(ax)[1] == pytest.approx(RIPPLE_LAG1)
    assert pts["smooth"][0, 1] > RIPPLE_LAG1
    assert [p.name for p in campaign_report(tmp_path)] == ["ripple_vs_dt.png", "metrics_vs_controller.dt.png",
                                                          "report.md"]


def test_a_killed_campaign_continues_its_cases_from_their_checkpoints(parallel, cluster, tmp_path):
    """The driver and its workers SIGKILLed (the whole process group) once a dt 0.01 case's attempt
    lists 1000 of its 3000 steps: run again, that case continues from its attempt's last checkpoint
    (``continued_from_step`` >= 1000 in its record; measured 1000, and 500 for the other dt 0.01
    case) instead of from the start, and every case ends
    bit-identical to the uninterrupted campaign's."""
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "breve.cli", "campaign", str(OMEGA), "--out", str(out), "--workers", "2",
            "--no-progress", *[a for o in SHORT for a in ("--set", o)]]
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)

    def furthest() -> int:
        best = 0
        for p in (out / "cases").glob(".c00[23]-*.attempt-*") if (out / "cases").is_dir() else []:
            try:
                best = max(best, json.loads((p / "manifest.json").read_text())["n_steps"])
            except (OSError, ValueError, KeyError):
                pass
        return best

    deadline = time.monotonic() + 180
    while furthest() < 1000:
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        assert time.monotonic() < deadline, "no dt 0.01 case reached 1000 steps"
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    result = run_campaign(OMEGA, out, scheduler=cluster.scheduler_address, extra_overrides=SHORT)
    assert result.ok and all(r["status"] == "complete" for r in result.records), result.records
    continued = {r["case_id"]: r.get("continued_from_step") for r in result.records if r.get("continued_from_step")}
    # the furthest at 1000 or more; the other dt 0.01 case, killed too, from its own last checkpoint
    assert max(continued.values(), default=0) >= 1000, result.records
    assert all(step >= 500 and step % 500 == 0 for step in continued.values()), continued
    assert _hashes(out) == _hashes(parallel.out_dir)
    assert _hidden(out) == [], "no attempt folder is left behind"
