"""Bit-identity of the run logs across a change: the sha256 of every logged signal of eight short runs
that between them reach every part that carries state (the bus hardware with pulses and wheels,
with and without a one-period delay, navigation and actuation noise, the scan aim, the seed's
reduced plant, a one-period delay on the idealised bus, MuJoCo with the hardware's rotors, a
redundant arm).

    .venv/bin/python bench/log_hashes.py OUT              # runs under OUT/, hashes to OUT.json
    .venv/bin/python bench/log_hashes.py --compare A.json B.json

Run it before and after a refactor (a ``git worktree`` of the old commit with ``PYTHONPATH`` set to
its ``src``) and compare: every case must read ``identical``. Bit-identity is a promise about one
machine and one set of package versions; across machines compare with a tolerance instead.
About 1 minute here (plus the kernels' compile on a fresh cache).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
D = ["simulation.termination=duration"]
NOISE = ["uncertainty.enabled=true", "uncertainty.camera_position_std=0.001", "uncertainty.camera_angle_std=0.001",
         "uncertainty.state_position_std=0.001", "uncertainty.state_velocity_std=0.0005", "uncertainty.force_std=0.01"]
CASES = {
    "hardware": ("inspection.yaml", ["simulation.duration=60", *D]),
    "ideal_noise": ("inspection_ideal.yaml", ["simulation.duration=40", *D, *NOISE]),
    "scan": ("inspection_scan.yaml", ["simulation.duration=60", *D]),
    "reduced": ("legacy_explicit.yaml", ["simulation.duration=20", *D]),
    "delay": ("inspection_ideal.yaml", ["simulation.duration=20", *D, "controller.delay=1"]),
    "hardware_delay": ("inspection.yaml", ["simulation.duration=20", *D, "controller.delay=1"]),
    "mujoco_hw": ("inspection.yaml", ["simulation.duration=20", *D, "plant.backend=mujoco"]),
    "ur3_7": ("inspection_ideal.yaml", ["simulation.duration=30", *D, "robot.model=ur3_7_box"]),
}


def hashes(out: Path, names: list[str]) -> dict:
    """Run each case into ``out/<name>``; ``{name: {"status", "n", "signals": {signal: sha256[:16]}}}``."""
    import breve
    from breve.runlog import open_run

    result = {}
    for name in names:
        spec, overrides = CASES[name]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run = breve.run(ROOT / "specs" / spec, out=out / name, overrides=overrides)
        reader = open_run(run.run_dir)
        signals = {s: hashlib.sha256(np.ascontiguousarray(reader.signal(s)).tobytes()).hexdigest()[:16]
                   for s in reader.signals()}
        result[name] = {"status": run.status, "n": reader.n_steps, "signals": signals}
        whole = hashlib.sha256(json.dumps(signals, sort_keys=True).encode()).hexdigest()[:16]
        print(f"{name:12s} {run.status:9s} {reader.n_steps:5d} steps  {whole}", flush=True)
    return result


def compare(a: dict, b: dict) -> bool:
    """Print one line per case: ``identical`` or the signals that differ; True when all are identical."""
    same = True
    for name in sorted(set(a) | set(b)):
        if name not in a or name not in b:
            print(f"{name:12s} only in {'the first' if name in a else 'the second'}")
            same = False
            continue
        sa, sb = a[name]["signals"], b[name]["signals"]
        differ = sorted(s for s in set(sa) | set(sb) if sa.get(s) != sb.get(s))
        print(f"{name:12s} " + ("identical" if not differ else "differ: " + ", ".join(differ)))
        same &= not differ
    return same


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", help="folder for the runs (the hashes go to <out>.json)")
    ap.add_argument("--compare", nargs=2, metavar=("A.json", "B.json"))
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    args = ap.parse_args(argv)
    if args.compare:
        a, b = (json.loads(Path(p).read_text()) for p in args.compare)
        return 0 if compare(a, b) else 1
    if not args.out:
        ap.error("give OUT, or --compare A.json B.json")
    out = Path(args.out)
    result = hashes(out, args.cases)
    Path(f"{out}.json").write_text(json.dumps(result, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
