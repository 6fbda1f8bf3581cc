"""Benchmark: where the reference mission's step goes, inside the loop (logging, coverage on).

    python bench/mission_breakdown.py [--duration 120] [--out bench/results/mission_breakdown.json]

Runs ``breve.run`` on the reference mission (shortened to ``--duration`` s) with a timer around
each part the loop calls (the dynamics pass, guidance, the digital controller (its period
includes the stability number), the plant, the divergence guard, the resource tracker, coverage marking, keep-out, the
run-log writer) and prints each part's mean cost per step [us], the loop's own remainder (the
record, the noise model, bookkeeping) and, for the dynamics pass, the median of the same call in
a tight loop over 2000 stored mission states: inside the loop every part costs more than alone (the
other parts between two calls evict the caches it ran from), which is why the mission's cost
per step is well above the sum of the parts' tight-loop medians (``bench/step_cost.py``).

Also printed: the writer's segment publication (part of ``writer``) and the same mission's loop
with no record and no run log, untimed (what logging costs the loop as a whole).

Means, not medians: a part that works every k steps (coverage every 10, keep-out every 5) is
charged per step. The timers add about 0.1 us per call.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections import Counter
from pathlib import Path

import breve
import breve.api
import breve.sim.loop as loop
from breve.control.digital import DigitalController
from breve.guidance import MissionGuidance
from breve.inspection.coverage import CoverageMap
from breve.inspection.keepout import KeepOut
from breve.runlog.writer import RunWriter
from breve.sim.plants.multibody import PinocchioPlant
from breve.sim.resources import ResourceTracker
from breve.spec import load_spec
from _common import write_result  # bench/ is on sys.path when run as a script

SPEC = Path(__file__).resolve().parents[1] / "specs" / "inspection.yaml"


def _timed(owner, name: str, key: str, acc: Counter) -> None:
    fn = getattr(owner, name)

    def timed(*args, **kwargs):
        t0 = time.perf_counter_ns()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[key] += time.perf_counter_ns() - t0

    setattr(owner, name, timed)


def _loop_without_logging(spec) -> float:
    """The same mission's loop with no sink (no record, no run log), untimed inside [us/step]."""
    from breve.inspection import load_target
    from breve.model import load_robot

    robot, target = load_robot(spec.robot.model), load_target(spec.target)
    setup = loop.prepare(spec, robot, target)
    t0 = time.perf_counter()
    out = loop.simulate(spec, robot, target, sink=None, setup=setup)
    return (time.perf_counter() - t0) / out.n_steps * 1e6


def run(duration: float = 120.0, overrides: tuple[str, ...] = ()) -> dict:
    # before the timers below are installed
    no_logging = _loop_without_logging(load_spec(SPEC, [*overrides, f"simulation.duration={duration}",
                                                        "simulation.termination=duration"]))
    acc: Counter = Counter()
    for owner, name, key in ((loop, "circumcentroidal", "dynamics"), (MissionGuidance, "update", "guidance"),
                             (DigitalController, "decide", "controller"),
                             (PinocchioPlant, "advance", "plant"), (loop, "check_divergence", "divergence"),
                             (ResourceTracker, "update", "resources"), (CoverageMap, "mark", "coverage"),
                             (KeepOut, "update", "keep_out"), (RunWriter, "append", "writer")):
        _timed(owner, name, key, acc)
    _timed(RunWriter, "_flush", "writer_flush", acc)  # inside "writer": reported apart, not summed
    _timed(loop, "simulate", "loop", acc)
    breve.api.simulate = loop.simulate  # breve.run calls the name it imported
    spec = load_spec(SPEC, list(overrides))
    with tempfile.TemporaryDirectory() as tmp:
        breve.run(spec, out=Path(tmp) / "warm", overrides=["simulation.duration=3", "simulation.termination=duration"])
        acc.clear()
        res = breve.run(spec, out=Path(tmp) / "run",
                        overrides=[f"simulation.duration={duration}", "simulation.termination=duration"])
    n = res.outcome.n_steps
    per_step = {k: round(v / n / 1e3, 1) for k, v in acc.most_common() if k not in ("loop", "writer_flush")}
    flush = acc["writer_flush"] / n / 1e3
    loop_us = acc["loop"] / n / 1e3
    rest = loop_us - sum(per_step.values())

    # the dynamics pass alone, in a tight loop over the mission's own states (past the start)
    from breve.dynamics.circumcentroidal import circumcentroidal
    from breve.inspection import load_target
    from breve.model import load_robot
    from step_cost import _states

    robot = load_robot(spec.robot.model)
    states = _states(spec, robot, load_target(spec.target), 2200)[3][200:]
    data = robot.create_data()
    samples = []
    for q, v, *_ in states:
        t0 = time.perf_counter_ns()
        circumcentroidal(robot, q, v, data)
        samples.append(time.perf_counter_ns() - t0)
    alone = statistics.median(samples) / 1e3
    alone_mean = statistics.fmean(samples) / 1e3  # the loop's figures are means: compare like with like
    return {"steps": n, "overrides": list(overrides), "loop_us_per_step": round(loop_us, 1),
            "parts_us_per_step": per_step, "rest_us_per_step": round(rest, 1),
            "dynamics_alone_median_us": round(alone, 1), "dynamics_alone_mean_us": round(alone_mean, 1),
            "dynamics_in_loop_over_alone": round(per_step["dynamics"] / alone_mean, 2),
            "writer_flush_us_per_step": round(flush, 1),
            "loop_without_logging_us_per_step": round(no_logging, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120.0, help="simulated time [s]")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="spec override, e.g. inspection.enabled=false (repeatable)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "mission_breakdown.json")
    args = parser.parse_args()
    result = run(args.duration, tuple(args.set))
    print(f"reference mission, {result['steps']} steps: {result['loop_us_per_step']} us per step in the loop")
    for k, v in result["parts_us_per_step"].items():
        print(f"  {k:<11} {v:8.1f} us/step")
    print(f"  {'rest':<11} {result['rest_us_per_step']:8.1f} us/step (record, noise model, bookkeeping)")
    print(f"  of the writer, publishing segments: {result['writer_flush_us_per_step']} us/step")
    print(f"the same loop with no record and no run log, untimed: {result['loop_without_logging_us_per_step']} us/step")
    print(f"the dynamics pass alone (tight loop): {result['dynamics_alone_median_us']} us median, "
          f"{result['dynamics_alone_mean_us']} us mean; in the loop {result['dynamics_in_loop_over_alone']}x the mean")
    write_result(result, args.out)


if __name__ == "__main__":
    main()
