"""Shared pieces of the benchmarks: a median timer, the environment record, the JSON writer."""

from __future__ import annotations

import json
import platform
import statistics
import time
from pathlib import Path


def median_ns(fn, repeats: int, warmup: int = 200) -> float:
    """Median wall time of ``fn()`` [ns] over ``repeats`` calls, after ``warmup`` untimed calls
    (the median is robust to the noise of a shared machine)."""
    for _ in range(min(warmup, repeats)):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        fn()
        samples.append(time.perf_counter_ns() - t0)
    return float(statistics.median(samples))


def environment(**versions: str) -> dict:
    """Python, NumPy and machine, plus the caller's package versions."""
    import numpy as np

    return {"python": platform.python_version(), "numpy": np.__version__, **versions,
            "machine": platform.machine()}


def write_result(result: dict, out: Path) -> None:
    """Write ``result`` as JSON to ``out`` (creating its folder) and say where."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
