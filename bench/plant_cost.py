"""Benchmark: one control period of each plant beside the Pinocchio floor and the controller.

    python bench/plant_cost.py [--states 300] [--out bench/results/plant_cost.json]

At mission states of the reference mission (past the startup transient), medians [us] of:

* ``controller``: the rest of the control step (dynamics pass, guidance, digital controller
  with its damping law and actuator commands), for scale;
* ``reduced``: the seed's plant (its step, limits, reconstruction and q update);
* ``pinocchio rk4 N``: the multibody plant over one 0.03 s period at N plant steps
  (N = 2 is the default, see ``bench/plant_convergence.py``);
* ``mujoco <integrator> N``: the MuJoCo backend over the same period;
* ``floor step``: the bare Pinocchio calls of a control step (the dynamics pass and the
  Lie-group integrate); ``floor aba N``: the 4 N ``pin.aba`` calls an RK4 period needs.

The target (truth-plant issue): the multibody plant costs no more than the rest of the step.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import pinocchio as pin

from breve.dynamics import circumcentroidal
from breve.dynamics.circumcentroidal import pinocchio_calls
from breve.sim.plants import PinocchioPlant, ReducedPlant
from breve.spec import load_spec
from _common import environment, fly, write_result  # bench/ is on sys.path when run as a script

SPEC = Path(__file__).resolve().parents[1] / "specs" / "inspection.yaml"


def _median_us(fn, states, repeats: int = 3) -> float:
    samples = []
    for _ in range(repeats):
        for st in states:
            t0 = time.perf_counter_ns()
            fn(*st)
            samples.append(time.perf_counter_ns() - t0)
    return statistics.median(samples) / 1e3


def run(n_states: int = 300) -> dict:
    spec = load_spec(SPEC, ["simulation.termination=duration", "inspection.enabled=false"])
    dt = spec.controller.dt
    warm = 400
    states = []
    for robot, setup, (k, q, v, dyn, ref, decision) in fly(spec, warm + n_states):
        if k >= warm:
            states.append((q, v, dyn, ref, decision))
    data = robot.create_data()

    controller = setup.controller
    med: dict[str, float] = {}
    med["controller"] = _median_us(
        lambda q, v, dyn, ref, d: controller.decide(circumcentroidal(robot, q, v, data),
                                                    setup.guidance.reference_at(ref.t, ref.s, ref.s_dot, 0.0),
                                                    dyn.com, dyn.v_c), states)
    reduced = ReducedPlant(robot, controller.damping, spec.controller)
    med["reduced"] = _median_us(lambda q, v, dyn, ref, d: reduced.advance(q, v, dyn, d, dt), states)
    for n in (1, 2, 4, 30):
        plant = PinocchioPlant(robot, dt / n)
        med[f"pinocchio rk4 {n}"] = _median_us(lambda q, v, dyn, ref, d, p=plant: p.advance(q, v, dyn, d, dt), states)
    try:
        from breve.sim.plants.mujoco_backend import MujocoPlant

        for integ, n in (("rk4", 2), ("euler", 30)):
            plant = MujocoPlant(robot, dt / n, integ)
            med[f"mujoco {integ} {n}"] = _median_us(lambda q, v, dyn, ref, d, p=plant: p.advance(q, v, dyn, d, dt),
                                                    states)
    except Exception as exc:  # noqa: BLE001 - the benchmark reports what it could not run
        med["mujoco"] = float("nan")
        print(f"mujoco backend not measured: {exc}")
    model, cam = robot.model, robot.camera_frame_id
    med["floor step"] = _median_us(lambda q, v, *_: (pinocchio_calls(model, data, q, v, cam),
                                                     pin.integrate(model, q, v * dt)), states)
    for n in (1, 2):
        med[f"floor aba {n}"] = _median_us(
            lambda q, v, dyn, ref, d, n=n: [pin.aba(model, data, q, v, d.held.tau) for _ in range(4 * n)], states)
    med = {k: round(x, 1) for k, x in med.items()}
    default = med["pinocchio rk4 2"]
    return {
        "median_us": med,
        "ratio_default_plant_to_controller": round(default / med["controller"], 3),
        "ratio_default_plant_to_its_aba_floor": round(default / med["floor aba 2"], 2),
        "states": len(states),
        "environment": environment(pinocchio=pin.__version__),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=300)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "plant_cost.json")
    args = parser.parse_args()
    result = run(args.states)
    print(f"one 0.03 s control period (median over {result['states']} mission states x 3):")
    for k, x in result["median_us"].items():
        print(f"  {k:<20} {x:8.1f} us")
    print(f"  default plant (pinocchio rk4, 2 steps) / rest of the control step: "
          f"{result['ratio_default_plant_to_controller']:.2f}")
    print(f"  default plant / its 8 ABA calls: {result['ratio_default_plant_to_its_aba_floor']:.2f}")
    write_result(result, args.out)


if __name__ == "__main__":
    main()
