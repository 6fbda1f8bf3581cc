"""The mission loop end to end: shipped specs, the period-2 signature, determinism, guards.

Missions are shortened (``simulation.termination=duration``) so the file runs in well under a
minute on two cores; each test says what it measured when its bound was set.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SPECS, diverging_run, short
from tolerance import SCALE, within

import breve
from breve.cli import main
from breve.runlog import open_run


def dominant_lag1(signal: np.ndarray) -> float:
    """Lag-1 correlation of the signal's dominant SVD direction (the diagnostics' definition)."""
    from breve.diagnostics import direction_evidence

    return direction_evidence(signal).dominant_lag1


def test_shipped_specs_complete_and_log_every_step(runs):
    for name, res in runs.items():
        reader = open_run(res.run_dir)
        assert res.status == "complete" and reader.status == "complete", name
        t = reader.signal("t")
        assert len(t) == res.outcome.n_steps
        np.testing.assert_allclose(np.diff(t), reader.spec["controller"]["dt"], rtol=1e-9)
        for sig in ("q", "v", "v_breve", "tau_held", "F_applied", "dt_mu_max", "pe_err"):
            assert np.isfinite(reader.signal(sig)).all(), (name, sig)


def test_quaternion_stays_unit(runs):
    q = open_run(runs["imex"].run_dir).signal("q")
    within("| |quat| - 1 | over every step", np.abs(np.linalg.norm(q[:, 3:7], axis=1) - 1).max(), 1e-13, measured=2.2e-16)


def test_period2_signature_in_the_legacy_run_only(runs):
    """The seed's evidence on our robot: lag-1 of the dominant direction of v_breve."""
    values = {}
    for name, window in (("legacy", (100, 150)), ("dt010", (50, 100)), ("imex", (100, 150))):
        reader = open_run(runs[name].run_dir)
        t = reader.signal("t")
        m = (t >= window[0]) & (t < window[1])
        values[name] = dominant_lag1(reader.signal("v_breve")[m])
    assert values["legacy"] < -0.5, f"legacy explicit must ripple, lag-1 {values['legacy']:.3f} (measured -0.815 on the satellite)"
    assert values["dt010"] > 0.9, f"dt 0.01 must be smooth, lag-1 {values['dt010']:.3f} (measured +1.00)"
    assert values["imex"] > 0.9, f"imex must be smooth, lag-1 {values['imex']:.3f} (measured +1.00)"


def test_stability_number_matches_the_seed_table(runs):
    """Bus damping mode mu = D_b / I_bus = 128.7 1/s: dt mu_max 3.86 at 0.03 s, 1.29 at 0.01 s."""
    peak = {k: float(open_run(r.run_dir).signal("dt_mu_max").max()) for k, r in runs.items() if k != "imex"}
    within("dt mu_max at dt 0.03 vs 3.86", abs(peak["legacy"] - 3.86), 0.02, measured=1.2e-3)
    within("dt mu_max at dt 0.01 vs 1.287", abs(peak["dt010"] - 1.287), 0.01, measured=5.3e-5)


def test_ripple_is_bounded_by_the_wheel_limit_not_divergent(runs):
    reader = open_run(runs["legacy"].run_dir)
    t = reader.signal("t")
    m = t >= 100
    jump = np.linalg.norm(np.diff(reader.signal("v_breve")[m], axis=0), axis=1)
    smooth = open_run(runs["dt010"].run_dir)
    jump_smooth = np.linalg.norm(np.diff(smooth.signal("v_breve")[smooth.signal("t") >= 50], axis=0), axis=1)
    # Per-step velocity jump: measured 0.094 (ripple) vs 4e-5 (smooth); the seed: 0.409 vs 0.0009.
    assert jump.mean() > 100 * jump_smooth.mean()
    assert reader.signal("bus_torque_saturated")[m].any(axis=1).mean() > 0.3
    assert np.abs(reader.signal("omega_b")).max() < 1.0  # bounded limit cycle [rad/s]


def test_reference_mission_scores(runs):
    card = runs["imex"].scorecard
    row = card.row("camera_position_error_p99")
    assert row.passed, row
    within("camera position error p99 [m]", row.value, 0.02, measured=2.5e-4)
    within("bus pointing error p99 [deg]", card.row("bus_pointing_error_p99").value, 0.1, measured=1.1e-2)


def _hashes(run_dir: Path) -> dict:
    return open_run(run_dir).array_hashes()


def test_same_spec_and_seed_give_identical_logs_in_two_processes(tmp_path):
    cmd = [sys.executable, "-m", "breve.cli", "run", str(SPECS / "inspection_ideal.yaml"), "--no-progress", "--json",
           "--set", "simulation.duration=15", "--set", "simulation.termination=duration"]
    for name in ("a", "b"):
        subprocess.run([*cmd, "--out", str(tmp_path / name)], check=True, capture_output=True)
    ha, hb = _hashes(tmp_path / "a"), _hashes(tmp_path / "b")
    assert ha == hb and len(ha) > 20


def test_forced_explicit_blow_up_is_recorded_as_diverged(tmp_path):
    """R8 of docs/reliability.md: huge explicit damping with no wheel limit diverges; nothing
    non-finite is published."""
    res = diverging_run(tmp_path / "boom")
    reader = open_run(tmp_path / "boom")
    assert reader.status == "diverged"
    err = reader.manifest["error"]
    # The blow-up meets an absurd value or, first, a model whose M_breve is no longer SPD ("model",
    # the loop's record of a linear-algebra failure); which comes first is round-off in a state
    # growing 100x per step (v at step 7 on Pinocchio's ABA, model at step 8 on the compiled one).
    assert err["field"] in ("q", "v", "F_breve", "F_applied", "tau_held", "f_c", "model")
    assert err["step"] == res.outcome.n_steps
    for name in reader.signals():
        assert np.isfinite(reader.signal(name).astype(float)).all(), name


def test_nan_injected_mid_run_stops_the_run(tmp_path, monkeypatch):
    """A NaN in the navigation input at step 119 (the CoM position the controller sees): the
    controller's compiled period finds its outputs unsound, the guard names the first bad field
    in its order (q: the plant moved under the NaN command) and nothing non-finite is logged."""
    from breve.control.digital import DigitalController

    decide = DigitalController.decide
    calls = {"n": 0}

    def poisoned(self, dyn, ref, p_c, v_c, *args):
        calls["n"] += 1
        if calls["n"] == 120:
            p_c = p_c.copy()
            p_c[1] = np.nan
        return decide(self, dyn, ref, p_c, v_c, *args)

    monkeypatch.setattr(DigitalController, "decide", poisoned)
    res = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "nan", overrides=short(10) + ["logging.segment_steps=50"])
    reader = open_run(tmp_path / "nan")
    assert res.status == reader.status == "diverged"
    assert reader.manifest["error"]["field"] == "q" and reader.manifest["error"]["index"] == 0
    assert reader.manifest["error"]["step"] == 119 and reader.n_steps == 119
    assert all(np.isfinite(reader.signal(n).astype(float)).all() for n in reader.signals())


def test_an_unsound_command_under_a_delay_ends_the_run_before_it_is_held(tmp_path, monkeypatch):
    """``controller.delay: 1``: a command whose wrench passes the 1e10 bound (its torques still
    clipped by the actuator limits) ends the run in the period that computed it, named
    ``F_command``, instead of being held, unchecked, over the next period (the guard's common
    path trusts the period's own check, ``Decision.sound``)."""
    from breve.control.digital import DigitalController
    from breve._guard import ABSURD, within

    decide = DigitalController.decide
    calls = {"n": 0}

    def inflated(self, *args, **kw):
        d = decide(self, *args, **kw)
        calls["n"] += 1
        if calls["n"] == 4:
            d.command.F_breve[0] = 1e11
            d.sound = d.sound and within(d.command.F_breve, ABSURD)  # what the period's check says of it
        return d

    monkeypatch.setattr(DigitalController, "decide", inflated)
    res = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "run", overrides=short(1) + ["controller.delay=1"])
    reader = open_run(tmp_path / "run")
    assert res.status == reader.status == "diverged"
    assert reader.manifest["error"]["field"] == "F_command" and reader.manifest["error"]["step"] == 3
    assert all(np.isfinite(reader.signal(n).astype(float)).all() for n in reader.signals())
    assert np.abs(reader.signal("F_applied")).max() < 1e10


def test_cli_exit_codes(tmp_path, capsys):
    spec = SPECS / "inspection_ideal.yaml"
    # Bad input: exit 2, message names the key, no run directory left behind.
    assert main(["run", str(spec), "--out", str(tmp_path / "bad"), "--set", "controller.dt=-1"]) == 2
    assert "controller.dt" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
    # Completed run: exit 0 and JSON on stdout.
    assert main(["run", str(spec), "--out", str(tmp_path / "ok"), "--json", "--no-progress", *sum((["--set", s] for s in short(3)), [])]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "complete" and "rows" in out["scorecard"]
    # --strict turns a failed gate into exit 1: no step is scored in a 3 s run (window starts at 60 s).
    assert main(["run", str(spec), "--out", str(tmp_path / "strict"), "--strict", "--no-progress", *sum((["--set", s] for s in short(3)), [])]) == 1


def test_sigkilled_mission_reads_back_incomplete_never_corrupt(tmp_path):
    """R10 of docs/reliability.md on a real mission: SIGKILL `breve run` at random moments, read
    every segment back."""
    import signal
    import time

    rng = np.random.default_rng(7)
    # 900 s of mission is ~12 s of wall time here: every kill lands mid-run. The run directory
    # opens 2.0-3.8 s after the start on a quiet machine (Python, Numba and the kernel cache load,
    # the robot, the target) and later on a busy one, so each kill waits for the directory to
    # appear (its manifest is published atomically with it) and lands 0.2-4 s after that.
    cmd = [sys.executable, "-m", "breve.cli", "run", str(SPECS / "inspection_ideal.yaml"), "--no-progress",
           "--set", "simulation.duration=900", "--set", "simulation.termination=duration",
           "--set", "logging.segment_steps=100"]
    for i, delay in enumerate(rng.uniform(0.2, 4.0, size=4)):
        out = tmp_path / f"kill{i}"
        proc = subprocess.Popen([*cmd, "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while not (out / "manifest.json").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert (out / "manifest.json").exists(), f"the run directory did not open (exit code {proc.poll()})"
        time.sleep(delay)
        assert proc.poll() is None, "the 900 s mission ended before the kill"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        reader = open_run(out)
        assert reader.status == "incomplete"
        steps = reader.steps()
        np.testing.assert_array_equal(steps, np.arange(len(steps)))
        assert reader.n_steps % 100 == 0  # only whole published segments
        for name in ("q", "v", "tau_held", "pe_err"):
            assert np.isfinite(reader.signal(name)).all()


def test_uncertainty_off_draws_nothing_and_camera_noise_touches_only_coverage(tmp_path):
    """Channels enabled with zero std are bit-identical to the default; camera noise changes
    only what the camera sees; state noise changes the motion."""
    base = short(12)
    runs_ = {
        "default": [],
        "zero": ["uncertainty.enabled=true"],
        "camera": ["uncertainty.enabled=true", "uncertainty.camera_angle_std=0.05",
                   "uncertainty.camera_position_std=0.05"],
        "state": ["uncertainty.enabled=true", "uncertainty.state_position_std=0.001"],
    }
    h = {k: open_run(breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / k, overrides=base + o).run_dir).array_hashes()
         for k, o in runs_.items()}
    assert h["zero"] == h["default"]
    changed = {k for k in h["camera"] if h["camera"][k] != h["default"][k]}
    assert changed == {"coverage", "coverage_twice", "coverage_visible"}, changed
    assert h["state"]["q"] != h["default"]["q"]


def test_newton_holds_at_every_step_with_momentum_projection(tmp_path):
    """R3 of docs/reliability.md on the reduced plant: v_c(k+1) = v_c(k) + dt f_c(k) / m to
    round-off at dt 0.03, where v_c is read from Gamma(q) v at each step start; without the
    projection it drifts. (The multibody plant never projects: its momentum is measured in
    test_plant_multibody.)"""
    def residual(extra):
        res = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / str(len(extra)),
                        overrides=short(30) + ["plant.model=reduced", *extra])
        r = open_run(res.run_dir)
        v_c, f_c, dt = r.signal("v_c"), r.signal("f_c"), r.spec["controller"]["dt"]
        return np.abs(v_c[1:] - v_c[:-1] - dt * f_c[:-1] / 15.68).max() / np.abs(v_c).max()

    within("Newton's law per step, relative", residual([]), 1e-12, measured=1.6e-15)
    assert residual(["plant.momentum_projection=false"]) > 1e-8  # negative control


@pytest.mark.parametrize(
    ("override", "expect"),
    [
        ("controller.damping=rk45", r"controller\.damping.*implicit"),
        ("plant.dt=0.007", r"plant\.dt.*divide"),
        ("robot.model=no/such/robot.urdf", r"robot file not found"),
        ("target.mesh=no/such/mesh.stl", r"target\.mesh"),
        ("robot.initial_arm=[0.1,0.2]", r"robot\.initial_arm"),
        ("controller.conditioning.floor=0", r"controller\.conditioning\.floor"),
        ("guidance.camera.standoff=2.0", r"guidance\.camera\.standoff"),
    ],
)
def test_bad_input_exits_2_and_leaves_no_run_directory(tmp_path, capsys, override, expect):
    import re

    out = tmp_path / "run"
    code = main(["run", str(SPECS / "inspection_ideal.yaml"), "--out", str(out), "--no-progress", "--set", override])
    err = capsys.readouterr().err
    assert code == 2, err
    assert re.search(expect, err, re.S), err
    assert not out.exists()


def test_second_robot_flies_the_mission(tmp_path):
    """example-robot-data's UR5 on a side-mounted 20 kg bus runs the same mission spec."""
    res = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "ur5", overrides=short(90) + ["robot.model=ur5_box"])
    assert res.status == "complete"
    within("UR5 camera position error p99 [m]", res.scorecard.row("camera_position_error_p99").value, 0.02,
           measured=1.4e-3)


def _plant_row(res, window: tuple[float, float]) -> dict:
    """The README's plant-comparison row of one run: bounded, camera p99, bus pointing p99 and
    the lag-1 of the dominant direction of the bus-rate jumps, over ``window``."""
    from breve.diagnostics import direction_evidence

    reader = open_run(res.run_dir)
    t = reader.signal("t")
    m = (t >= window[0]) & (t < window[1])
    omega = reader.signal("omega_b")[m]
    jumps = np.diff(omega, axis=0)
    return {
        "bounded": bool(res.status == "complete" and np.abs(reader.signal("omega_b")).max() < 1.0),
        "pe_p99": float(np.percentile(reader.signal("pe_err")[m], 99)),
        "zb_p99": float(np.percentile(reader.signal("z_b_err_deg")[m], 99)),
        "jump_lag1": direction_evidence(jumps).dominant_lag1,
        "jump_rms": float(np.sqrt(np.mean(np.sum(jumps ** 2, axis=1)))),
    }


def test_reduced_and_multibody_plants_side_by_side(runs):
    """The README's table: each shipped law on the seed's reduced plant and on the true robot.

    The seed's ripple is a real sampled-data instability: the explicit law at 33 Hz ripples on
    the multibody plant as on the reduced one (bus-rate jump lag-1 near -1, pointing lost), and
    neither the causal test's law (dt 0.01) nor the implicit law ripples on either plant.
    """
    rows = {name: _plant_row(runs[name], (100, 150) if "dt010" not in name else (50, 100))
            for name in ("legacy", "truth", "dt010", "dt010_truth", "imex_reduced", "imex")}
    if SCALE == 0:
        for name, r in rows.items():
            print(f"[plants] {name}: " + ", ".join(f"{k} {v:.4g}" if not isinstance(v, bool) else f"{k} {v}"
                                                 for k, v in r.items()))
    assert all(r["bounded"] for r in rows.values()), rows
    for name in ("legacy", "truth"):  # the ripple, on both plants
        within(f"{name}: 1 + bus-rate jump lag-1", 1 + rows[name]["jump_lag1"], 0.05, measured=3.6e-3)
        assert rows[name]["zb_p99"] > 1.0, (name, rows[name])  # measured 4.91 (reduced) / 4.82 deg (multibody)
    for name in ("dt010", "dt010_truth", "imex_reduced", "imex"):  # smooth on both plants
        assert rows[name]["jump_rms"] < 1e-3 * rows["truth"]["jump_rms"], (name, rows[name])
        assert rows[name]["zb_p99"] < 0.1, (name, rows[name])
    within("imex on the true robot: camera position error p99 [m]", rows["imex"]["pe_p99"], 0.02, measured=1.2e-4)
    # The same law on the two plants: the bus pointing p99 agrees to a few per cent when it ripples.
    within("legacy vs truth: relative bus pointing p99 difference",
           abs(rows["truth"]["zb_p99"] / rows["legacy"]["zb_p99"] - 1), 0.1, measured=1.8e-2)


def test_full_reference_mission_flies_on_the_multibody_plant(tmp_path):
    """The reference mission on the idealised bus (`specs/inspection_ideal.yaml`, what `make demo`
    flew before the bus had hardware) end to end (655 s, 21848 periods, ~25 s here): the digital
    controller at 33 Hz on the true robot meets every gate to the last step, poles included
    (the bus tumbled in the last seconds before the speed profile: 14.8 deg), but one: its
    wheels store 6.53x their capacity, which no hardware could (tests/test_bus_hardware.py flies
    `make demo`'s hardware). The README quotes these values."""
    res = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "demo")
    reader = open_run(res.run_dir)
    assert res.status == "complete" and res.outcome.n_steps == 21848
    assert reader.manifest["plant"] == {"model": "multibody", "backend": "pinocchio", "integrator": "rk4",
                                        "dt": 0.015, "substeps": 2}
    assert [r.name for r in res.scorecard.rows if r.status == "fail"] == ["wheel_momentum_capacity"]
    card = res.scorecard
    within("camera position error p99 [m]", card.row("camera_position_error_p99").value, 0.01, measured=1.3e-4)
    within("camera position error max, whole log [m]", card.row("camera_position_error_max").value, 0.01,
           measured=3.0e-4)
    within("bus pointing error max, whole log [deg]", card.row("bus_pointing_error_max").value, 0.1,
           measured=2.6e-3)
    within("camera axis error p99 [deg] (gate 5)", card.row("camera_axis_error_p99").value, 0.1, measured=2.4e-3)
    wheel = np.abs(reader.signal("wheel_torque_B")).max()
    within("max |wheel torque| per axis / limit 0.05 N m", wheel / 0.05, 0.5, measured=0.16)
    # What the README's "Measured here" quotes of the resources (report rows; the hardware issue
    # is why the momentum is several times the capacity): 2.815 m/s, 0.384 N m s, 6.53x.
    within("delta-v - 2.815 m/s", abs(card.row("delta_v_total").value - 2.815), 5e-3, measured=8e-5)
    within("wheel momentum max - 0.384 N m s", abs(card.row("wheel_momentum_max").value - 0.384), 5e-3,
           measured=2.8e-5)
    within("wheel momentum / capacity - 6.53", abs(card.row("wheel_momentum_capacity").value - 6.53), 0.05,
           measured=4e-4)
    within("1 - final coverage of the visible area", 1 - card.row("coverage_final").value, 0.009, measured=8.3e-5)
    within("1 - final coverage of the total area", 1 - card.row("coverage_total_final").value, 0.009,
           measured=1.7e-3)
    # The dynamics-free prediction (breve check, breve target) against what flew: the camera
    # tracks its reference to 0.30 mm, so the plan's poses see what the flown ones saw (the same
    # triangles: the centroid sightings do not hang on where a ray of the grid falls).
    from breve.inspection import load_target
    from breve.inspection.predict import predict_coverage
    from breve.spec import load_spec

    spec = load_spec(SPECS / "inspection_ideal.yaml")
    pred = predict_coverage(spec, load_target(spec.target))
    t, seen = reader.signal("t"), reader.signal("coverage_visible")
    t_gate = float(t[np.argmax(seen > 0.99)])
    within("predicted - flown final coverage of the visible area", abs(pred.coverage_visible - seen[-1]), 2e-3,
           measured=0.0)
    within("predicted - flown time to the 0.99 gate [s]", abs(pred.t_gate - t_gate), 15.0, measured=0.0)
    # The keep-out the path promises before the flight (breve target, preflight) is a lower bound
    # of the flown minimum, and a close one (the camera, the farthest body, keeps its standoff).
    from breve.model import load_robot
    from breve.sim.loop import prepare
    from breve.sim.preflight import path_keep_out

    robot = load_robot(spec.robot.model)
    keep = path_keep_out(prepare(spec, robot, load_target(spec.target)), robot, load_target(spec.target))
    flown = card.row("keep_out_min").value
    assert keep.bound <= flown and keep.body == "camera"
    within("flown keep-out min - the path's bound [m]", flown - keep.bound, 0.05, measured=0.023)


@pytest.fixture(scope="module")
def legacy_20s(tmp_path_factory):
    """The legacy spec's first 20 s (666 steps), flown twice: the pinned reference's run."""
    from baselines import legacy_reference as ref

    base = tmp_path_factory.mktemp("legacy20")
    return ref.fly(base / "a"), ref.fly(base / "b")


def test_legacy_run_is_bit_identical_on_this_machine(legacy_20s):
    """Determinism (R11 of docs/reliability.md), on the machine running the test: the same spec and
    seed twice, every logged signal equal to the bit (a growing period-2 would amplify any
    nondeterminism)."""
    a, b = legacy_20s
    assert a.manifest["plant"]["model"] == "reduced" and a.n_steps == b.n_steps == 666
    assert a.array_hashes() == b.array_hashes()


def test_legacy_run_agrees_with_its_pinned_reference(legacy_20s):
    """The seed system's plant, against the reference pinned before the controller and the plant
    were split, to tolerances that hold on any x86-64 machine (see tests/baselines/
    legacy_reference.py for the measurement behind each)."""
    from baselines import legacy_reference as ref

    reader = legacy_20s[0]
    pinned = ref.load()["reference"]
    n = pinned["steps"]
    for name in ("q", "v", "omega_b"):
        within(f"{name} over the first {n} steps vs the pinned reference",
               float(np.abs(reader.signal(name)[:n] - np.array(pinned[name])).max()), ref.SMOOTH_ATOL,
               measured=5.0e-15)
    got = ref.statistics(reader)
    for key, atol in ref.STATISTIC_ATOL.items():
        assert abs(got[key] - pinned["statistics"][key]) <= atol, \
            f"{key}: {got[key]!r} here, {pinned['statistics'][key]!r} pinned (tolerance {atol})"
    assert got["omega_b_lag1_10_20s"] < -0.3  # the ripple is there (measured -0.48)


def test_legacy_run_reproduces_its_pinned_hashes_on_the_pinning_machine(legacy_20s):
    """Bit-identity with a pinned run is a promise about one machine (its CPU features, NumPy's
    SIMD targets, the BLAS kernels, Numba's target) and one set of numerical packages: checked
    there, and elsewhere skipped naming what differs."""
    from baselines import legacy_reference as ref
    from breve.runlog.provenance import fingerprint_differences

    reader = legacy_20s[0]
    got = ref.signal_hashes(reader)
    entries = ref.load()["pinned"]
    if any(e["hashes"] == got for e in entries):
        return
    here = reader.manifest["provenance"]["machine"]
    packages = {k: reader.manifest["provenance"]["packages"].get(k) for k in ref.NUMERIC_PACKAGES}
    for e in entries:
        if e["fingerprint"] == here and e["packages"] == packages:
            differ = [k for k in got if got[k] != e["hashes"][k]]
            pytest.fail(f"the legacy run's {', '.join(differ)} differ from the hashes pinned on this machine's "
                        "fingerprint and packages: the simulation's numbers changed")
    known = [e for e in entries if e["fingerprint"] is not None]
    nearest = min(known, key=lambda e: len(fingerprint_differences(e["fingerprint"], here))
                  + sum(e["packages"].get(k) != v for k, v in packages.items()))
    what = fingerprint_differences(nearest["fingerprint"], here) + [
        f"{k}: {nearest['packages'].get(k)} pinned, {v} here" for k, v in packages.items()
        if nearest["packages"].get(k) != v]
    pytest.skip("no hashes pinned for this machine; nearest pinned machine differs in "
                + "; ".join(what) + " (pin them with tests/baselines/legacy_reference.py)")


def test_every_run_records_the_resolved_versions_and_the_machine(legacy_20s):
    """The manifest names the version of every numerical package and of the lock's others that
    breve records, each equal to the installed distribution's, and the machine's fingerprint;
    under `make test` (installed from requirements/lock.txt) they are the lock's versions."""
    from importlib import metadata

    from breve.runlog.provenance import RECORDED_PACKAGES

    prov = legacy_20s[0].manifest["provenance"]
    lock = {}
    for line in (Path(__file__).resolve().parents[1] / "requirements" / "lock.txt").read_text().splitlines():
        if "==" in line and not line.startswith("#"):
            name, version = line.split("==")
            lock[name.strip().lower()] = version.split(";")[0].strip()
    assert set(prov["packages"]) == set(RECORDED_PACKAGES)
    for dist in RECORDED_PACKAGES:
        try:
            installed = metadata.version(dist)
        except metadata.PackageNotFoundError:
            installed = None
        assert prov["packages"][dist] == installed, dist
        assert dist in lock, f"{dist} is recorded but not locked in requirements/lock.txt"
    for dist in ("numpy", "scipy", "pin", "coal", "numba", "llvmlite"):
        assert prov["packages"][dist] is not None, dist
    machine = prov["machine"]
    assert machine["numpy_simd"][0] == "X86_V2" or machine["machine"] != "x86_64"
    assert machine["blas"] and all("openblas" in b or "unknown" in b or "mkl" in b for b in machine["blas"])
