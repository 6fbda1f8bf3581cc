"""Scenario: the seed note's period-2 ripple, reproduced and diagnosed on the reference robot.

The seed note is summarised in docs/seed_diagnosis.md.

The legacy forward-Euler step at dt = 0.03 s puts the bus damping mode (mu = D_b / I_bus =
128.7 1/s) past explicit Euler's limit dt* = 2 / mu_max = 0.0155 s: the bus rate rings at the
Nyquist frequency in a limit cycle the reaction-wheel limit bounds. The causal test reruns the
same spec in the experiments that separate the causes: below dt* and with implicit damping the
ripple is gone (its jumps along the ripple direction fall 2000x and 8000x), and on the multibody plant (the
true robot under the held commands) it ripples just the same: a sampled-data instability of the
law at its rate, not the seed's simulation.

Run it in the project's environment (``make demo`` or ``make test`` sets up ``.venv``)::

    .venv/bin/python examples/seed_ripple.py            # ~30 s: the mission, its diagnosis, the causal reruns
    .venv/bin/python examples/seed_ripple.py --report   # also writes an HTML report of the legacy run

The runs go to ``runs/seed_ripple/<UTC time>/`` (under the spec's ``logging.out_dir``, which git
ignores) unless ``--out DIR`` says where.
"""

from __future__ import annotations

import argparse
from datetime import datetime, timezone
from pathlib import Path

import breve
from breve.console import one_line_warnings
from breve.diagnostics import causal
from breve.diagnostics.report import write_report
from breve.spec import load_spec

SPECS = Path(__file__).resolve().parents[1] / "specs"


def run(out_dir: Path, duration: float = 150.0, window: tuple[float, float] = (100.0, 150.0), report: bool = False):
    """Fly the legacy spec, diagnose it, run the causal test; returns the ``CausalResult``."""
    legacy = breve.run(SPECS / "legacy_explicit.yaml", out=out_dir / "legacy",
                       overrides=[f"simulation.duration={duration}", "simulation.termination=duration"])
    result = causal(legacy.run_dir, window=window, out=out_dir / "causal")
    if report:
        write_report(legacy.run_dir, window=window)
    return result


def default_out_dir() -> Path:
    """``<logging.out_dir>/seed_ripple/<UTC time>`` of the legacy spec: ``runs/seed_ripple/...``."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    return Path(load_spec(SPECS / "legacy_explicit.yaml").logging.out_dir) / "seed_ripple" / stamp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="where to write the runs (default: runs/seed_ripple/<UTC time>)")
    parser.add_argument("--report", action="store_true", help="write an HTML report of the legacy run")
    args = parser.parse_args()
    out = args.out or default_out_dir()
    with one_line_warnings():   # `warning: ...` lines, as breve run prints them
        res = run(out, report=args.report)
    print(res.original.render())
    rows = res.rows()
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row[:5], widths)) + "  " + row[5])
    print("conclusion:", res.conclusion, f"(runs in {out})")


if __name__ == "__main__":
    main()
