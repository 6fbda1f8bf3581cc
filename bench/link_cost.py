"""Benchmark: what one compiled caller of the step's kernels costs to compile, and whether it caches.

    python bench/link_cost.py [--out bench/results/link_cost.json]

The measurement behind compiling a whole control period as one call. Numba links every kernel a compiled function calls into the caller's LLVM module and optimises
and generates the whole module again, at the caller's process's level (``NUMBA_OPT``). This
flies the reference mission 50 periods, takes one real call's arguments of the controller's
period (``breve.control._kernel.controller_period``) and of the pulsed plant
(``breve.hardware._pulses.pulsed_period``), and in a child process per level compiles a caller
that makes that call in a loop, two ways:

* ``global``: the kernel called by name, as any kernel calls another;
* ``linked``: through an intrinsic that emits the call to the kernel's compiled code, so that the
  caller's IR holds no Python object for the kernel.

Printed per level and way: the caller's compile time [s] (the callees load from the installed
cache), whether Numba could cache it (a caller whose IR keeps a pointer to a Python object,
"dynamic globals", is never cached: at -O0 the unused load of the called dispatcher survives),
and the time a call [us] inside the caller's own loop, of the caller called once from Python, and
of the kernel alone from Python.

Measured here (2-core AMD EPYC, loaded hours), what it says of one compiled call per period:

* -O0 links the controller's period in 0.65-0.96 s and the pulsed plant in 0.27-0.37 s, against
  3.1-5.7 s and 1.1-1.7 s at -O1 to -O3; inside its loop the linked code runs as fast as the
  kernels' own (17.4 against 16.6-17.7 us). Only the ``linked`` caller caches at -O0.
* But the caller's Python wrapper (unboxing its arguments, boxing its results) is compiled at the
  caller's level too: at -O0 a call from Python costs 3.6-4.7 us more than the kernel's own
  for the controller's 32 arguments (0.4-0.9 at -O1 to -O3). A caller of the controller's period
  and the allocation (61 arguments, 20 results; tried and not kept) took 81.7 us a call against
  66.7 for the two kernels called from Python; at -O1 and -O2 (its process 8.5-9.2 s, 4.9 at -O0) 41.5
  against 41.5, the same: the boundary is paid per argument and result crossing it, not per call.

So chaining kernels with the same arguments saves nothing; a compiled period pays only where what
crosses into Python shrinks: the state kept in arrays the compiled side owns, the logged signals
written into the run log's own buffers, a handful of arguments (which also keeps an -O0 wrapper
cheap).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

from _common import captured_kernel_args, write_result  # bench/ is on sys.path when run as a script

SPEC = Path(__file__).resolve().parents[1] / "specs" / "inspection.yaml"
KERNELS = ("controller_period", "pulsed_period")
LEVELS = ("0", "1", "2", "3")

_CHILD = r'''
import json, pickle, sys, time, warnings
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.core.typing import signature
from numba.extending import intrinsic
from breve.control._kernel import controller_period
from breve.hardware._pulses import pulsed_period

def linked(dispatcher):
    fnty = types.Dispatcher(dispatcher)

    @intrinsic
    def call(typingctx, args):
        inner = typingctx.resolve_function_type(fnty, tuple(args.types), {})

        def codegen(context, builder, sig, llargs):
            values = cgutils.unpack_tuple(builder, llargs[0], len(args.types))
            return context.get_function(fnty, inner)(builder, values)

        return signature(inner.return_type, args), codegen

    return call

kernels = {"controller_period": controller_period, "pulsed_period": pulsed_period}
args = pickle.load(open(sys.argv[1], "rb"))
rows = {}
for name, f in kernels.items():
    via = linked(f)

    @njit
    def by_global(n, a):
        for _ in range(n):
            out = f(*a)
        return out

    @njit
    def by_link(n, a):
        for _ in range(n):
            out = via(a)
        return out

    for way, caller in (("global", by_global), ("linked", by_link)):
        t0 = time.perf_counter()
        caller(1, args[name])
        compile_s = time.perf_counter() - t0
        library = next(iter(caller.overloads.values())).library
        best, best_once, best_py = float("inf"), float("inf"), float("inf")
        for _ in range(5):
            t0 = time.perf_counter(); caller(300, args[name]); best = min(best, (time.perf_counter() - t0) / 300)
            t0 = time.perf_counter()
            for _ in range(300):
                caller(1, args[name])
            best_once = min(best_once, (time.perf_counter() - t0) / 300)
            t0 = time.perf_counter()
            for _ in range(300):
                f(*args[name])
            best_py = min(best_py, (time.perf_counter() - t0) / 300)
        rows[f"{name} {way}"] = {"compile_s": round(compile_s, 2), "cacheable": not library.has_dynamic_globals,
                                 "caller_us": round(best * 1e6, 2), "caller_once_us": round(best_once * 1e6, 2),
                                 "from_python_us": round(best_py * 1e6, 2)}
print(json.dumps(rows))
'''


def capture(path: Path) -> None:
    """One real call's arguments of each of :data:`KERNELS`, pickled to ``path``."""
    from breve.control import _kernel as control
    from breve.hardware import _pulses as pulses

    captured = captured_kernel_args(SPEC, ((control, "controller_period"), (pulses, "pulsed_period")), warm=50,
                                    steps=5)
    path.write_bytes(pickle.dumps(captured))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "link_cost.json")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    result = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "args.pkl"
        capture(path)
        for level in LEVELS:
            env = {**os.environ, "NUMBA_OPT": level}
            child = subprocess.run([sys.executable, "-c", _CHILD, str(path)], env=env, capture_output=True, text=True,
                                   check=True)
            result[f"O{level}"] = json.loads(child.stdout.strip().splitlines()[-1])
    print(f"{'level':<6}{'caller':<28}{'compile [s]':>12}{'cacheable':>11}{'in its loop':>13}{'called once':>13}"
          f"{'kernel alone':>14}  [us a call; the last two from Python]")
    for level, rows in result.items():
        for name, r in rows.items():
            print(f"{level:<6}{name:<28}{r['compile_s']:>12.2f}{str(r['cacheable']):>11}{r['caller_us']:>13.1f}"
                  f"{r['caller_once_us']:>13.1f}{r['from_python_us']:>14.1f}")
    write_result(result, args.out)


if __name__ == "__main__":
    main()
