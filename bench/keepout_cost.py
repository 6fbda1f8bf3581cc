"""Benchmark: the keep-out check's cost per update on the reference mission's states.

    python bench/keepout_cost.py [--steps 2000] [--every 5] [--baseline OLD_KEEPOUT.py]
                                 [--out bench/results/keepout_cost.json]

Flies the reference mission (``specs/inspection.yaml``) for ``--steps`` control periods, keeps
the configuration every ``--every`` steps (the spec's ``keep_out.every``), then replays those
states through :class:`breve.inspection.keepout.KeepOut` and reports the median wall time of
``update`` [us], its coal calls per update (all, and those cut at the running minimum), the
cost of one full coal call per body, and checks every update against ``brute`` (every body
computed in full). ``--baseline`` names another copy of ``keepout.py`` (e.g. ``git show
REV:src/breve/inspection/keepout.py > /tmp/old.py``): it is replayed on the same states in the
same process, interleaved, and its values are compared bit for bit. The machine is shared:
compare numbers from one run only.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from breve.inspection import keepout, load_target
from breve.spec import load_spec
from _common import environment, fly, write_result  # bench/ is on sys.path when run as a script

SPEC = Path(__file__).resolve().parents[1] / "specs" / "inspection.yaml"


def _load(path: Path):
    spec = importlib.util.spec_from_file_location("keepout_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _states(steps: int, every: int):
    """The robot, the target and the mission's configuration every ``every`` steps."""
    spec = load_spec(SPEC)
    qs, robot = [], None
    for robot, _setup, (k, q, *_rest) in fly(spec, steps):
        if k % every == 0:
            qs.append(np.array(q))
    return robot, load_target(spec.target), qs


def _replay(ko, robot, qs):
    """(us per update, coal calls, cut calls, distances, bodies) over the states in order."""
    data = robot.create_data()
    us, calls, cut, dist, body = [], [], [], [], []
    for q in qs:
        pin.forwardKinematics(robot.model, data, q)
        t0 = time.perf_counter_ns()
        res = ko.update(data)
        us.append((time.perf_counter_ns() - t0) / 1e3)
        calls.append(res.n_exact)
        cut.append(getattr(res, "n_cut", 0))
        dist.append(res.distance)
        body.append(res.body)
    return np.array(us), np.array(calls), np.array(cut), np.array(dist), np.array(body)


def run(steps: int = 2000, every: int = 5, baseline: Path | None = None, repeats: int = 3) -> dict:
    robot, target, qs = _states(steps, every)
    impls = {"current": keepout}
    if baseline is not None:
        impls["baseline"] = _load(baseline)
    out: dict = {"steps": steps, "every": every, "updates": len(qs)}
    times = {name: [] for name in impls}
    last = {}
    for _ in range(repeats):  # interleaved: each repeat replays every implementation on fresh objects
        for name, mod in impls.items():
            us, calls, cut, dist, body = _replay(mod.KeepOut(robot, target), robot, qs)
            times[name].append(us)
            last[name] = (calls, cut, dist, body)
    # the reference: every body in full at each state
    ko, data = keepout.KeepOut(robot, target), robot.create_data()
    ref_d, ref_b = [], []
    for q in qs:
        pin.forwardKinematics(robot.model, data, q)
        r = ko.brute(data)
        ref_d.append(r.distance)
        ref_b.append(r.body)
    ref_d, ref_b = np.array(ref_d), np.array(ref_b)
    for name in impls:
        calls, cut, dist, body = last[name]
        us = np.concatenate(times[name])
        out[name] = {
            "median_us_per_update": float(np.median(us)),
            "mean_coal_calls_per_update": float(np.mean(calls)),
            "mean_cut_calls_per_update": float(np.mean(cut)),
            "calls_histogram": np.bincount(calls).tolist(),
            "equals_brute_bitwise": bool(np.array_equal(dist, ref_d) and np.array_equal(body, ref_b)),
            "max_abs_diff_to_brute_m": float(np.max(np.abs(dist - ref_d))),
        }
        if name != "current":
            c = last["current"]
            out[name]["equals_current_bitwise"] = bool(np.array_equal(dist, c[2]) and np.array_equal(body, c[3]))
    pin.forwardKinematics(robot.model, data, qs[len(qs) // 2])
    tgt = ko._tgt
    per_body = {}
    for i, name in enumerate(ko.names):
        M = data.oMi[ko._joints[i]] * ko._local[i]
        samples = []
        for _ in range(30):
            t0 = time.perf_counter_ns()
            tgt.distance(ko._compute[i], M)
            samples.append(time.perf_counter_ns() - t0)
        per_body[name] = statistics.median(samples) / 1e3
    out["full_coal_call_us_by_body"] = per_body
    out["environment"] = environment(pinocchio=pin.__version__, coal=__import__("coal").__version__)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "keepout_cost.json")
    args = ap.parse_args(argv)
    res = run(args.steps, args.every, args.baseline, args.repeats)
    for name in ("baseline", "current"):
        if name in res:
            r = res[name]
            print(f"{name:9s} median {r['median_us_per_update']:7.1f} us/update, "
                  f"{r['mean_coal_calls_per_update']:.3f} coal calls/update "
                  f"({r['mean_cut_calls_per_update']:.3f} cut), equals brute bitwise: {r['equals_brute_bitwise']}"
                  + (f", equals current bitwise: {r['equals_current_bitwise']}" if "equals_current_bitwise" in r else ""))
    print("full coal call [us]:", ", ".join(f"{k} {v:.0f}" for k, v in res["full_coal_call_us_by_body"].items()))
    write_result(res, args.out)


if __name__ == "__main__":
    main()
