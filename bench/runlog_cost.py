"""Benchmark: amortized cost of one run-log append (30 signals, segment publication included).

    python bench/runlog_cost.py [--out bench/results/runlog_cost.json]

The records are the run-log tests' own (``tests/_runlog_writer_child.record_at``: 30 signals of
1 to 13 components). Prints the best of three 5000-step runs [us per step].
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from breve.runlog import RunWriter
from _common import environment, write_result  # bench/ is on sys.path when run as a script

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _runlog_writer_child import record_at  # noqa: E402


def run(steps: int = 5000) -> dict:
    records = [record_at(k) for k in range(500)]
    best = np.inf
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(3):
            with RunWriter(Path(tmp) / f"run{rep}", {"name": "bench"}, {}, segment_steps=500) as w:
                t0 = time.perf_counter()
                for k in range(steps):
                    w.append(records[k % 500])
                best = min(best, (time.perf_counter() - t0) / steps)
    return {"append_us_per_step": round(best * 1e6, 2), "signals": len(records[0]), "steps": steps,
            "environment": environment()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "runlog_cost.json")
    args = parser.parse_args()
    result = run()
    print(f"run-log append: {result['append_us_per_step']:.1f} us per step ({result['signals']} signals, "
          "segment 500, publication included, best of 3)")
    write_result(result, args.out)


if __name__ == "__main__":
    main()
