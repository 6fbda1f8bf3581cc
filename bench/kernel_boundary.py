"""Benchmark: what each compiled kernel of the mission step costs at its Python boundary.

    python bench/kernel_boundary.py [--spec specs/inspection.yaml] [--out bench/results/kernel_boundary.json]

Flies the reference mission 300 periods, takes the arguments of one real call of each kernel the
step calls (the dynamics' algebra, the guidance, the controller's period, the allocation, the
pulsed plant, the bus plant's record), then times, in this process and alternately, the same
call made from Python and made 300 times from a compiled loop (Numba calling the kernel
directly). The difference is the boundary: typing and unboxing the arguments, boxing the
results, the dispatch. Each figure is the best of 7 rounds of 300 calls [us].

Also printed: a kernel returning one array against none (what boxing one array costs here), and
the mission's count of boxed arrays a period (Numba fetches each array's Python type through
``numba.core.serialize._numba_unpickle``, a Python-level call, once per array it boxes).

What the figures are for: where "one compiled call per period" would save, and how much. The
kernels' own work is the compiled loop's figure; everything above it is the price of calling
from Python.

The compiled loop re-optimises the kernel it calls at its own process's LLVM level (Numba links
the callee's IR into its caller), so each kernel is timed in a process at its warm-up group's
level (``breve.kernels.GROUP_OPT``: the controller's half at -O2, the plants' at -O3); otherwise
the loop would fly other code than the cached kernel Python calls.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from numba import njit

from _common import captured_kernel_args, write_result  # bench/ is on sys.path when run as a script
from breve.kernels import _group_env

SPEC = Path(__file__).resolve().parents[1] / "specs" / "inspection.yaml"


@njit
def _replay(f, n, args):
    for _ in range(n):
        out = f(*args)
    return out


@njit
def _one(a):
    return a


@njit
def _none(a):
    return 0


def _best_us(fn, rounds: int = 7, calls: int = 300) -> float:
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn(calls)
        best = min(best, (time.perf_counter() - t0) / calls * 1e6)
    return best


#: The step's kernels by the warm-up group that compiles them (breve.kernels.GROUPS).
GROUP_OF = {"algebra": "control", "controller_period": "control", "update": "plants", "allocate_period": "plants",
            "pulsed_period": "plants", "bus_diagnostics": "plants"}


def _kernels():
    from breve.control import _kernel as control
    from breve.dynamics import _kernel as dynamics
    from breve.guidance import _kernel as guidance
    from breve.hardware import _allocation as allocation
    from breve.hardware import _pulses as pulses

    return ((dynamics, "algebra"), (guidance, "update"), (control, "controller_period"),
            (allocation, "allocate_period"), (pulses, "pulsed_period"), (allocation, "bus_diagnostics"))


class _UnpickleCount:
    """Counts the calls of ``numba.core.serialize._numba_unpickle`` (one per array boxed) while
    installed as the profile hook (Numba's C helper holds the function itself: no patching)."""

    def __init__(self):
        import numba.core.serialize as serialize

        self.code = serialize._numba_unpickle.__code__
        self.n = 0

    def __call__(self, frame, event, arg):
        if event == "call" and frame.f_code is self.code:
            self.n += 1

    def __enter__(self):
        sys.setprofile(self)
        return self

    def __exit__(self, *exc):
        sys.setprofile(None)


def run(spec_path: Path = SPEC, group: str | None = None) -> dict:
    """The boundaries of the kernels of ``group`` (None: all, at this process's level)."""
    count = _UnpickleCount()
    # one real call's arguments per kernel (the module attribute is what the step calls)
    captured = captured_kernel_args(spec_path, _kernels(), warm=300, steps=10, around=count)
    originals = {name: getattr(module, name) for module, name in _kernels()}

    rows = {}
    for _, name in _kernels():
        if name not in captured or group not in (None, GROUP_OF[name]):   # not flown, or the other group's
            continue
        f, args = originals[name], tuple(captured[name])
        _replay(f, 1, args)   # compiled for these types (not timed)
        py, jit = float("inf"), float("inf")
        for _ in range(2):   # alternated, so that a drift of the machine's speed hits both alike
            py = min(py, _best_us(lambda n: [f(*args) for _ in range(n)]))
            jit = min(jit, _best_us(lambda n: _replay(f, n, args)))
        rows[name] = {"args": len(args), "from_python_us": round(py, 2), "compiled_loop_us": round(jit, 2),
                      "boundary_us": round(py - jit, 2)}
    a = np.zeros(3)
    _one(a), _none(a)
    box = _best_us(lambda n: [_one(a) for _ in range(n)], calls=5000) - \
        _best_us(lambda n: [_none(a) for _ in range(n)], calls=5000)
    # the counted step includes the ten periods' markings and keep-out updates
    return {"spec": str(spec_path.name), "kernels": rows, "boxing_one_array_us": round(box, 3),
            "boxed_arrays_per_period": count.n / 10}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", type=Path, default=SPEC)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "kernel_boundary.json")
    parser.add_argument("--group", choices=sorted(set(GROUP_OF.values())), help=argparse.SUPPRESS)
    args = parser.parse_args()
    warnings.simplefilter("ignore")   # the spec's preflight notes: not this benchmark's business
    if args.group is not None:   # a child: its group's kernels, as JSON on stdout
        print(json.dumps(run(args.spec, args.group)))
        return
    result = None
    for group in sorted(set(GROUP_OF.values())):   # each group in a process at its warm-up's level
        env = _group_env(group)
        child = subprocess.run([sys.executable, __file__, "--spec", str(args.spec), "--group", group], env=env,
                               capture_output=True, text=True, check=True)
        part = json.loads(child.stdout.strip().splitlines()[-1])
        if result is None:
            result = part
        else:
            result["kernels"].update(part["kernels"])
    result["kernels"] = {name: result["kernels"][name] for _, name in _kernels() if name in result["kernels"]}
    print(f"{'kernel':<20} {'args':>4} {'from Python':>12} {'compiled loop':>14} {'boundary':>9}  [us]")
    for name, r in result["kernels"].items():
        print(f"{name:<20} {r['args']:>4} {r['from_python_us']:>12.1f} {r['compiled_loop_us']:>14.1f} "
              f"{r['boundary_us']:>9.1f}")
    total = sum(r["boundary_us"] for r in result["kernels"].values())
    print(f"sum of the boundaries: {total:.1f} us a period")
    print(f"boxing one returned array: {result['boxing_one_array_us']:.2f} us; "
          f"arrays boxed a period: {result['boxed_arrays_per_period']:.1f}")
    write_result(result, args.out)


if __name__ == "__main__":
    main()
