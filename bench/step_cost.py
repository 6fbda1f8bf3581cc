"""Benchmark: wall time of one full control step against its Pinocchio floor, and mission speed.

    python bench/step_cost.py [--spec specs/inspection.yaml] [--steps 2000] [--missions 3]
                              [--rounds 15] [--out bench/results/step_cost.json]

Reports medians [us] of: the whole control step (dynamics pass, guidance, the digital
controller's compiled period (law, damping law, actuator commands and the stability number
``dt mu_max`` in one call), the spec's plant:
everything but logging and coverage), ``control`` (the same without the plant: the period's
work on the Pinocchio pass's outputs), each part alone on the same states, the bare Pinocchio
calls a step needs (the floor: the dynamics pass's calls plus the Lie-group integrate; and
``plant_floor``, the Pinocchio calls of the multibody plant's algorithms, 4 ABA, 4 integrate and
3 exp6 + Jlog6 per RK4 step: what the same work costs through Pinocchio's bindings, although
the compiled plant makes none of them), their ratios, and the whole mission's cost per step
with logging, coverage and keep-out on (``breve.run`` on the reference mission, shortened; the
median of ``--missions`` runs) with its ratios to the same floors. ``bench/plant_cost.py``
compares the plants alone.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import breve
from breve.control.digital import DigitalController
from breve.dynamics import circumcentroidal
from breve.dynamics.circumcentroidal import pinocchio_calls
from breve.guidance import MissionGuidance
from breve.inspection import load_target
from breve.model import load_robot
from breve.sim.initial import initial_state
from breve.sim.plants import make_plant
from breve.spec import load_spec
from _common import write_result  # bench/ is on sys.path when run as a script

SPEC = Path(__file__).resolve().parents[1] / "specs" / "inspection.yaml"


def _states(spec, robot, target, n):
    """n consecutive mission states (q, v) with their guidance, controller and plant objects."""
    guidance = MissionGuidance(target, spec.guidance)
    ctrl = DigitalController(spec.controller, robot, spec.guidance.camera.standoff)
    plant = make_plant(spec, robot, ctrl.damping)
    q, v = initial_state(robot, guidance.start(), spec.guidance.camera.standoff)
    data, dt = robot.create_data(), spec.controller.dt
    states = []
    for k in range(n):
        dyn = circumcentroidal(robot, q, v, data)
        ref = guidance.update(k * dt, dyn.com, dt)
        out = ctrl.decide(dyn, ref, dyn.com, dyn.v_c)
        states.append((q, v, dyn, ref, out))
        step = plant.advance(q, v, dyn, out, dt)
        q, v = step.q, step.v
    return guidance, ctrl, plant, states


def _plant_pinocchio_calls(model, data, q, v, tau, substeps: int) -> None:
    """The Pinocchio calls of the multibody plant's period (Lie-group RK4 per substep: 4 ABA,
    4 integrate, 3 exp6 + Jlog6), without the NumPy arithmetic around them: the plant's floor."""
    for _ in range(substeps):
        for _ in range(3):
            pin.aba(model, data, q, v, tau)
            pin.integrate(model, q, v)
            pin.Jlog6(pin.exp6(v[:6]))
        pin.aba(model, data, q, v, tau)
        pin.integrate(model, q, v)


def _floors_ns(model, data, plant_data, q, v, tau, cam: int, dt: float, substeps: int) -> tuple[int, int]:
    """One state's two floors [ns]: the dynamics pass's Pinocchio calls with the Lie-group
    integrate, and the plant's (:func:`_plant_pinocchio_calls`)."""
    clock = time.perf_counter_ns
    t0 = clock()
    pinocchio_calls(model, data, q, v, cam)
    pin.integrate(model, q, v * dt)
    t1 = clock()
    _plant_pinocchio_calls(model, plant_data, q, v, tau, substeps)
    return t1 - t0, clock() - t1


def _median_us(samples_ns) -> float:
    return statistics.median(samples_ns) / 1e3


def _paired_rounds(spec, robot, target, states, substeps: int, rounds: int, chunk: int) -> list[dict]:
    """The mission's cost per step against its floor, measured in ``rounds`` interleaved pairs.

    One mission (the run log written, coverage and keep-out on, as ``breve.run`` flies it: its
    :class:`~breve.sim.loop.Mission` stepping into a :class:`~breve.runlog.writer.RunWriter`)
    flies ``chunk`` steps a round, and right after each chunk the floors are timed over the
    stored states (median of each). A shared machine's speed drifts within seconds (a 2 s mission
    run read 9.8x to 16.1x its floor in one hour): a round's two figures are taken within about a
    second of each other, so the drift mostly cancels in their ratio, and the median of the
    rounds' ratios is the figure.
    """
    from breve.runlog.writer import RunWriter
    from breve.sim.loop import Mission, prepare

    model, cam, dt = robot.model, robot.camera_frame_id, spec.controller.dt
    data, plant_data, tau = robot.create_data(), model.createData(), np.zeros(model.nv)
    clock = time.perf_counter_ns
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        mission = Mission(spec, robot, prepare(spec, robot, target))
        writer = RunWriter(Path(tmp) / "run", spec.model_dump(mode="json"), {}, spec.logging.segment_steps,
                           checkpoint=mission.checkpoint)
        for _ in range(200):   # past the start (and the first record's schema)
            writer.append(mission.step(True))
        for _ in range(rounds):
            t0 = clock()
            for _ in range(chunk):
                writer.append(mission.step(True))
            mission_us = (clock() - t0) / chunk / 1e3
            floor, plant_floor = [], []
            for q, v, *_ in states:
                a, b = _floors_ns(model, data, plant_data, q, v, tau, cam, dt, substeps)
                floor.append(a)
                plant_floor.append(b)
            f, pf = _median_us(floor), _median_us(plant_floor)
            out.append({"mission_us": round(mission_us, 1), "floor_us": round(f, 2), "plant_floor_us": round(pf, 2),
                        "ratio": round(mission_us / (f + pf), 2)})
        writer.close("complete")
    return out


def run(steps: int = 2000, mission_seconds: float = 120.0, missions: int = 3, spec_path: Path = SPEC,
        rounds: int = 15, chunk: int = 400) -> dict:
    spec = load_spec(spec_path)
    robot = load_robot(spec.robot.model)
    target = load_target(spec.target)
    dt = spec.controller.dt
    guidance, ctrl, plant, states = _states(spec, robot, target, steps + 200)
    states = states[200:]  # past the startup transient
    model, data = robot.model, robot.create_data()
    cam = robot.camera_frame_id
    parts = {k: [] for k in ("step", "control", "dynamics", "guidance", "controller", "plant", "floor", "plant_floor")}
    plant_data = model.createData()
    tau = np.zeros(model.nv)
    substeps = getattr(plant, "h", None) and int(round(dt / plant.h)) or 1
    clock = time.perf_counter_ns
    for q, v, dyn, ref, out in states:
        t0 = clock()
        d = circumcentroidal(robot, q, v, data)
        t1 = clock()
        r = guidance.reference_at(ref.t, ref.s, ref.s_dot, 0.0)
        t2 = clock()
        c = ctrl.decide(d, r, d.com, d.v_c)
        t3 = clock()
        plant.advance(q, v, d, c, dt)
        t5 = clock()
        parts["dynamics"].append(t1 - t0)
        parts["guidance"].append(t2 - t1)
        parts["controller"].append(t3 - t2)
        parts["plant"].append(t5 - t3)
        parts["control"].append(t3 - t0)
        parts["step"].append(t5 - t0)
        floor, plant_floor = _floors_ns(model, data, plant_data, q, v, tau, cam, dt, substeps)
        parts["floor"].append(floor)
        parts["plant_floor"].append(plant_floor)
    med = {k: round(_median_us(v), 1) for k, v in parts.items()}

    walls = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(missions):
            res = breve.run(spec, out=Path(tmp) / f"run{i}",
                            overrides=[f"simulation.duration={mission_seconds}", "simulation.termination=duration"])
            walls.append(res.wall_time)
    wall = statistics.median(walls)
    paired = _paired_rounds(spec, robot, target, states[:300], substeps, rounds, chunk)
    ratios = sorted(r["ratio"] for r in paired)
    mission = {"steps": res.outcome.n_steps, "wall_s": round(wall, 3), "wall_s_runs": [round(w, 3) for w in walls],
               "steps_per_s": round(res.outcome.n_steps / wall, 1),
               "us_per_step_with_logging": round(wall / res.outcome.n_steps * 1e6, 1)}
    return {
        "median_us": med,
        "ratio_step_to_floor": round(med["step"] / med["floor"], 2),
        "ratio_control_to_floor": round(med["control"] / med["floor"], 2),
        # The multibody plant's own Pinocchio calls belong to the step's floor too.
        "ratio_step_to_floor_with_plant": round(med["step"] / (med["floor"] + med["plant_floor"]), 2),
        "ratio_plant_to_its_floor": round(med["plant"] / med["plant_floor"], 2),
        # The whole mission step (logging, coverage, keep-out on) against the same floors.
        "ratio_mission_to_floor": round(mission["us_per_step_with_logging"] / med["floor"], 1),
        "ratio_mission_to_floor_with_plant": round(mission["us_per_step_with_logging"]
                                                   / (med["floor"] + med["plant_floor"]), 1),
        "mission": mission,
        # the same ratio from interleaved rounds (_paired_rounds): the load-robust figure
        "ratio_mission_to_floor_with_plant_paired": round(statistics.median(ratios), 2),
        "ratio_paired_quartiles": [ratios[len(ratios) // 4], ratios[(3 * len(ratios)) // 4]],
        "paired_rounds": paired,
        "samples": len(states),
        "spec": spec_path.name,
        "plant": f"{spec.plant.model} {plant.backend} {plant.integrator_name}".strip(),
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", type=Path, default=SPEC, help="mission spec (default the reference mission)")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--missions", type=int, default=3, help="mission runs (the median is reported)")
    parser.add_argument("--rounds", type=int, default=15, help="interleaved rounds of the paired ratio")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "step_cost.json")
    args = parser.parse_args()
    result = run(args.steps, missions=args.missions, spec_path=args.spec, rounds=args.rounds)
    med = result["median_us"]
    print(f"one control step on the {result['plant']} plant (median over {result['samples']} mission states):")
    for k in ("step", "control", "dynamics", "guidance", "controller", "plant", "floor", "plant_floor"):
        print(f"  {k:<11} {med[k]:8.1f} us")
    print(f"  ratio control (no plant) / Pinocchio floor: {result['ratio_control_to_floor']:.2f}")
    print(f"  ratio step / Pinocchio floor: {result['ratio_step_to_floor']:.2f} (floor with the plant's own "
          f"calls: {result['ratio_step_to_floor_with_plant']:.2f}; plant / its calls: "
          f"{result['ratio_plant_to_its_floor']:.2f})")
    m = result["mission"]
    print(f"mission with logging (median of {len(m['wall_s_runs'])} runs): {m['steps']} steps in {m['wall_s']} s = {m['steps_per_s']} steps/s "
          f"({m['us_per_step_with_logging']} us/step; {result['ratio_mission_to_floor']}x the floor, "
          f"{result['ratio_mission_to_floor_with_plant']}x with the plant's calls)")
    lo, hi = result["ratio_paired_quartiles"]
    print(f"the same, {len(result['paired_rounds'])} interleaved rounds of mission steps and floors: median "
          f"{result['ratio_mission_to_floor_with_plant_paired']}x with the plant's calls (quartiles {lo}-{hi})")
    write_result(result, args.out)


if __name__ == "__main__":
    main()
