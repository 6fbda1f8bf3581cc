"""The doctor on the true loop: one case per mechanism a digital controller has, each with its truth
established without the doctor (a closed form of the law, or a causal rerun read from its log).

The cases are our own (robots, gains and windows chosen here; none is the seed's or a case the
doctor issue names): a one-period computation delay on the UR10, the seed's law on the 7-joint
UR3 over a window where the wheels hold it, explicit damping just under its limit on the UR5,
the null-space posture damping of the xArm7 past its explicit limit, a lightly damped stiffness
on the UR10 well resolved at 200 Hz, and a stiff camera spring that makes the Kinova Jaco diverge
under the implicit law; and the reference mission's own bus hardware, whose thruster pulse train
alternates. About two minutes here.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import breve
from breve.diagnostics.diagnose import diagnose
from breve.diagnostics.signals import lag1, spectral_peak
from breve.model.loader import _example_robot_data_dir
from breve.runlog import open_run
from conftest import DIAGONAL, SPECS, short
from tolerance import within

OFF = ["inspection.enabled=false"]


def _fly(tmp_path, name, spec, overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the preflight's stability warnings are what is under test
        return breve.run(SPECS / spec, out=tmp_path / name, overrides=[*OFF, *overrides])


def _jumps(run_dir, t0, t1, signal="v_breve"):
    r = open_run(run_dir)
    t = r.signal("t")
    X = r.signal(signal)[(t >= t0) & (t <= t1)]
    return X, np.sqrt(np.mean(np.sum(np.diff(X, axis=0) ** 2, axis=1)))


def test_a_one_period_delay_is_a_sampled_data_instability_of_about_six_samples(tmp_path):
    """UR10, explicit damping, camera rotation damping 0.025 N m s (dt mu 1.42 at 33 Hz, inside
    the no-delay limit of 2), ``controller.delay: 1``. Truth: the delayed damping's closed form,
    the roots of ``z^2 - z + dt mu``, lies outside the unit circle (|z| = sqrt(dt mu) = 1.19) with
    a period of 2 pi / atan2(1.08, 0.5) = 5.5 samples; rerun without the delay, or at half the
    period, the oscillation is gone (the jumps fall by more than 100x)."""
    base = ["robot.model=ur10_box", *DIAGONAL, "controller.damping=explicit", "controller.ee.gains.D_rot=0.025",
            *short(20), "metrics.window_start=5"]
    run = _fly(tmp_path, "delay", "inspection_ideal.yaml", [*base, "controller.delay=1"])
    d = diagnose(run.run_dir)
    assert d.verdict == "sampled-data instability", d.reason
    ev = d.loop
    m = ev.worst.dominant
    assert ev.term == "delay" and m.task == "camera rotation" and not m.real
    dt_mu = d.theory.dt_mu_max
    roots = np.roots([1.0, -1.0, dt_mu])
    closed = 2 * math.pi / abs(np.angle(roots[0]))
    within("map period vs the delayed damping's closed form [samples]", abs(m.period_samples / closed - 1), 0.15,
           measured=0.084)  # 5.96 against 5.50: the mode carries the camera's stiffness too
    assert np.abs(roots).max() > 1.0
    within("map |z| vs 1.314 (README)", abs(m.modulus - 1.314), 5e-3, measured=4.5e-4)
    # the log's oscillation: 7.3 samples a period while the wheels hold the cycle (97 % of the window)
    assert 5.0 < ev.log_fast.period_samples < 8.0 and ev.saturation["share"] > 0.5
    assert "made by the computation delay" in d.reason and "unsaturated loop" in d.reason
    assert ev.remedy["divisor"] == 2   # the map at half the period is stable
    t0, t1 = d.window[0], d.window[1]
    _, rms = _jumps(run.run_dir, t0, t1)
    for name, extra in (("no_delay", []), ("half", ["controller.delay=1", "controller.dt=0.015", "plant.dt=0.015"])):
        rerun = _fly(tmp_path, name, "inspection_ideal.yaml", [*base, *extra])
        _, rms_rerun = _jumps(rerun.run_dir, t0, t1)
        within(f"{name}: jump RMS over the delayed run's", rms_rerun / rms, 0.01, measured={"no_delay": 1.9e-3,
                                                                                           "half": 9.8e-4}[name])


def test_the_seeds_law_held_by_its_wheels_is_an_instability_not_no_ripple(tmp_path):
    """The seed's explicit law on the 7-joint UR3 (multibody plant), judged over 10-20 s, while the
    wheels are at their limit in most periods: the log's alternation is broken (signal lag-1 -0.54,
    no direction persistent enough), which the law-only reading called "no ripple". Truth: the
    bus mode's closed form 1 - dt mu = -2.86 (mu = D_b / I_bus, configuration-independent), and
    the rerun at half the period does not ripple."""
    run = _fly(tmp_path, "seed7", "legacy_truth.yaml", ["robot.model=ur3_7_box", *short(30)])
    d = diagnose(run.run_dir, window=(10, 20))
    old = diagnose(run.run_dir, window=(10, 20), with_loop=False)
    assert old.verdict == "no ripple"   # what the law's own model concluded from this window
    assert d.verdict == "sampled-data instability", d.reason
    m = d.loop.worst.dominant
    within("map multiplier vs 1 - dt mu", abs(m.z.real - d.theory.multiplier), 0.05, measured=7.0e-3)
    assert m.real and m.task == "bus attitude" and d.loop.term == "damping"
    assert "reaction wheels" in d.loop.saturation["first"]["what"]
    within("share of the window's periods with an actuator at its limit vs 0.69 (README)",
           abs(d.loop.saturation["share"] - 0.69), 0.05, measured=3.7e-3)
    half = _fly(tmp_path, "half", "legacy_truth.yaml", ["robot.model=ur3_7_box", *short(20), "controller.dt=0.015",
                                                           "plant.dt=0.015"])
    assert diagnose(half.run_dir, window=(10, 20), with_loop=False).verdict != "sampled-data instability"
    _, rms = _jumps(run.run_dir, 10, 20)
    _, rms_half = _jumps(half.run_dir, 10, 20)
    within("half period: jump RMS over the original's", rms_half / rms, 0.01, measured=4.3e-3)


def test_explicit_damping_just_under_its_limit_is_a_decaying_ring(tmp_path):
    """UR5, explicit damping, camera rotation damping 0.0262 N m s: dt mu = 1.99, multiplier
    1 - dt mu = -0.99 (closed form), inside the unit circle. Truth: at half the period the
    alternation is gone, with the plant step halved it stays."""
    base = ["robot.model=ur5_box", *DIAGONAL, "controller.damping=explicit", "controller.ee.gains.D_rot=0.0262",
            *short(40), "metrics.window_start=10"]
    run = _fly(tmp_path, "ring", "inspection_ideal.yaml", base)
    d = diagnose(run.run_dir)
    assert d.verdict == "decaying ring", d.reason
    ring = d.loop.worst.ring
    within("map ring vs 1 - dt mu", abs(ring.z.real - (1 - d.theory.dt_mu_max)), 0.02, measured=1.3e-3)
    assert ring.real and ring.task == "camera rotation" and d.loop.worst.radius < 1.0
    t0, t1 = d.window[0], d.window[1]
    X, _ = _jumps(run.run_dir, t0, t1)
    lead = d.directions[0].direction
    for name, extra, alternates in (("half_period", ["controller.dt=0.015", "plant.dt=0.015"], False),
                                    ("half_plant_step", ["plant.dt=0.0075"], True)):
        rerun = _fly(tmp_path, name, "inspection_ideal.yaml", [*base, *extra])
        Y, _ = _jumps(rerun.run_dir, t0, t1)
        assert (lag1(np.diff(Y, axis=0) @ lead) < -0.5) == alternates, name


def test_a_posture_loop_past_its_explicit_limit_is_named_by_its_task_and_term(tmp_path):
    """xArm7, null-space posture damping 80 1/s: the posture loop is explicit, its multiplier
    1 - dt D_N = -1.4 (closed form; the law's own model reads the implicit task law, stable).
    Truth: with the plant step halved the ripple stays; at half the period (1 - 1.2 = -0.2) it is
    gone."""
    base = ["robot.model=xarm7_box", *DIAGONAL, "controller.arm.null_space.D=80", *short(30), "metrics.window_start=10"]
    run = _fly(tmp_path, "posture", "inspection_ideal.yaml", base)
    d = diagnose(run.run_dir)
    assert d.verdict == "sampled-data instability", d.reason
    m = d.loop.worst.dominant
    within("map multiplier vs 1 - dt D_N", abs(m.z.real - (1 - 0.03 * 80)), 1e-3, measured=2.6e-4)
    assert m.real and m.task == "null space" and d.loop.term == "posture"
    assert "of the null-space posture loop" in d.reason
    # the gain remedy: half the posture damping, 40 1/s, is inside the closed form's 2 / dt = 66.7
    g = d.loop.remedy["gain"]
    assert g["key"] == "controller.arm.null_space.D" and g["value"] == 40.0 and 40.0 < 2 / 0.03
    t0, t1 = d.window[0], d.window[1]
    lead = d.ripples[0].direction
    for name, extra, ripples in (("half_plant_step", ["plant.dt=0.0075"], True),
                                 ("half_period", ["controller.dt=0.015", "plant.dt=0.015"], False)):
        rerun = _fly(tmp_path, name, "inspection_ideal.yaml", [*base, *extra])
        Y, _ = _jumps(rerun.run_dir, t0, t1)
        assert (lag1(np.diff(Y, axis=0) @ lead) < -0.8) == ripples, name


def test_a_lightly_damped_stiffness_well_resolved_is_a_continuous_time_oscillation(tmp_path):
    """UR10 at 200 Hz, automatic gains with task rates 1 1/s and a damping ratio of 0.05: each
    task oscillates at omega = mu / 2 zeta = 10 rad/s (1.592 Hz, closed form of the law's model),
    126 samples a period. Truth: rerun at half the period, the log's oscillation keeps its
    frequency in hertz (the law-only reading said "no ripple": the signal is smooth at the step)."""
    base = ["robot.model=ur10_box", "controller.rates.camera_position=1", "controller.rates.camera_rotation=1",
            "controller.rates.bus=1", "controller.rates.damping_ratio=0.05", *short(30), "metrics.window_start=10"]
    run = _fly(tmp_path, "osc", "inspection_ideal.yaml", [*base, "controller.dt=0.005", "plant.dt=0.005"])
    d = diagnose(run.run_dir)
    assert d.verdict == "continuous-time oscillation", d.reason
    osc = d.loop.worst.oscillation
    within("map frequency vs mu / (4 pi zeta) [Hz]", abs(osc.frequency_hz - 10 / (2 * math.pi)), 0.02, measured=3.4e-3)
    within("map damping ratio vs 0.037 (README; asked 0.05 of the law's model)", abs(osc.damping_ratio - 0.037), 0.005,
           measured=4.4e-4)
    assert d.loop.worst.radius < 1.0
    # the logs over the whole scored window, 10-30 s (the frequency read to 0.05 Hz, padded finer)
    X, _ = _jumps(run.run_dir, 10, 30)
    rerun = _fly(tmp_path, "osc_half", "inspection_ideal.yaml", [*base, "controller.dt=0.0025", "plant.dt=0.0025"])
    Y, _ = _jumps(rerun.run_dir, 10, 30)
    # the strongest line between 1.2 and 2 Hz in each log (below it the CoM channel's own pair,
    # 0.8 Hz, leads the half-period log's spectrum)
    f, f_half = (1 / (dt * spectral_peak(Z, 1 / (2.0 * dt), 1 / (1.2 * dt), pad=8).period_samples)
                 for Z, dt in ((X, 0.005), (Y, 0.0025)))
    within("log frequency at dt vs at dt / 2, relative", abs(f_half / f - 1), 0.05, measured=7.9e-3)
    within("log frequency vs the closed form, relative", abs(f / (10 / (2 * math.pi)) - 1), 0.05, measured=1.0e-2)


def test_a_stiff_light_arm_that_diverges_under_the_implicit_law_gets_its_cause_and_period(tmp_path):
    """Kinova Jaco on a 20 kg bus, camera position stiffness 2000 N/m (100x the shipped): the
    implicit law damps implicitly but samples its stiffness, and on this arm's light wrist the
    loop as flown diverges within 7 s. Truth: the rerun at a third of the period flies the whole
    20 s (and at the original period with the stiffness at 20 N/m the mission flies)."""
    erd = _example_robot_data_dir()
    if erd is None:
        pytest.skip("example-robot-data is not installed")
    base = [f"robot.model={erd / 'kinova_description/robots/kinova.urdf'}", "robot.camera_frame=j2s6s200_end_effector",
            "robot.ee_frame=j2s6s200_end_effector", "robot.bus={mass: 20.0, size: [0.3, 0.3, 0.3], mount: top}",
            "guidance.camera.standoff=0.4", "guidance.orbit.clearance=1.125", *DIAGONAL,
            "controller.ee.gains.K_pos=2000", *short(20), "metrics.window_start=5"]
    run = _fly(tmp_path, "stiff", "inspection_ideal.yaml", base)
    assert run.status == "diverged"
    d = diagnose(run.run_dir)
    old = diagnose(run.run_dir, with_loop=False)
    assert "The sampled damping does not explain it" in old.reason   # the law-only reading
    assert d.verdict == "diverged" and d.loop.term == "stiffness", d.reason
    within("map radius before the divergence vs 1.264 (README)", abs(d.loop.worst.radius - 1.264), 5e-3, measured=4e-4)
    assert d.loop.remedy["divisor"] == 3
    assert "made by the stiffness" in d.reason and "controller.dt = 0.01 s" in d.reason
    # the gain remedy: the camera spring, not the wrist's rotation stiffness its mode lives in
    assert "controller.ee.gains.K_pos at 0.25x (500)" in d.reason
    assert d.loop.saturation["first"] is not None and "first limit to give way" in d.reason
    third = _fly(tmp_path, "third", "inspection_ideal.yaml", [*base, "controller.dt=0.01", "plant.dt=0.01"])
    assert third.status == "complete"


def test_the_thrusters_pulse_train_is_named_not_blamed_on_the_plant(tmp_path):
    """The reference mission on its bus hardware (`make demo`'s spec), first 120 s, judged over
    90-120 s: remainder pulse modulation fires the thrusters' minimum impulse bit on one period and
    off the next, and the body rates alternate, while the loop as flown (allocation smoothed) is
    stable with no ring. Truth, read from the causal reruns' logs: with
    ``bus.allocation.modulation: none`` the alternation is gone (the jumps fall to 0.024x), with
    the plant step halved it stays (1.0x). Before the pulse evidence the doctor called this a
    plant integration artefact."""
    from breve.diagnostics.causal import causal

    run = breve.run(SPECS / "inspection.yaml", out=tmp_path / "hw",
                    overrides=[*OFF, "simulation.duration=120", "simulation.termination=duration"])
    res = causal(run.run_dir, out=tmp_path / "causal")
    d = res.original
    t0, t1 = d.window[0], d.window[1]
    X, _ = _jumps(run.run_dir, t0, t1)
    lead = np.linalg.svd(np.diff(X, axis=0), full_matrices=False)[2][0]   # the jumps' dominant direction
    along = np.diff(X, axis=0) @ lead
    assert lag1(along) < -0.9   # measured -0.96
    truth = {}
    for name in ("modulation", "plant_step"):
        Y, _ = _jumps(res.experiment(name).run_dir, t0, t1)
        along_rerun = np.diff(Y, axis=0) @ lead
        truth[name] = np.sqrt(np.mean(along_rerun ** 2) / np.mean(along ** 2)), lag1(along_rerun)
    # along the jumps' dominant direction (the whole jump falls to 0.034x: the slow motion's jumps remain;
    # along the doctor's jump direction 0, 0.0068x)
    within("no modulation: jump RMS over the original's", truth["modulation"][0], 0.05, measured=2.4e-2)
    assert truth["modulation"][1] > 0.0                                     # measured +0.73: smooth
    within("half the plant step: jump RMS over the original's, - 1", abs(truth["plant_step"][0] - 1), 0.01,
           measured=3.7e-11)
    assert truth["plant_step"][1] < -0.9                                    # measured -0.96: still alternating

    assert d.verdict == "pulse modulation", d.reason
    old = diagnose(run.run_dir, with_loop=False)
    assert old.verdict == "plant integration artefact"   # the law's own model cannot see the pulses
    assert d.loop.worst.radius < 1.0 and d.loop.worst.ring is None
    pu = d.pulses
    assert pu.alternates and pu.modulation == "remainder"
    assert d.to_json()["pulses"] == pu.as_dict() and pu.as_dict()["alternates"] is True
    within("fired force's jumps' lag-1 vs -0.99", abs(pu.lag1 + 0.99), 0.05, measured=3.2e-3)
    assert "minimum impulse bit" in d.reason and "plant's integration" not in d.reason
    assert res.outcome(res.experiment("modulation")) == "gone"
    assert res.outcome(res.experiment("plant_step")) == "kept"
    assert res.conclusion.startswith("pulse modulation"), res.conclusion
    without = res.experiment("modulation").diagnosis
    assert without.verdict == "no ripple" and not without.pulses.alternates, without.reason
