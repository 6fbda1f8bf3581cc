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
