"""Child process of the R10 (docs/reliability.md) SIGKILL test: writes a long run of exactly known values.

Usage::

    python _runlog_writer_child.py RUN_DIR PROGRESS_FILE N_STEPS SEGMENT_STEPS SLEEP_S

Progress goes to PROGRESS_FILE, one line per event, written with unbuffered ``os.write`` so it
survives a SIGKILL: ``0`` once the run directory is open, then ``k`` after the k-th append
returned. The parent may therefore count on at least ``k`` appended steps after reading ``k``.
The values (:func:`record_at`) are exact binary fractions, so the parent can compare bit for bit.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

N_FLOAT = 28
SIZES = [1 + j % 13 for j in range(N_FLOAT)]          # 1..13 components; size 1 is a scalar
FLOAT_NAMES = [f"sig{j:02d}" for j in range(N_FLOAT)]
# k + j/64 + c/4096 is exact in float64 for k < 2**40.
_BASE = [j / 64 + np.arange(n) / 4096 for j, n in enumerate(SIZES)]
SIGNAL_NAMES = [*FLOAT_NAMES, "k", "even"]             # 30 signals


def record_at(k: int) -> dict:
    """Record of step ``k``: 28 float signals, an int64 and a bool."""
    rec = {name: (float(k + base[0]) if n == 1 else k + base)
           for name, base, n in zip(FLOAT_NAMES, _BASE, SIZES)}
    rec["k"] = k
    rec["even"] = k % 2 == 0
    return rec


def expected(name: str, steps: np.ndarray) -> np.ndarray:
    """``(len(steps), *shape)`` values of signal ``name`` at ``steps``."""
    steps = np.asarray(steps, dtype=np.int64)
    if name == "k":
        return steps.copy()
    if name == "even":
        return steps % 2 == 0
    j = FLOAT_NAMES.index(name)
    values = steps[:, None] + _BASE[j][None, :]
    return values[:, 0] if SIZES[j] == 1 else values


def main(argv: list[str]) -> int:
    from breve.runlog import RunWriter

    run_dir, progress, n_steps, segment_steps, sleep_s = argv
    n_steps, segment_steps, sleep_s = int(n_steps), int(segment_steps), float(sleep_s)
    fd = os.open(progress, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    spec = {"child": "sigkill", "n_steps": n_steps}
    with RunWriter(Path(run_dir), spec, {"seed": 0, "dt": 0.03}, segment_steps=segment_steps) as writer:
        os.write(fd, b"0\n")
        for k in range(n_steps):
            writer.append(record_at(k))
            os.write(fd, b"%d\n" % (k + 1))
            if sleep_s:
                time.sleep(sleep_s)
    os.close(fd)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
