"""A campaign case's cost outside its loop, in a warm process: what each case pays per run.

    python bench/case_setup.py [--repeats 9] [--duration 0.3]

Runs the reference mission (``specs/inspection.yaml``) for ``--duration`` s of simulated time
as a campaign worker runs a case: the resolved spec as a mapping (no YAML), inside
:func:`breve.runlog.provenance.session_git`, after three untimed runs (the kernels loaded, the
per-process caches filled: path tables, the target's BVH, the path keep-out bound, the package
versions). Each run's time outside its loop is ``breve.run``'s wall less ``RunResult.wall_time``;
one more run under ``cProfile`` names where it goes (the parts listed in :data:`PARTS`, each's
cumulative time).

Prints the median and the parts; writes ``bench/results/case_setup.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import importlib
import pstats
import statistics
import tempfile
import time
import warnings
from pathlib import Path

from _common import environment, write_result

import breve
# the module (``breve.runlog`` exports a function of the same name, which ``from breve.runlog
# import provenance`` would give)
_provenance = importlib.import_module("breve.runlog.provenance")
from breve.spec import load_spec

#: The worker's git reuse (a tree from before it asks git every case: measure it as it ran).
session_git = getattr(_provenance, "session_git", lambda session: contextlib.nullcontext())

ROOT = Path(__file__).resolve().parent.parent

#: (label, function name, file suffix) of the set-up's parts, read from the profile.
PARTS = [
    ("spec validation", "load_spec", "spec/loading.py"),
    ("robot", "robot_from_spec", "model/loader.py"),
    ("target", "load_target", "inspection/targets.py"),
    ("prepare (guidance, controller, plant, coverage)", "prepare", "sim/loop.py"),
    ("preflight (start and path keep-out, visibility)", "preflight", "sim/preflight.py"),
    ("provenance", "provenance", "runlog/provenance.py"),
    ("the period map at the start (the run's stability record)", "start_period_map_record",
     "diagnostics/start_record.py"),
    ("writer close (last segment, summary, manifest)", "close", "runlog/writer.py"),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--duration", type=float, default=0.3, help="simulated time per run [s]")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "case_setup.json"))
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    spec = load_spec(ROOT / "specs" / "inspection.yaml",
                     [f"simulation.duration={args.duration}", "simulation.termination=duration"])
    case = spec.model_dump(mode="json")   # what a campaign's payload carries
    outside, loops = [], []
    with tempfile.TemporaryDirectory(prefix="breve-bench-") as tmp, session_git("bench"):
        for i in range(3 + args.repeats):
            t0 = time.perf_counter()
            result = breve.run(case, out=Path(tmp) / f"r{i}")
            wall = time.perf_counter() - t0
            if i >= 3:
                outside.append(wall - result.wall_time)
                loops.append(result.wall_time)
        profile = cProfile.Profile()
        profile.enable()
        breve.run(case, out=Path(tmp) / "profiled")
        profile.disable()
    stats = pstats.Stats(profile).stats
    parts = {}
    for label, name, where in PARTS:
        parts[label] = sum(v[3] for (file, _, fn), v in stats.items() if fn == name and file.endswith(where))
    median = statistics.median(outside)
    print(f"a case outside its loop: {1e3 * median:.1f} ms median of {args.repeats} "
          f"({1e3 * min(outside):.1f}-{1e3 * max(outside):.1f}); its loop {1e3 * statistics.median(loops):.1f} ms "
          f"for {args.duration:g} s simulated")
    print("where it goes (one profiled run, cumulative; the profiler's own cost inflates them):")
    for label, seconds in parts.items():
        print(f"  {1e3 * seconds:7.1f} ms  {label}")
    write_result({"environment": environment(breve=breve.__version__), "duration_s": args.duration,
                  "outside_loop_ms": [1e3 * x for x in outside], "outside_loop_median_ms": 1e3 * median,
                  "loop_median_ms": 1e3 * statistics.median(loops),
                  "parts_profiled_ms": {k: 1e3 * v for k, v in parts.items()}}, Path(args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
