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


def fly(spec, n_periods: int):
    """Fly ``spec`` (a ``MissionSpec``) for ``n_periods`` control periods on its own plant,
    yielding ``(k, q, v, dyn, ref, decision)`` at the start of each period: the robot, its
    setup and states for the benchmarks to time or re-integrate."""
    from breve.dynamics import circumcentroidal
    from breve.inspection import load_target
    from breve.model import load_robot
    from breve.sim.loop import prepare

    robot = load_robot(spec.robot.model)
    setup = prepare(spec, robot, load_target(spec.target))
    dt = spec.controller.dt
    q, v = setup.q0, setup.v0
    data = robot.create_data()
    for k in range(n_periods):
        dyn = circumcentroidal(robot, q, v, data)
        ref = setup.guidance.update(k * dt, dyn.com, dt)
        decision = setup.controller.decide(dyn, ref, dyn.com, dyn.v_c)
        yield robot, setup, (k, q, v, dyn, ref, decision)
        step = setup.plant.advance(q, v, dyn, decision, dt)
        q, v = step.q, step.v


def captured_kernel_args(spec_path: Path, kernels, warm: int, steps: int, around=None) -> dict:
    """One real call's arguments of each kernel ``(module, name)`` of ``kernels`` as the reference
    mission of ``spec_path`` makes it: the mission flies ``warm`` periods, then ``steps`` more with
    each module attribute replaced by a spy that keeps its first call's arguments (put back
    after), inside the context manager ``around`` where one is given. A kernel the step does not
    call from Python is missing from the result."""
    import contextlib

    from breve.inspection import load_target
    from breve.model import load_robot
    from breve.sim import loop
    from breve.spec import load_spec

    spec = load_spec(spec_path, ["simulation.termination=duration"])
    robot, target = load_robot(spec.robot.model), load_target(spec.target)
    mission = loop.Mission(spec, robot, loop.prepare(spec, robot, target))
    for _ in range(warm):
        mission.step(True)
    captured = {}
    originals = [(module, name, getattr(module, name)) for module, name in kernels]
    for module, name, f in originals:
        def spy(*args, _f=f, _name=name):
            captured.setdefault(_name, args)
            return _f(*args)

        setattr(module, name, spy)
    try:
        with around if around is not None else contextlib.nullcontext():
            for _ in range(steps):
                mission.step(True)
    finally:
        for module, name, f in originals:
            setattr(module, name, f)
    return captured
