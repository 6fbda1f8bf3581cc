"""Benchmark: campaign throughput on 1 and 2 Dask workers, speed-up, and per-case engine overhead.

    python bench/campaign_scaling.py [--cases 6] [--duration 60] [--repeats 5] [--out bench/results/campaign_scaling.json]

A small grid of equal-cost cases (the reference mission, ``controller.base.gains.K`` x replicates,
``--duration`` s of simulated time each) runs:

* ``synchronous``: in this process, no Dask (the floor: what a case costs outside the loop);
* on an embedded ``LocalCluster`` of 1 and of 2 workers, *cold* (``run_campaign`` starts and
  stops the cluster, as ``breve campaign`` does) and *warm* (a cluster started beforehand, so
  worker start-up and the first ``import breve`` are not counted); the warm settings are
  measured alternately ``--repeats`` times and the speed-up is the median of the back-to-back
  pairs' ratios (the load of a shared machine drifts between measurements a minute apart).

Reported per setting: wall time [s], cases per minute, the sum of the cases' loop wall times
(``RunResult.wall_time``) and of their whole task times (spec check, robot load, run, metrics,
publish), and the engine overhead per case::

    overhead = (wall * workers - sum(loop wall)) / cases      # worker-seconds outside the loop

which for one worker is the campaign wall time minus the sum of the run times, over the cases.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

from breve.campaign import local_cluster, run_campaign
from breve.runlog import provenance

SPEC = Path(__file__).resolve().parents[1] / "specs" / "inspection.yaml"


def campaign(n_cases: int, duration: float) -> dict:
    gains = [1.0, 2.0, 3.0]
    reps = max(1, n_cases // len(gains))
    return {"name": "bench_scaling", "base": str(SPEC),
            "overrides": [f"simulation.duration={duration}", "simulation.termination=duration"],
            "grid": {"controller.base.gains.K": gains}, "seeds": {"count": reps}}


def measure(label: str, spec: dict, workers: int, scheduler=None) -> dict:
    with tempfile.TemporaryDirectory(prefix="breve-bench-") as tmp:
        t0 = time.perf_counter()
        result = run_campaign(spec, Path(tmp) / "c", workers=workers, scheduler=scheduler)
        wall = time.perf_counter() - t0
    if not result.ok:
        raise SystemExit(f"{label}: cases failed: {result.failures}")
    n = len(result.records)
    loop = sum(r["wall_time_s"] for r in result.records)
    task = sum(r.get("case_wall_s") or 0.0 for r in result.records)
    return {"label": label, "workers": workers, "cases": n, "wall_s": wall, "cases_per_min": 60.0 * n / wall,
            "sum_loop_wall_s": loop, "sum_task_wall_s": task,
            "overhead_per_case_s": (wall * workers - loop) / n,
            "task_overhead_per_case_s": (task - loop) / n}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=6)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated time per case [s]")
    ap.add_argument("--repeats", type=int, default=5, help="warm 1- and 2-worker measurements, alternated")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "campaign_scaling.json"))
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    spec = campaign(args.cases, args.duration)
    load_before = os.getloadavg()   # other work on the machine skews the 2-worker figures

    rows = [measure("synchronous (no Dask)", spec, 1, "synchronous")]
    for w in (1, 2):
        rows.append(measure(f"LocalCluster {w} worker(s), cold", spec, w))
    # Warm: both clusters up at once, measured alternately --repeats times (a shared machine's
    # load drifts over a minute; pairs measured back to back see the same), medians reported.
    clusters, startup = {}, {}
    try:
        for w in (1, 2):
            t0 = time.perf_counter()
            clusters[w] = local_cluster(w)
            startup[w] = time.perf_counter() - t0
            measure(f"warm-up {w}", spec, w, clusters[w].scheduler_address)   # first import breve on the workers
        warm = {1: [], 2: []}
        for _ in range(args.repeats):
            for w in (1, 2):
                warm[w].append(measure(f"LocalCluster {w} worker(s), warm", spec, w, clusters[w].scheduler_address))
    finally:
        for cluster in clusters.values():
            cluster.close()
    pair_ratios = [b["cases_per_min"] / a["cases_per_min"] for a, b in zip(warm[1], warm[2])]
    # the same cases' loops with both cores busy against one: what caps the speed-up below 2
    loop_ratios = [b["sum_loop_wall_s"] / a["sum_loop_wall_s"] for a, b in zip(warm[1], warm[2])]
    busy = [b["sum_task_wall_s"] / (2 * b["wall_s"]) for b in warm[2]]
    for w in (1, 2):
        runs = sorted(warm[w], key=lambda r: r["cases_per_min"])
        row = dict(runs[len(runs) // 2])  # the median run
        row["cluster_startup_s"] = startup[w]
        row["cases_per_min_runs"] = [r["cases_per_min"] for r in warm[w]]
        rows.append(row)

    by = {r["label"]: r for r in rows}
    speedup = {"cold": by["LocalCluster 2 worker(s), cold"]["cases_per_min"]
               / by["LocalCluster 1 worker(s), cold"]["cases_per_min"],
               "warm": statistics.median(pair_ratios), "warm_pairs": pair_ratios,
               "loop_slowdown_2_vs_1": statistics.median(loop_ratios), "loop_slowdown_pairs": loop_ratios,
               "workers_busy_fraction_2": statistics.median(busy)}
    print(f"{spec['grid']} x {spec['seeds']['count']} replicates = {rows[0]['cases']} cases, "
          f"{args.duration:g} s simulated each; {os.cpu_count()} CPUs")
    print(f"{'setting':36s} {'wall [s]':>9s} {'cases/min':>10s} {'sum loop [s]':>13s} {'overhead/case [s]':>18s}")
    for r in rows:
        print(f"{r['label']:36s} {r['wall_s']:9.2f} {r['cases_per_min']:10.1f} {r['sum_loop_wall_s']:13.2f} "
              f"{r['overhead_per_case_s']:18.3f}")
    load_after = os.getloadavg()
    print(f"speed-up 2 vs 1 worker: cold {speedup['cold']:.2f}x, warm {speedup['warm']:.2f}x (median of "
          f"{len(pair_ratios)} back-to-back pairs: {', '.join(f'{r:.2f}' for r in pair_ratios)}) "
          f"(1-min load average {load_before[0]:.2f} before, {load_after[0]:.2f} after)")
    print(f"with 2 workers each case's loop took {speedup['loop_slowdown_2_vs_1']:.2f}x its 1-worker time "
          f"(median of the pairs: {', '.join(f'{r:.2f}' for r in loop_ratios)}); the workers ran cases "
          f"{100 * speedup['workers_busy_fraction_2']:.0f} % of the 2-worker wall time")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "campaign_scaling", "n_cases": rows[0]["cases"],
                               "duration_s": args.duration, "cpus": os.cpu_count(), "rows": rows,
                               "speedup_2_vs_1": speedup, "provenance": provenance(),
                               "loadavg_before": list(load_before), "loadavg_after": list(load_after),
                               "argv": sys.argv[1:]}, indent=2) + "\n")
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
