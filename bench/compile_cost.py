"""The kernels' first compile: where its time goes, and the warm-up's wall time serial and parallel.

Three measurements, each against an empty Numba cache of its own (``NUMBA_CACHE_DIR`` in a
temporary folder, so the package's own cache is neither read nor touched):

1. per function: one process warms every kernel (:func:`breve.kernels.warm_up`) while Numba's
   event API (``numba.core.event``, the ``numba:compile`` events) records each compilation's
   start and end; a function's *exclusive* time is its compilations' time less the nested
   compilations of its callees (Numba compiles a callee inside its caller's compilation);
2. ``python -m breve.kernels --serial``: the warm-up in one process, wall time;
3. ``python -m breve.kernels``: the warm-up as ``make`` runs it (one process per kernel group
   where there are two cores), wall time.

Prints the table and the walls; writes ``bench/results/compile_cost.json``. Takes about four
minutes here.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import environment, write_result

ROOT = Path(__file__).resolve().parent.parent

#: Run in a fresh process: the warm-up with the compile events recorded; prints JSON.
_PROBE = r"""
import json, sys, time
from numba.core import event

records = []


class _Listener(event.Listener):
    def on_start(self, ev):
        records.append((time.perf_counter(), True, ev))

    def on_end(self, ev):
        records.append((time.perf_counter(), False, ev))


event.register("numba:compile", _Listener())
import breve.kernels

t0 = time.perf_counter()
breve.kernels.warm_up()
wall = time.perf_counter() - t0
stack, exclusive, count = [], {}, {}
for t, starting, ev in records:
    d = ev.data.get("dispatcher")
    name = f"{d.py_func.__module__}.{d.py_func.__name__}" if d is not None else "?"
    if starting:
        stack.append([name, t, 0.0])
        continue
    name, t_start, nested = stack.pop()
    took = t - t_start
    exclusive[name] = exclusive.get(name, 0.0) + took - nested
    count[name] = count.get(name, 0) + 1
    if stack:
        stack[-1][2] += took
print(json.dumps({"wall": wall, "exclusive": exclusive, "count": count}))
"""


def _fresh_env(tmp: str, name: str) -> dict:
    return dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / name))


def _wall(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--top", type=int, default=20, help="rows of the per-function table")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "compile_cost.json"))
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        probe = subprocess.run([sys.executable, "-c", _PROBE], check=True, capture_output=True, text=True,
                               env=_fresh_env(tmp, "probe"))
        rec = json.loads(probe.stdout.strip().splitlines()[-1])
        serial = _wall([sys.executable, "-m", "breve.kernels", "--serial"], _fresh_env(tmp, "serial"))
        parallel = _wall([sys.executable, "-m", "breve.kernels"], _fresh_env(tmp, "parallel"))
    excl, count = rec["exclusive"], rec["count"]
    total = sum(excl.values())
    ours = {k: v for k, v in excl.items() if k.startswith("breve.")}
    print(f"first compile, empty cache: {len(excl)} functions, {sum(count.values())} compilations, "
          f"{total:.1f} s of compiling in a {rec['wall']:.1f} s warm-up ({sum(ours.values()):.1f} s in breve's "
          f"{len(ours)} functions, the rest Numba's own implementations of NumPy and builtins)")
    print(f"  {'exclusive [s]':>13s}  {'share':>6s}  compilations  function")
    for name in sorted(excl, key=lambda n: -excl[n])[:args.top]:
        print(f"  {excl[name]:13.2f}  {100 * excl[name] / total:5.1f}%  {count[name]:12d}  {name}")
    print(f"warm-up wall: serial {serial:.1f} s, as make runs it {parallel:.1f} s ({serial / parallel:.2f}x)")
    import numba

    write_result({"environment": environment(numba=numba.__version__), "probe_wall_s": rec["wall"],
                  "compile_s": total, "exclusive_s": excl, "compilations": count, "serial_wall_s": serial,
                  "parallel_wall_s": parallel, "cores": len(os.sched_getaffinity(0))}, Path(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
