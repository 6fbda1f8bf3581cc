"""One source for each stability fact: every shipped damping law flown below and past its own limit.

The damping law owns its stability limit (``DampingLaw.stability_limit``), its multiplier
(``amplification``) and its critical period (``critical_period``); the run's monitor, ``breve
check``'s preflight, the doctor's verdict and remedies read them from it. Before, each of them
wrote the explicit law's "2" and "1 - dt mu": ten explicit substeps (limit 20) were warned of at
dt mu = 3.86 with a multiplier -2.86 (the law's is +0.008), and a two-substep run's remedies
quoted 2 / mu though the law is stable to 4 / mu.

The legacy spec on its reduced plant makes the bus mode the fastest (mu = D_b / I_bus = 128.7
1/s at every arm configuration), so ``controller.dt`` sets ``dt mu_max`` where each test wants it:
10 % below and 10 % past the law's own limit.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from conftest import SPECS

import breve
from breve.control.digital import damping_law
from breve.diagnostics import diagnose
from breve.diagnostics.signals import direction_evidence
from breve.inspection import load_target
from breve.model import load_robot
from breve.runlog import open_run
from breve.sim.loop import StabilityWarning, prepare
from breve.sim.preflight import preflight
from breve.spec import load_spec

#: The bus damping mode's rate with the legacy gains [1/s] (D_b / I_bus = 2 / 0.01554).
MU_BUS = 128.7
DURATION = 12.0

#: (controller.damping, its options' overrides): every shipped law; two substep counts, as an odd
#: N alternates past its limit and an even N grows monotonically.
LAWS = [("explicit", []), ("explicit_substeps", ["controller.damping_options.substeps=3"]),
        ("explicit_substeps", ["controller.damping_options.substeps=2"]), ("implicit", []), ("implicit_pd", [])]


def _spec(damping, options, dt):
    return load_spec(SPECS / "legacy_explicit.yaml", [
        f"controller.damping={damping}", *options, f"controller.dt={dt!r}",
        f"simulation.duration={DURATION}", "simulation.termination=duration"])


def _fly(spec, tmp_path):
    """Preflight lines, the monitor's StabilityWarnings, the run and its diagnosis."""
    robot, target = load_robot(spec.robot.model), load_target(spec.target)
    lines = [w for w in preflight(spec, prepare(spec, robot, target), robot, target) if "controller.damping" in w]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = breve.run(spec.model_dump(mode="json"), out=tmp_path / "run")
    monitor = [str(w.message) for w in caught if issubclass(w.category, StabilityWarning)]
    reader = open_run(res.run_dir)
    half = float(reader.signal("t")[-1]) / 2  # the later half (of a diverged run too)
    return lines, monitor, reader, diagnose(res.run_dir, window=(half, None))


def _cases():
    for damping, options in LAWS:
        limited = math.isfinite(damping_law(_spec(damping, options, 0.03).controller).stability_limit)
        for side in ("below", "past") if limited else ("below",):  # the implicit laws have no "past"
            yield pytest.param(damping, options, side, id=f"{damping}{''.join(o[-2:] for o in options)}-{side}")


@pytest.mark.parametrize(("damping", "options", "side"), list(_cases()))
def test_each_law_below_and_past_its_own_limit(damping, options, side, tmp_path):
    """Measured (dt, multiplier, mean per-step jump of omega_b over the later half, verdict):
    explicit 0.01399 s -0.80 7.5e-5 no ripple / 0.01709 s -1.20 4.3e-2 sampled-data instability;
    3 substeps 0.04196 s -0.51 1.9e-4 no ripple / 0.05128 s -1.73 0.11 sampled-data instability;
    2 substeps 0.02797 s +0.64 1.3e-4 no ripple / 0.03419 s +1.44 diverged at step 102, "the theory
    explains it ... monotone growth"; implicit and implicit_pd at 0.03 s (dt mu 3.86) +0.21
    1.3e-4 no ripple."""
    law = damping_law(_spec(damping, options, 0.03).controller)
    limit = law.stability_limit
    if math.isinf(limit):
        dt = 0.03  # dt mu = 3.86: the seed's crossing, stable for these laws' model
    else:
        dt = round((0.9 if side == "below" else 1.1) * limit / MU_BUS, 6)
    spec = _spec(damping, options, dt)
    lines, monitor, reader, dg = _fly(spec, tmp_path)
    th = dg.theory
    dt_mu = dt * th.mu_max
    # the theory reads the law's own facts
    within_rate = abs(th.mu_max - MU_BUS) / MU_BUS
    assert within_rate < 2e-3, th.mu_max   # measured 4e-5 (128.705 1/s)
    assert th.stability_limit == limit
    assert th.multiplier == pytest.approx(law.amplification(th.mu_max, dt), rel=1e-12)
    assert th.critical_dt == pytest.approx(limit / th.mu_max if math.isfinite(limit) else math.inf)
    rate = reader.signal("omega_b")
    t = reader.signal("t")
    late = rate[t >= t[-1] / 2]
    jump = np.linalg.norm(np.diff(late, axis=0), axis=1).mean()
    if side == "below":
        assert dt_mu < limit
        assert lines == [] and monitor == [], (lines, monitor)
        assert dg.remedies is None and dg.verdict in ("no ripple", "decaying ring"), (dg.verdict, dg.reason)
        # the bus rate settles: per-step jumps over the second half (measured 7.5e-5 to 1.9e-4 rad/s)
        assert jump < 3e-3, jump
        return
    rho = law.amplification(th.mu_max, dt)
    assert dt_mu > limit and abs(rho) > 1.0
    assert len(lines) == 1 and f"> {limit:g}, the law's limit" in lines[0] and f"multiplier {rho:+.3g}" in lines[0]
    assert len(monitor) == 1 and f"> {limit:g}" in monitor[0]
    assert f"stable below controller.dt = {law.critical_period(th.mu_max):.4g} s" in monitor[0]
    assert dg.remedies is not None
    assert dg.remedies.critical_dt == pytest.approx(limit / th.mu_max, rel=1e-12)
    alternates = direction_evidence(late).dominant_lag1 < -0.5
    if rho < -1.0:  # explicit, odd substeps: a growing period-2 that the wheels' limit holds
        assert alternates and jump > 1e-2, jump   # measured 0.043 and 0.11 rad/s a step
        assert dg.verdict in ("sampled-data instability", "diverged"), (dg.verdict, dg.reason)
    else:           # even substeps: past the limit the error grows without alternating at the period
        assert not alternates
        assert "grow monotonically (not a period-2)" in lines[0]
        if dg.verdict == "diverged":
            assert "The theory explains it" in dg.reason and "monotone growth" in dg.reason, dg.reason
