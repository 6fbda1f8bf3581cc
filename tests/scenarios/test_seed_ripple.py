"""The seed-ripple scenario is runnable documentation: run it and check its physical outcome."""

from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "seed_ripple.py"


def test_seed_ripple_scenario(tmp_path):
    spec = importlib.util.spec_from_file_location("seed_ripple", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the legacy run warns about dt * mu_max > 2, by design
        res = module.run(tmp_path)
    assert res.original.verdict == "sampled-data instability" and res.rippling
    rate, implicit, multibody = (res.experiment(n) for n in ("rate", "implicit", "multibody"))
    assert rate.overrides[0] == "controller.dt=0.01"
    assert res.original.theory.dt_mu_max > 2 > rate.diagnosis.theory.dt_mu_max  # measured 3.861 / 1.287
    # Below dt* and with implicit damping the ripple is gone; on the true robot it stays.
    assert [res.outcome(e) for e in (rate, implicit, multibody)] == ["gone", "gone", "kept"], res.rows()
    assert multibody.diagnosis.verdict == "sampled-data instability"
    assert res.conclusion.startswith("sampled-data instability of the law at its rate")
    # The README's causal table (t in [100, 150] s of 150 s runs): the ripple direction's lag-1
    # and jump RMS in each rerun, against the original's -0.996 / 0.0937.
    lead = res.original.ripples[0]
    assert lead.lag1 < -0.99 and abs(lead.jump_rms / 0.0937 - 1) < 0.02, lead  # measured -0.996, 0.0937
    assert rate.jump_rms < 2e-3 * lead.jump_rms, rate  # measured 4.7e-5 (0.0005x)
    assert implicit.jump_rms < 1e-3 * lead.jump_rms and implicit.lag1 > -0.5, implicit  # 1.2e-5, -0.110
    assert multibody.lag1 < -0.99 and abs(multibody.jump_rms / lead.jump_rms - 1) < 0.02, multibody  # -0.996, 1x
