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
    assert res.original.verdict == "discretisation artefact"
    assert res.flipped and res.dt_below == 0.01
    assert res.original.theory.dt_mu_max > 2 > res.below.theory.dt_mu_max  # measured 3.861 / 1.287
