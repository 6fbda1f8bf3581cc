"""The scan-vs-inward scenario is runnable documentation: run it and check the README's numbers."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "scan_vs_inward.py"


def _module():
    spec = importlib.util.spec_from_file_location("scan_vs_inward", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_scan_vs_inward_defaults_under_runs():
    out = _module().default_out_dir()
    assert out.parts[:2] == ("runs", "scan_vs_inward") and len(out.parts) == 3


@pytest.mark.slow
def test_scan_vs_inward_scenario(tmp_path):
    """Four full missions (~2 min on 2 cores). The inward aim's t99 on the reference helix is the
    constant test_scan.py divides by; on that helix the scan aim gains only 0.02 of it (the path
    decides when the bus's underside comes into sight); on the 3-turn helix the inward aim fails
    the coverage gate and the scan aim passes it (every gate, on the reference bus hardware) at
    0.63 of the time."""
    module = _module()
    rows = {r["label"]: r for r in module.run(tmp_path)}
    inward5, scan5, inward3, scan3 = (rows[c[0]] for c in module.CASES)
    assert abs(inward5["t99"] - 387.3) <= 1.0                        # measured 387.3 s
    assert abs(scan5["t99"] / inward5["t99"] - 0.981) <= 0.03        # measured 380.1 s, 0.981
    assert inward3["t99"] is None and not inward3["passed"]          # measured final 0.9854
    assert scan3["t99"] / inward5["t99"] <= 0.75 and scan3["passed"]  # measured 245.7 s, 0.634
    assert all(r["keep_out_min"] > 0.3 for r in rows.values())      # measured 0.689-0.712 m
    assert (tmp_path / "coverage_vs_time.png").exists() is False     # run() draws nothing
    module.figure(list(rows.values()), tmp_path / "coverage_vs_time.png")
    assert (tmp_path / "coverage_vs_time.png").stat().st_size > 10_000
