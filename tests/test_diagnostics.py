"""The ripple doctor: known answers on a synthetic linear system, then the shipped specs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SPECS
from tolerance import within

from breve.cli import main
from breve.diagnostics import (
    causal_step,
    classify,
    diagnose,
    direction_evidence,
    lag1,
    parse_window,
    theory_from_matrices,
)
from breve.diagnostics.diagnose import DiagnosisError
from breve.integrators import ReducedDynamics, get_integrator


def _spd(rng, n, cond):
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q @ np.diag(np.geomspace(1.0, cond, n)) @ Q.T


def _linear_run(M, D, dt, integrator, steps=400, seed=0):
    """(n, nb) velocity history of e' = -M^-1 D e stepped by ``integrator`` from a random start."""
    rng = np.random.default_rng(seed)
    stepper = get_integrator(integrator)
    nb = M.shape[0]
    v, out = rng.standard_normal(nb), []
    for _ in range(steps):
        v = stepper.step(ReducedDynamics(M=M, D=D, f_explicit=np.zeros(nb), v=v, v_des=np.zeros(nb)), dt)
        out.append(v)
    return np.array(out)


def test_synthetic_system_gives_dt_star_exactly_and_the_right_verdict_each_side():
    rng = np.random.default_rng(3)
    nb = 9
    M, D = _spd(rng, nb, 1e3), _spd(rng, nb, 10.0)
    mu_max = float(np.max(np.linalg.eigvals(np.linalg.solve(M, D)).real))
    K_lin = 1e-4 * M  # a weak stiffness, so the position modes sit just inside the unit circle
    th = theory_from_matrices(M, D, K_lin, dt=1.0, integrator="explicit_euler")
    within("dt* vs 2 / mu_max", abs(th.critical_dt - 2.0 / mu_max) * mu_max, 1e-12, measured=5.0e-15)
    dt_star = th.critical_dt
    for factor, expected in ((1.3, "discretisation artefact"), (0.7, "no ripple")):
        dt = factor * dt_star
        X = _linear_run(M, D, dt, "explicit_euler")
        # A pure linear decay: normalise so the growing/decaying envelope does not dominate.
        X = X / np.linalg.norm(X, axis=1, keepdims=True)
        ev = direction_evidence(X)
        theory = theory_from_matrices(M, D, K_lin, dt, "explicit_euler")
        verdict, reason = classify(ev.dominant_lag1, theory, implicit=False, integrator="explicit_euler")
        assert verdict == expected, (factor, ev.dominant_lag1, reason)
        if factor > 1:
            within("map eigenvalue vs 1 - dt mu_max", abs(theory.map_run.value - (1 - dt * mu_max)), 1e-3, measured=4.6e-5)
            assert ev.dominant_lag1 < -0.99
    # Same step above dt* under imex_euler: no ripple (rho = 1 / (1 + dt mu) in (0, 1)).
    dt = 1.3 * dt_star
    ev = direction_evidence(_linear_run(M, D, dt, "imex_euler"))
    theory = theory_from_matrices(M, D, K_lin, dt, "imex_euler")
    assert classify(ev.dominant_lag1, theory, implicit=True, integrator="imex_euler")[0] == "no ripple"
    assert abs(theory.map_run.value) < 1


def test_lag1_reads_minus_one_on_a_growing_period2():
    x = (-2.84) ** np.arange(30)
    within("lag-1 + 1 of a growing period-2", lag1(x) + 1, 1e-12, measured=0.0)
    within("lag-1 - 1 of a smooth ramp", 1 - lag1(np.linspace(0, 1, 50)), 1e-12, measured=0.0)


def test_causal_step_and_window_parsing():
    assert causal_step(0.01554) == 0.01  # the seed's choice for dt* = 0.0156
    assert causal_step(1.0) == 0.025
    assert parse_window("100:150") == (100.0, 150.0) and parse_window(":50") == (None, 50.0)
    with pytest.raises(DiagnosisError, match="T0:T1"):
        parse_window("100-150")


def test_legacy_run_is_a_discretisation_artefact(runs):
    d = diagnose(runs["legacy"].run_dir, window=(100, 150))
    assert d.verdict == "discretisation artefact", d.reason
    assert d.data.dominant_lag1 < -0.5  # measured -0.815 on the satellite run (seed -0.92)
    assert d.theory.dt_mu_max > 2  # measured 3.861 (seed 3.84)
    assert d.theory.map_run.is_real and d.theory.map_run.value.real < -1  # measured -2.883 (seed -2.81)
    assert d.mode_alignment > 0.8  # measured 1.000 (seed 0.92)
    within("dt* [s] vs 2 / 128.7", abs(d.theory.critical_dt - 2 / 128.7), 1e-4, measured=6.4e-7)
    within("provenance |s_min_G rebuilt - logged|", d.provenance["max_abs_diff_s_min_G"], 1e-12, measured=0.0)
    # The ripple sits in a well-conditioned direction of Gamma, not its near-null one (seed: 0.77).
    assert d.gamma_direction["singular_value"] > 0.3  # measured 0.765
    # The default window (the later half of the scored window) reaches the same verdict.
    assert diagnose(runs["legacy"].run_dir).verdict == "discretisation artefact"


def test_imex_and_small_step_runs_read_no_ripple(runs):
    for name, window in (("imex", (100, 150)), ("dt010", (50, 100))):
        d = diagnose(runs[name].run_dir, window=window)
        assert d.verdict == "no ripple", (name, d.reason)
        assert d.data.dominant_lag1 > 0.9  # measured +1.000
        within(f"{name} provenance", d.provenance["max_abs_diff_s_min_G"], 1e-12, measured=0.0)


def test_omega_b_signal_and_json_form(runs, capsys):
    d = diagnose(runs["legacy"].run_dir, window=(100, 150), signal="omega_b")
    assert d.verdict == "discretisation artefact" and len(d.data.dominant_direction) == 3
    capsys.readouterr()
    assert main(["diagnose", str(runs["legacy"].run_dir), "--window", "100:150", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"run_dir", "signal", "integrator", "dt", "window", "data", "theory", "mode_alignment",
                        "jump", "provenance", "verdict"}
    assert out["verdict"]["kind"] == "discretisation artefact"
    assert out["theory"]["map"]["real"] is True and out["theory"]["map"]["re"] < -1
    assert main(["diagnose", str(runs["legacy"].run_dir), "--signal", "tau"]) == 2


def test_causal_rerun_flips_lag1(runs, tmp_path, capsys):
    from breve.diagnostics import causal

    res = causal(runs["legacy"].run_dir, window=(100, 150), out=tmp_path / "causal")
    assert res.dt_below == 0.01 and res.flipped
    assert res.below.data.dominant_lag1 > 0.9 and res.imex.data.dominant_lag1 > 0.9
    assert res.below.theory.dt_mu_max < 2 < res.original.theory.dt_mu_max
    # Reruns are reused, not redone, by a second call (same directories, same numbers).
    again = causal(runs["legacy"].run_dir, window=(100, 150), out=tmp_path / "causal")
    assert again.below.data.dominant_lag1 == res.below.data.dominant_lag1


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
    ref = sm.sample_configurations(load_spec(SPECS / "inspection.yaml"), n=60, seed=1)
    assert ref.critical_dt.min() < 0.2 * conf.critical_dt.min()
    capsys.readouterr()  # drop anything printed so far (RELTOL_SCALE=0 prints residuals)
    assert main(["stability", str(runs["legacy"].run_dir), "--samples", "30", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    run_set = next(s for s in out["sets"] if s["source"] == "run")
    assert run_set["frac_above_2"] == 1.0 and abs(run_set["dt_mu_max_max"] - 3.86) < 0.01
    png = (tmp_path / "dt_mu_max.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
