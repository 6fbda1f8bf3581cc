"""The ripple doctor.

1. Known answers on small linear systems with a known dt* (no robot): one time series per verdict,
   built from the sampled law (or a plant) it is meant to model, through ``jump_directions`` and
   ``classify``; and the negative controls of the ripple thresholds.
2. The shipped specs on both plants and on the second robot (``runs`` fixture; extra runs short).
3. Windows and run states through the CLI.
4. The JSON form against the module docstring.
"""

from __future__ import annotations

import math

import importlib
import json
import re
import shutil

import numpy as np
import pytest
from conftest import SPECS, short
from tolerance import within

import breve
from breve.cli import main
from breve.diagnostics import (
    VERDICTS,
    classify,
    diagnose,
    direction_evidence,
    jump_directions,
    lag1,
    parse_window,
    theory_from_matrices,
)
from breve.diagnostics.diagnose import DiagnosisError, remedies_for
from breve.diagnostics.signals import MIN_WINDOW_SAMPLES, RIPPLE_AMPLITUDE, RIPPLE_LAG1, RIPPLE_PERSISTENCE
from breve.damping_laws import ReducedDynamics, get_damping_law
from breve.sim.loop import StabilityWarning

# -- 1. known answers on small linear systems --------------------------------------------------------

# Three decoupled damping modes in rotated coordinates: M = Q diag(m) Q^T, D = Q diag(m mu) Q^T, so
# the rates are exactly MU, the mode shapes the (orthonormal) columns of Q, and dt* = 2 / 100 s.
_Q = np.linalg.qr(np.random.default_rng(7).standard_normal((3, 3)))[0]
MASS, MU = np.array([1.0, 2.0, 4.0]), np.array([100.0, 2.0, 0.5])
M = _Q @ np.diag(MASS) @ _Q.T
D = _Q @ np.diag(MASS * MU) @ _Q.T
K_LIN = 1e-3 * M  # a weak stiffness: the position modes sit just inside the unit circle
FAST, MID, SLOW = _Q[:, 0], _Q[:, 1], _Q[:, 2]
DT_STAR = 2.0 / MU.max()
N = 1500  # samples per synthetic window
GAIN = "controller.base.gains.D"


def _law(dt: float, integrator: str = "explicit_euler"):
    return theory_from_matrices(M, D, K_LIN, dt, integrator)


def _slow_motion(n: int) -> np.ndarray:
    """(n, 3) smooth motion in the two slow mode directions (periods of 700 and 1100 samples)."""
    k = np.arange(n)
    return np.sin(2 * np.pi * k / 700)[:, None] * SLOW + 0.5 * np.cos(2 * np.pi * k / 1100)[:, None] * MID


def _saturated_sampled_damping(dt: float, f_max: float = 5.0, n: int = N, settle: int = 300) -> np.ndarray:
    """e+ = e - dt M^-1 sat(D e): the sampled damping under an actuator limit, from a small start.

    Past dt* the fast mode grows until the force saturates, then sits on a period-2 limit cycle
    (as the reaction wheels hold the legacy run's ripple).
    """
    e, out = 1e-3 * FAST, []
    for _ in range(n + settle):
        e = e - dt * np.linalg.solve(M, np.clip(D @ e, -f_max, f_max))
        out.append(e)
    return np.array(out[settle:])


def _verdict(X: np.ndarray, th, **kw):
    directions, signal = jump_directions(X), direction_evidence(X)
    kind, reason = classify(directions, signal.dominant_lag1, th, **kw)
    assert kind in VERDICTS
    return directions, signal, kind, reason


def _spd(rng, n, cond):
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q @ np.diag(np.geomspace(1.0, cond, n)) @ Q.T


def test_theory_gives_dt_star_exactly_and_the_map_eigenvalue_on_a_coupled_system():
    rng = np.random.default_rng(3)
    M9, D9 = _spd(rng, 9, 1e3), _spd(rng, 9, 10.0)
    mu_max = float(np.max(np.linalg.eigvals(np.linalg.solve(M9, D9)).real))
    K9 = 1e-4 * M9
    th = theory_from_matrices(M9, D9, K9, dt=1.0)
    within("dt* vs 2 / mu_max (relative)", abs(th.critical_dt - 2.0 / mu_max) * mu_max, 1e-12, measured=5.0e-15)
    dt = 1.3 * th.critical_dt
    explicit = theory_from_matrices(M9, D9, K9, dt)
    assert explicit.map_run.is_real
    within("explicit map eigenvalue vs 1 - dt mu_max", abs(explicit.map_run.value - (1 - dt * mu_max)), 1e-3,
           measured=4.6e-5)
    implicit = theory_from_matrices(M9, D9, K9, dt, "imex_euler")
    assert abs(implicit.map_run.value) < 1 and abs(explicit.map_imex.value) < 1


def test_lag1_reads_minus_one_on_a_growing_period2():
    x = (-2.84) ** np.arange(30)
    within("lag-1 + 1 of a growing period-2", lag1(x) + 1, 1e-12, measured=0.0)
    within("lag-1 - 1 of a smooth ramp", 1 - lag1(np.linspace(0, 1, 50)), 1e-12, measured=0.0)
    # The sampled law's own growth, before any limit: e_k = (1 - dt mu)^k e_0 at dt = 1.3 dt*.
    stepper, v, out = get_damping_law("explicit_euler"), FAST.copy(), []
    for _ in range(30):
        v = stepper.step(ReducedDynamics(M=M, D=D, f_explicit=np.zeros(3), v=v, v_des=np.zeros(3)), 1.3 * DT_STAR)
        out.append(v @ FAST)
    within("lag-1 + 1 of the unsaturated sampled law", lag1(np.array(out)) + 1, 1e-12, measured=0.0)


def test_sampled_data_instability_known_answer_with_its_remedies():
    dt = 1.3 * DT_STAR  # dt mu_max = 2.6: multiplier -1.6
    th = _law(dt)
    within("synthetic dt* vs 2 / mu_max [s]", abs(th.critical_dt - 0.02), 1e-15, measured=3.5e-18)
    within("map eigenvalue vs 1 - dt mu_max", abs(th.map_run.value - (1 - 2.6)), 1e-5, measured=4.2e-7)
    ripple = _saturated_sampled_damping(dt)
    X = ripple + _slow_motion(N)
    remedies = remedies_for(th, dt, GAIN, 2.0)
    directions, signal, kind, reason = _verdict(X, th, explicit=True, law="explicit", mode_name="bus rate",
                                                remedies=remedies)
    assert kind == "sampled-data instability", reason
    lead = directions[0]
    assert lead.ripples and signal.dominant_lag1 > 0.99  # the slow motion dominates the signal itself
    within("ripple direction vs the fast mode (1 - |cos|)", 1 - abs(lead.direction @ FAST), 1e-3, measured=5.2e-5)
    within("ripple lag-1 + 1", lead.lag1 + 1, 1e-3, measured=5.1e-8)
    within("ripple amplitude margin over RIPPLE_AMPLITUDE", RIPPLE_AMPLITUDE / lead.amplitude, 0.2,
           measured=0.12)
    assert lead.persistence == 1.0
    # A limit cycle, not a growth or a decay: the same jump RMS in the first and last thirds.
    p = np.diff(ripple @ FAST)
    within("limit cycle: jump RMS last third / first third - 1",
           abs(np.std(p[-N // 3:]) / np.std(p[:N // 3]) - 1), 1e-6, measured=1.5e-10)
    # The remedies' numbers.
    within("remedy dt* vs 2 / mu_max [s]", abs(remedies.critical_dt - 2 / MU.max()), 1e-15, measured=3.5e-18)
    assert remedies.control_dt < remedies.critical_dt and remedies.gain == GAIN and remedies.gain_now == 2.0
    within("remedy gain_stable vs gain_now * 2 / (dt mu)", abs(remedies.gain_stable - 2.0 * 2 / 2.6), 1e-12,
           measured=2.2e-16)
    within("remedy implicit_ratio vs 1 / (1 + dt mu)", abs(remedies.implicit_ratio - 1 / 3.6), 1e-12, measured=5.6e-17)
    within("remedy implicit_rate vs mu / (1 + dt mu) [1/s]", abs(remedies.implicit_rate - 100 / 3.6), 1e-9,
           measured=0.0)
    for text in ("bus rate mode", "dt * mu_max = 2.60 > 2", "-1.60", "dt* = 0.02 s", f"{GAIN} below about 1.54",
                 "0.278x its damping"):
        assert text in reason, (text, reason)
    assert "On the reduced plant" not in reason
    reduced = _verdict(X, th, explicit=True, law="explicit", plant="reduced")[3]
    assert "--causal reruns it on the multibody plant" in reduced


def _forced(dt: float, broadband: float, n: int = N, settle: int = 300, seed: int = 1) -> np.ndarray:
    """The explicit law at ``dt`` tracking the slow motion, with a small broadband input on the fast mode.

    A smooth input alone cannot keep a Nyquist ring alive (the fast direction then carries only
    rounding); actuator noise does, as the step-scale inputs of a real run do.
    """
    rng, e, out = np.random.default_rng(seed), np.zeros(3), []
    ref = _slow_motion(n + settle)
    for k in range(n + settle):
        f = D @ ref[k] + broadband * rng.standard_normal() * (M @ FAST)
        e = e + dt * np.linalg.solve(M, f - D @ e)
        out.append(e)
    return np.array(out[settle:])


def test_decaying_ring_known_answer():
    dt = 0.8 * DT_STAR  # dt mu_max = 1.6: multiplier -0.6, a ring that decays every period
    th = _law(dt)
    directions, _, kind, reason = _verdict(_forced(dt, 0.1), th, explicit=True, law="explicit", mode_name="bus rate")
    assert kind == "decaying ring", reason
    ring = next(d for d in directions if abs(d.direction @ FAST) > 0.99)
    assert not any(d.ripples for d in directions)
    # Differenced AR(1) with multiplier r reads lag-1 -(1 - r) / 2 = -dt mu / 2.
    within("ring jump lag-1 vs -dt mu / 2", abs(ring.lag1 + 0.8), 0.03, measured=4.4e-4)
    within("ring amplitude / RIPPLE_AMPLITUDE", ring.amplitude / RIPPLE_AMPLITUDE, 0.5, measured=0.31)
    assert ring.persistence < RIPPLE_PERSISTENCE  # measured 0.5
    assert "-0.60 in (-1, 0)" in reason and f"jump direction {ring.index}" in reason
    # The same inputs below dt mu = 1 (multiplier +0.2): the jumps do not alternate (-dt mu / 2 = -0.4).
    dt = 0.4 * DT_STAR
    directions, _, kind, reason = _verdict(_forced(dt, 0.1), _law(dt), explicit=True, law="explicit")
    assert kind == "no ripple", reason
    ring = next(d for d in directions if abs(d.direction @ FAST) > 0.99)
    within("monotone mode jump lag-1 vs -dt mu / 2", abs(ring.lag1 + 0.4), 0.03, measured=8.7e-3)


def test_continuous_time_oscillation_known_answer():
    rng = np.random.default_rng(2)
    k = np.arange(N)
    # An oscillation at omega dt = 1.5 (4.2 samples a period), a slower one, and noise.
    X = (np.sin(1.5 * k)[:, None] * FAST + 0.3 * np.sin(1.05 * k + 1)[:, None] * MID
         + 0.05 * rng.standard_normal((N, 3)))
    for th, explicit in ((_law(0.4 * DT_STAR), True), (_law(1.3 * DT_STAR, "imex_euler"), False)):
        law = "explicit" if explicit else "implicit"
        directions, signal, kind, reason = _verdict(X, th, explicit=explicit, law=law)
        assert kind == "continuous-time oscillation", reason
        assert not any(d.ripples for d in directions)
        within("signal lag-1 vs cos(omega dt)", abs(signal.dominant_lag1 - np.cos(1.5)), 0.02, measured=1.0e-4)


def _stiff_plant(h: float, n: int = N, settle: int = 300, f_max: float = 5.0) -> np.ndarray:
    """Velocity of m x'' = -k x - sat(c x') under explicit Euler at step h past its limit (c h / m = 2.6)."""
    m, k, c = 1.0, 50.0, 2.6 / h
    x, v, out = 0.0, 1e-3, []
    for _ in range(n + settle):
        f = -k * x - np.clip(c * v, -f_max, f_max)
        x, v = x + h * v, v + h * f / m
        out.append(v)
    return np.array(out[settle:])


def test_plant_integration_artefact_known_answer():
    X = _slow_motion(N) + _stiff_plant(1.3 * DT_STAR)[:, None] * FAST
    th = _law(1.3 * DT_STAR, "imex_euler")  # the controller's law: implicit, stable at any period
    assert abs(th.map_run.value) <= 1.0
    directions, _, kind, reason = _verdict(X, th, explicit=False, law="implicit")
    assert kind == "plant integration artefact", reason
    within("plant ripple lag-1 + 1", directions[0].lag1 + 1, 5e-3, measured=4.7e-4)
    assert directions[0].ripples and "halving plant.dt" in reason and "damping implicit" in reason
    kind, reason = _verdict(X, th, explicit=False, law="implicit", plant="reduced")[2:]
    assert kind == "plant integration artefact" and "experiment (d)" in reason
    # An explicit law inside its limit does not make it either.
    assert _verdict(X, _law(0.4 * DT_STAR), explicit=True, law="explicit")[2] == "plant integration artefact"
    # The same data under the explicit law past dt*: the law explains it.
    assert _verdict(X, _law(1.3 * DT_STAR), explicit=True, law="explicit")[2] == "sampled-data instability"


def test_no_ripple_and_diverged_known_answers():
    X = _slow_motion(N) + 1e-4 * np.random.default_rng(3).standard_normal((N, 3))
    kind, reason = _verdict(X, _law(0.4 * DT_STAR), explicit=True, law="explicit")[2:]
    assert kind == "no ripple" and "smooth at the step scale" in reason, reason
    kind, reason = _verdict(X, _law(1.3 * DT_STAR), explicit=True, law="explicit")[2:]
    assert kind == "no ripple" and "not excited" in reason, reason  # the law is unstable, the data are not
    divergence = {"field": "v", "index": 3, "step": 121, "value": "-9.6e10", "message": "v[3] = -9.6e10 at step 121"}
    th = _law(1.3 * DT_STAR)
    kind, reason = _verdict(X, th, explicit=True, law="explicit", status="diverged", divergence=divergence,
                            mode_name="bus rate", remedies=remedies_for(th, th.dt, GAIN, 2.0))[2:]
    assert kind == "diverged"
    for text in ("v[3]", "step 121", "bus rate mode has dt * mu_max = 2.60 > 2", "growing period-2", "dt* = 0.02 s"):
        assert text in reason, (text, reason)
    kind, reason = _verdict(X, _law(1.3 * DT_STAR, "imex_euler"), explicit=False, law="implicit", status="diverged",
                            divergence=divergence)[2:]
    assert kind == "diverged" and "v[3]" in reason and "does not explain it" in reason, reason


def test_differenced_white_noise_does_not_ripple():
    W = np.random.default_rng(4).standard_normal((N, 3))
    directions, signal, kind, reason = _verdict(W, _law(0.4 * DT_STAR), explicit=True, law="explicit")
    for d in directions:
        within(f"white-noise jump direction {d.index} lag-1 vs -0.5", abs(d.lag1 + 0.5), 0.05, measured=1.7e-2)
        assert not d.ripples and d.persistence == 0.0 and d.lag1 > RIPPLE_LAG1
    assert kind == "continuous-time oscillation" and abs(signal.dominant_lag1) < 0.1, reason
    # Even under a law past its limit, noise is not evidence of the law's ripple.
    assert _verdict(W, _law(1.3 * DT_STAR), explicit=True, law="explicit")[2] == "no ripple"


def test_a_ripple_in_the_third_signal_direction_is_found_by_the_jumps():
    """The ur5 case in miniature: a period-2 smaller than two slow motions."""
    X = _slow_motion(N) + 0.05 * (-1.0) ** np.arange(N)[:, None] * FAST
    signal = direction_evidence(X)
    within("signal direction 2 vs the ripple (1 - |cos|)", 1 - abs(signal.directions[2] @ FAST), 1e-4,
           measured=1.2e-8)
    assert signal.lag1[2] < -0.99 and signal.dominant_lag1 > 0.99  # the signal's own SVD leads with smooth
    directions, _, kind, reason = _verdict(X, _law(1.3 * DT_STAR), explicit=True, law="explicit")
    within("jump direction 0 vs the ripple (1 - |cos|)", 1 - abs(directions[0].direction @ FAST), 1e-4,
           measured=1.0e-9)
    assert directions[0].ripples and kind == "sampled-data instability", reason


def test_window_parsing():
    assert parse_window("100:150") == (100.0, 150.0) and parse_window(":50") == (None, 50.0)
    assert parse_window("100:") == (100.0, None) and parse_window(None) == (None, None)
    with pytest.raises(DiagnosisError, match="T0:T1"):
        parse_window("100-150")


# -- 2. robot runs ---------------------------------------------------------------------------------

BUS_RATE = 128.7053  # D_b / I_bus of the ur3 bus [1/s]
SMOOTH = 0.5  # a signal lag-1 above this is smooth at the step scale


@pytest.mark.parametrize("name", ["legacy", "truth"])
def test_legacy_law_reads_sampled_data_instability_on_both_plants(runs, name):
    d = diagnose(runs[name].run_dir)
    assert d.verdict == "sampled-data instability", d.reason
    fastest, over_cfg = d.mode["fastest"], d.mode["over_configurations"]
    assert fastest["name"] == "bus rate" and fastest["gain"] == GAIN
    within(f"{name} bus rate [1/s] vs 128.7053", abs(fastest["mu"] - BUS_RATE), 1e-3, measured=5.1e-6)
    assert over_cfg["configuration_independent"] and d.mode["over_run"]["configuration_independent"]
    within(f"{name} bus rate spread over configurations (max / min - 1)", over_cfg["max"] / over_cfg["min"] - 1,
           1e-9, measured=2.8e-14)
    within(f"{name} dt* [s] vs 2 / 128.7", abs(d.theory.critical_dt - 2 / 128.7), 1e-4, measured=6.4e-7)
    ev = d.theory.map_run
    assert ev.is_real
    within(f"{name} map eigenvalue vs -2.883 (seed -2.81)", abs(ev.value.real + 2.883), 1e-3, measured=3.4e-4)
    lead = d.ripples[0]
    assert lead.index == 0 and lead.persistence == 1.0
    within(f"{name} ripple lag-1 + 1", lead.lag1 + 1, 0.01, measured=3.6e-3)
    within(f"{name} ripple amplitude vs 1.866", abs(lead.amplitude - 1.866), 0.01,
           measured={"legacy": 9.1e-5, "truth": 1.3e-3}[name])
    within(f"{name} mode alignment 1 - |cos|", 1 - d.mode_alignment, 0.2,
           measured={"legacy": 2.3e-5, "truth": 1.9e-7}[name])
    r = d.remedies
    assert r.control_dt < r.critical_dt and r.gain == GAIN and r.gain_now == 2.0
    within(f"{name} gain_stable vs 2 * 2 / (0.03 * 128.7)", abs(r.gain_stable - 4 / (0.03 * BUS_RATE)), 1e-4,
           measured=4.1e-8)
    within(f"{name} gain_stable vs 1.036", abs(r.gain_stable - 1.036), 1e-3, measured=4.2e-5)
    within(f"{name} implicit_ratio vs 0.206", abs(r.implicit_ratio - 0.2057), 1e-3, measured=1.2e-5)
    within(f"{name} provenance |s_min_G rebuilt - logged|", d.provenance["max_abs_diff_s_min_G"], 1e-12, measured=0.0)
    assert d.gamma_direction["singular_value"] > 0.3  # a well-conditioned Gamma direction (measured 0.765)
    for text in ("bus rate mode", "dt* = 0.01554 s", f"{GAIN} below about 1.04 (now 2)", "0.206x"):
        assert text in d.reason, (text, d.reason)
    assert ("--causal reruns it on the multibody plant" in d.reason) == (name == "legacy")


def test_legacy_bus_rate_signal_reads_the_same(runs):
    d = diagnose(runs["legacy"].run_dir, window=(100, 150), signal="omega_b")
    assert d.verdict == "sampled-data instability" and len(d.data.dominant_direction) == 3, d.reason
    within("omega_b mode alignment 1 - |cos|", 1 - d.mode_alignment, 0.2, measured=2.8e-7)


@pytest.mark.parametrize("name", ["imex", "imex_reduced"])
def test_reference_mission_reads_no_ripple(runs, name):
    d = diagnose(runs[name].run_dir)
    assert d.verdict == "no ripple" and d.remedies is None and not d.ripples, d.reason
    within(f"{name} 1 - signal lag-1", 1 - d.data.dominant_lag1, 0.05, measured=4.5e-7)
    largest = max(x.amplitude for x in d.directions)
    within(f"{name} largest jump amplitude / RIPPLE_AMPLITUDE", largest / RIPPLE_AMPLITUDE, 0.2, measured=0.06)
    within(f"{name} provenance", d.provenance["max_abs_diff_s_min_G"], 1e-12, measured=0.0)


@pytest.mark.parametrize("name", ["dt010", "dt010_truth"])
def test_explicit_law_inside_its_limit_reads_a_decaying_ring(runs, name):
    d = diagnose(runs[name].run_dir)
    assert d.verdict == "decaying ring" and d.remedies is None and not d.ripples, d.reason
    within(f"{name} dt mu_max vs 0.01 * 128.7053", abs(d.theory.dt_mu_max - 0.01 * BUS_RATE), 1e-5, measured=5.1e-8)
    ring = d.directions[0]
    # The ring's alternation is weak: lag-1 just past -0.5, three thousandths of the motion.
    within(f"{name} ring jump lag-1 vs -0.503", abs(ring.lag1 + 0.503), 0.002,
           measured={"dt010": 7.8e-5, "dt010_truth": 1.4e-4}[name])
    within(f"{name} ring amplitude vs 3.1e-3", abs(ring.amplitude - 3.1e-3), 2e-4, measured=3.9e-5)
    assert ring.persistence == 0.0 and "-0.29 in (-1, 0)" in d.reason


@pytest.fixture(scope="module")
def ur5_runs(tmp_path_factory):
    """The second robot (about 3 s): the legacy law with a bus D of 36 and 0.1 N m wheels, 60 s;
    the reference mission, 40 s."""
    base = tmp_path_factory.mktemp("ur5")
    with pytest.warns(StabilityWarning):
        legacy = breve.run(SPECS / "legacy_explicit.yaml", out=base / "legacy", overrides=[
            "robot.model=ur5_box", "controller.base.gains.D=36", "controller.base.torque_limit=0.1",
            *short(60), "inspection.enabled=false", "metrics.window_start=20"])
    reference = breve.run(SPECS / "inspection.yaml", out=base / "reference",
                          overrides=["robot.model=ur5_box", *short(40)])
    return {"legacy": legacy.run_dir, "reference": reference.run_dir}


def test_second_robot_ripple_outside_the_signals_dominant_direction(ur5_runs):
    d = diagnose(ur5_runs["legacy"])
    assert d.verdict == "sampled-data instability" and d.mode["fastest"]["name"] == "bus rate", d.reason
    within("ur5 bus rate [1/s] vs 36 / I_bus = 117.1875", abs(d.mode["fastest"]["mu"] - 117.1875), 1e-6,
           measured=1.4e-13)
    within("ur5 gain_stable vs 36 * 2 / (0.03 * 117.1875)", abs(d.remedies.gain_stable - 20.48), 1e-6,
           measured=2.5e-14)
    # Over the scored window the signal's own SVD leads with smooth motion; the ripple is mostly
    # its 3rd direction, and the first direction of the jumps.
    d = diagnose(ur5_runs["legacy"], window=(20, 60))
    assert d.verdict == "sampled-data instability", d.reason
    lead = d.ripples[0]
    cos = np.abs(d.data.directions @ lead.direction)
    assert lead.index == 0 and int(np.argmax(cos)) == 2, cos  # measured |cos| 0.40, 0.58, 0.71
    assert d.data.dominant_lag1 > SMOOTH and d.data.lag1[2] < -0.5  # measured +0.994, -0.819
    within("ur5 ripple lag-1 + 1", lead.lag1 + 1, 0.02, measured=5.6e-3)
    within("ur5 ripple amplitude margin RIPPLE_AMPLITUDE / amplitude", RIPPLE_AMPLITUDE / lead.amplitude, 0.2,
           measured=0.085)
    within("ur5 mode alignment 1 - |cos|", 1 - d.mode_alignment, 0.2, measured=1.4e-6)



def test_second_robot_reference_mission_reads_no_ripple(ur5_runs):
    d = diagnose(ur5_runs["reference"])
    assert d.verdict == "no ripple" and not d.ripples, d.reason
    assert "ends before the scored window" in d.reason  # a 40 s run: all of it diagnosed


# -- 3. windows and run states through the CLI -------------------------------------------------------

LEGACY_SPAN = "the run spans [0, 149.97] s (5000 steps)"


def _diagnose_cli(capsys, run_dir, *args):
    capsys.readouterr()
    code = main(["diagnose", str(run_dir), *args])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("window, message", [
    ("200:300", "reaches outside the run"),
    ("150:100", "is empty or reversed"),
    ("100:100.09", f"holds 3 steps, fewer than the {MIN_WINDOW_SAMPLES}"),
    ("100-150", "T0:T1"),
])
def test_bad_windows_exit_2_naming_the_runs_span(runs, capsys, window, message):
    code, out, err = _diagnose_cli(capsys, runs["legacy"].run_dir, "--window", window)
    assert code == 2 and message in err, err
    if window != "100-150":
        assert LEGACY_SPAN in err, err


@pytest.mark.parametrize("window, t0, n_steps", [("100:", 100.02, 1666), (":150", 0.0, 5000)])
def test_open_ended_windows_work(runs, capsys, window, t0, n_steps):
    code, out, _ = _diagnose_cli(capsys, runs["legacy"].run_dir, "--window", window, "--json")
    assert code == 0
    w = json.loads(out)["window"]
    assert w["default"] is False and w["n_steps"] == n_steps and w["t1"] == pytest.approx(149.97, abs=1e-9)
    assert w["t0"] == pytest.approx(t0, abs=1e-9)


def test_unknown_signal_exits_2(runs, capsys):
    code, _, err = _diagnose_cli(capsys, runs["legacy"].run_dir, "--signal", "tau")
    assert code == 2 and "--signal" in err


def test_a_three_step_run_exits_2_naming_its_span(tmp_path, capsys):
    res = breve.run(SPECS / "inspection.yaml", out=tmp_path / "three", overrides=short(0.09))
    assert res.status == "complete"
    code, _, err = _diagnose_cli(capsys, res.run_dir)
    assert code == 2 and "only 3 logged steps" in err and "the run spans [0, 0.06] s (3 steps)" in err, err


def test_a_diverged_run_reads_diverged_naming_the_field_and_step(tmp_path, capsys):
    with pytest.warns(StabilityWarning):
        res = breve.run(SPECS / "inspection.yaml", out=tmp_path / "div", overrides=["controller.gains=spec", 
            "controller.damping=explicit", "inspection.enabled=false", *short(5)])
    assert res.status == "diverged"
    error = json.loads((res.run_dir / "manifest.json").read_text())["error"]
    code, out, _ = _diagnose_cli(capsys, res.run_dir, "--json")
    assert code == 0
    j = json.loads(out)
    assert j["status"] == "diverged" and j["verdict"]["kind"] == "diverged" and j["divergence"] == error
    reason = j["verdict"]["reason"]
    assert f"{error['field']}: {error['message']}" in reason and f"step {error['step']}" in reason, reason
    # The guard ends the run when the model's factorization fails, some time after the unstable
    # mode has grown (joint rates past 1 rad/s by 0.27 s; measured end 1.14 s, 1.53 s with the
    # speed profile): only the window of the 5 s run is asserted.
    assert 0.27 < error["step"] * 0.03 < 5.0, error
    # The camera-rotation damping at dt mu = 33.5 past its limit is why.
    assert "camera rotation mode has dt * mu_max = 33.48 > 2" in reason and "growing period-2" in reason
    code, out, _ = _diagnose_cli(capsys, res.run_dir)
    assert code == 0 and "verdict: diverged: the run diverged" in out and "run diverged" in out


def test_an_incomplete_run_is_named_incomplete(runs, tmp_path, capsys):
    run_dir = tmp_path / "incomplete"
    shutil.copytree(runs["legacy"].run_dir, run_dir)
    manifest = json.loads((run_dir / "manifest.json").read_text())
    manifest["status"] = "running"  # what a killed writer leaves behind
    (run_dir / "manifest.json").write_text(json.dumps(manifest))
    (run_dir / "summary.json").unlink(missing_ok=True)
    code, out, _ = _diagnose_cli(capsys, run_dir, "--json")
    assert code == 0
    j = json.loads(out)
    assert j["status"] == "incomplete" and j["verdict"]["kind"] == "sampled-data instability"
    assert "The run is incomplete" in j["verdict"]["reason"] and "5000 published steps" in j["verdict"]["reason"]
    code, out, _ = _diagnose_cli(capsys, run_dir)
    assert code == 0 and "run incomplete" in " ".join(out.split())  # the table's title


# -- 4. the JSON form ------------------------------------------------------------------------------------


def _docstring_form(doc: str):
    """The JSON form of the module docstring as a tree: key -> subtree (None: any value)."""
    text = doc.split("JSON form", 1)[1].split("::", 1)[1]
    pos = 0

    def skip():
        nonlocal pos
        while pos < len(text) and text[pos] in " \n,|":
            pos += 1

    def obj():
        nonlocal pos
        assert text[pos] == "{"
        pos += 1
        skip()
        if text.startswith("...", pos):
            pos = text.index("}", pos) + 1
            return None
        out = {}
        while text[pos] != "}":
            m = re.compile(r'"(\w+)"').match(text, pos)
            assert m, text[pos:pos + 40]
            pos = m.end()
            skip()
            out[m[1]] = None
            if text[pos] == ":":
                pos += 1
                skip()
                if text.startswith("null", pos):
                    pos += 4
                    skip()
                if text[pos] == "{":
                    out[m[1]] = obj()
                elif text[pos] == "[":
                    pos += 1
                    sub = obj() if text[pos] == "{" else None
                    pos = text.index("]", pos) + 1
                    out[m[1]] = [sub] if sub else None
            skip()
        pos += 1
        return out

    pos = text.index("{")
    return obj()


def _check_form(form: dict, value: dict, where: str = "") -> None:
    assert set(value) == set(form), (where, sorted(set(value) ^ set(form)))
    for key, sub in form.items():
        if isinstance(sub, dict) and value[key] is not None:
            _check_form(sub, value[key], f"{where}.{key}")
        elif isinstance(sub, list):
            for item in value[key]:
                _check_form(sub[0], item, f"{where}.{key}[]")


def test_json_keys_are_the_docstrings(runs, capsys):
    form = _docstring_form(importlib.import_module("breve.diagnostics.diagnose").__doc__)
    assert list(form)[:3] == ["run_dir", "status", "signal"] and "verdict" in form and len(form) == 20
    for name in ("legacy", "imex"):  # remedies filled in and null
        code, out, _ = _diagnose_cli(capsys, runs[name].run_dir, "--json")
        assert code == 0
        j = json.loads(out)
        _check_form(form, j)
        assert j["status"] == "complete" and (j["remedies"] is None) == (name == "imex")
    assert j["verdict"]["kind"] == "no ripple"


def test_stability_map_over_configurations_and_along_the_run(runs, tmp_path, capsys):
    from breve.diagnostics import stability_map as sm
    from breve.spec import load_spec

    legacy = load_spec(SPECS / "legacy_explicit.yaml")
    conf = sm.sample_configurations(legacy, n=60, seed=1)
    # With the legacy gains the bus mode mu = D_b / I_bus = 128.7 1/s is the fastest everywhere:
    # dt* does not depend on the arm (measured 0.015540 at every sample).
    within("legacy dt* spread over configurations [s]", np.ptp(conf.critical_dt), 1e-9, measured=2.8e-16)
    within("legacy dt* vs 2 / 128.7 [s]", abs(conf.critical_dt.min() - 2 / 128.7), 1e-4, measured=6.4e-7)
    # With the reference camera damping (D_rot 0.2 N m s) the light wrist dominates and dt* shrinks
    # with conditioning: well-conditioned configurations are the stiffest (measured 0.0018 s).
    ref = sm.sample_configurations(load_spec(SPECS / "inspection.yaml", ["controller.damping=explicit",
                                                                        "controller.gains=spec"]), n=60, seed=1)
    assert ref.critical_dt.min() < 0.2 * conf.critical_dt.min()
    # the same gains under the shipped implicit law: no critical period on its own model
    implicit = sm.sample_configurations(load_spec(SPECS / "inspection.yaml", ["controller.gains=spec"]), n=10, seed=1)
    assert implicit.limit == math.inf and np.isinf(implicit.critical_dt).all()
    capsys.readouterr()  # drop anything printed so far (RELTOL_SCALE=0 prints residuals)
    assert main(["stability", str(runs["legacy"].run_dir), "--samples", "30", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    run_set = next(s for s in out["sets"] if s["source"] == "run")
    assert run_set["frac_above_limit"] == 1.0 and abs(run_set["dt_mu_max_max"] - 3.86) < 0.01
    png = (tmp_path / "dt_mu_max.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


@pytest.mark.parametrize(("name", "window", "verdict", "lag1", "jump", "dt_mu"), [
    ("legacy", (100, 150), "sampled-data instability", -0.816, (-0.996, 1.84, 1.0), 3.861),
    ("truth", (100, 150), "sampled-data instability", -0.814, (-0.996, 1.84, 1.0), 3.861),
    ("dt010", (50, 100), "decaying ring", 1.000, (-0.697, 0.0019, 0.2), 1.287),
    ("imex", (100, 150), "no ripple", 1.000, (0.949, 0.0013, 0.0), 33.48),
])
def test_the_readmes_seed_table(runs, name, window, verdict, lag1, jump, dt_mu):
    """Each column of the README's seed table, measured over its window."""
    d = diagnose(runs[name].run_dir, window=window)
    assert d.verdict == verdict, d.reason
    top = d.directions[0]
    # measured values: the worst of the four columns (the README rounds to 3 digits)
    within(f"{name}: signal lag-1", abs(d.data.dominant_lag1 - lag1), 0.01, measured=2.2e-4)
    within(f"{name}: jump direction 0 lag-1", abs(top.lag1 - jump[0]), 0.01, measured=4.8e-4)
    within(f"{name}: jump amplitude, relative", abs(top.amplitude / jump[1] - 1), 0.05, measured=3.2e-2)
    within(f"{name}: jump persistence", abs(top.persistence - jump[2]), 0.15, measured=0.0)
    within(f"{name}: dt mu_max", abs(d.theory.dt_mu_max - dt_mu), 0.01, measured=2.1e-3)


def test_noise_channels_do_not_read_as_a_ripple(tmp_path):
    """Navigation and force noise make the jumps rough (differenced noise reads lag-1 about
    -0.5) but not a ripple: measured largest jump direction lag-1 -0.39 at 0.30 of the signal's
    RMS, persistence 0.0 (150 s run); here 60 s."""
    noisy = ["uncertainty.enabled=true", "uncertainty.state_position_std=0.001",
             "uncertainty.state_velocity_std=0.001", "uncertainty.force_std=0.01",
             "inspection.enabled=false", "metrics.window_start=20"]
    res = breve.run(SPECS / "inspection.yaml", out=tmp_path / "noisy", overrides=short(60) + noisy + ["controller.gains=spec"])
    d = diagnose(res.run_dir, window=(30, 60))
    assert d.verdict == "no ripple", d.reason
    assert not d.ripples
    top = d.directions[0]
    assert top.lag1 > RIPPLE_LAG1 and top.persistence < RIPPLE_PERSISTENCE, top
    assert top.amplitude > RIPPLE_AMPLITUDE  # the noise is large: only alternation and persistence reject it


# -- 3. the loop's rules on synthetic evidence -------------------------------------------------------

def _loop_evidence(z: complex, variants: dict | None = None, share: float = 0.0):
    """A LoopEvidence whose worst operating point has the multiplier ``z`` (dt 0.03, bus attitude)
    and whose variants have the given radii."""
    from breve.diagnostics.true_loop import LoopEvidence, LoopReading, Multiplier, Variant

    m = Multiplier(complex(z), 0.03, "bus attitude", {"bus attitude": 1.0})
    rd = LoopReading(10, 0.3, abs(z), m, None, None)
    vs = {name: Variant(name, (), name, r, Multiplier(complex(r), 0.03, "bus attitude", {"bus attitude": 1.0}))
          for name, r in (variants or {}).items()}
    first = None if share == 0.0 else {"flag": "bus_torque_saturated", "what": "the reaction wheels", "step": 3,
                                       "t": 0.09}
    return LoopEvidence([rd], rd, {"share": share, "by": {}, "first": first}, vs, "damping", None, None, None)


def test_the_loop_calls_a_plant_artefact_only_when_the_plant_step_alone_removes_it():
    """classify_loop's known answers: a growing multiplier that half the plant step makes stable
    while half the control period does not is the plant's; the same growth removed by half the
    period is the controller's; a growth the log does not show is said to disagree with it, with
    the saturation named as why."""
    from breve.diagnostics.diagnose import classify_loop

    dt = 1.3 * DT_STAR
    alternating = jump_directions(_saturated_sampled_damping(dt) + _slow_motion(N))
    smooth = jump_directions(_slow_motion(N))
    kw = dict(explicit=True, status="complete", divergence=None, old=("no ripple", "(law)"))
    kind, reason = classify_loop(_loop_evidence(-1.3, {"half_plant_step": 0.8, "half_period": 1.3}),
                                 alternating, -0.9, **kw)
    assert kind == "plant integration artefact" and "0.8 with the plant step halved" in reason, reason
    kind, reason = classify_loop(_loop_evidence(-1.3, {"half_plant_step": 1.3, "half_period": 0.8}),
                                 alternating, -0.9, **kw)
    assert kind == "sampled-data instability" and "period-2 growing 1.3x per period" in reason, reason
    assert "the log alternates" in reason and "disagree" not in reason
    kind, reason = classify_loop(_loop_evidence(-1.3, {"half_plant_step": 1.3, "half_period": 0.8}, share=0.6),
                                 smooth, 0.99, **kw)
    assert kind == "sampled-data instability" and "the log and the map disagree" in reason, reason
    assert "the limits hold a cycle the linear map does not see" in reason and "60%" in reason
    kind, reason = classify_loop(_loop_evidence(-1.3, {"half_plant_step": 1.3, "half_period": 0.8}),
                                 smooth, 0.99, **kw, noisy=True)
    assert "the noise channels (uncertainty.*) drive the log" in reason, reason
    # stable, no ring, a smooth log: no ripple, the law's reading kept beside the loop's
    kind, reason = classify_loop(_loop_evidence(0.99), smooth, 0.99, **kw)
    assert kind == "no ripple" and reason.startswith("(law)") and "stable" in reason
