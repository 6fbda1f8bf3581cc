"""Start-up times: how long the command line and the library take before they do any work.

Each figure is the median of ``--repeats`` fresh processes, measured from just before the process
is launched (wall time, so the interpreter's own start is in it), with the bare interpreter's
start (``python -c pass``) as the floor of the same run:

- ``breve --help``;
- ``import breve``, ``import breve.api``;
- ``breve run`` to its first control period: the reference mission (``specs/inspection.yaml``)
  launched through :func:`breve.api.run`, stopped at the first period (the figure is the time at
  which ``Mission.step`` is first entered: imports, the kernels' cache load, spec, robot, target,
  guidance tables, keep-out and coverage set-up, the run directory).

Run on a warm install (the kernels compiled: ``python -m breve.kernels``); the first compile is
``bench/compile_cost.py``'s.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import environment, write_result

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent

#: Launched with the wall time of the launch in BREVE_BENCH_T0; prints the seconds from it to the
#: first control period, then stops the process (nothing after the first period is wanted).
_FIRST_STEP = r"""
import os, sys, time
t0 = float(os.environ["BREVE_BENCH_T0"])
import breve.sim.loop as loop
step = loop.Mission.step
def first(self, *a, **k):
    print(f"{time.time() - t0:.6f}", flush=True)
    os._exit(0)
loop.Mission.step = first
import breve.api
breve.api.run(sys.argv[1], sys.argv[2])
"""


def _timed(cmd: list[str], repeats: int, env: dict | None = None) -> float:
    """Median wall time [s] of running ``cmd`` to its end."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def _first_step(spec: Path, repeats: int) -> float:
    """Median time [s] from launch to the first control period of ``spec``'s mission."""
    out = []
    for i in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ, BREVE_BENCH_T0=repr(time.time()))
            res = subprocess.run([sys.executable, "-c", _FIRST_STEP, str(spec), str(Path(tmp) / "run")], check=True,
                                 capture_output=True, text=True, env=env)
            out.append(float(res.stdout.strip().splitlines()[-1]))
    return statistics.median(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--spec", default=str(ROOT / "specs" / "inspection.yaml"))
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "startup.json"))
    args = ap.parse_args(argv)
    py = sys.executable
    floor = _timed([py, "-c", "pass"], args.repeats)
    rows = {
        "python -c pass": floor,
        "breve --help": _timed([str(BIN / "breve"), "--help"], args.repeats),
        "import breve": _timed([py, "-c", "import breve"], args.repeats),
        "import breve.api": _timed([py, "-c", "import breve.api"], args.repeats),
        "breve run to its first period": _first_step(Path(args.spec), args.repeats),
    }
    print(f"start-up, median of {args.repeats} fresh processes (wall, from launch)")
    for name, t in rows.items():
        print(f"  {name:32s} {t:7.3f} s   ({t / floor:5.1f}x the bare interpreter)")
    import numba

    write_result({"environment": environment(numba=numba.__version__), "repeats": args.repeats,
                  "seconds": rows}, Path(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
