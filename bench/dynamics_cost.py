"""Benchmark: cost of one full circumcentroidal dynamics pass against its Pinocchio floor.

Prints medians (microseconds) and their ratio, and writes them as JSON.

    python bench/dynamics_cost.py [--robot ur3_box] [--repeats 3000] [--out bench/results/dynamics_cost.json]

The floor is the bare Pinocchio calls the pass makes on the same state; the rest is NumPy work
(Gamma assembly, one 12x12 inverse, two SVDs, the congruences for M_hat and C_hat) and Python
overhead. Timing uses ``time.perf_counter_ns`` around each call; the median is robust to the
noise of a shared machine.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pinocchio as pin

from breve.dynamics import circumcentroidal
from breve.dynamics.circumcentroidal import pinocchio_calls
from breve.model import load_robot
from _common import environment, median_ns, write_result  # bench/ is on sys.path when run as a script

def run(robot_name: str = "ur3_box", repeats: int = 3000, seed: int = 0) -> dict:
    robot = load_robot(robot_name)
    model, data = robot.model, robot.create_data()
    rng = np.random.default_rng(seed)
    q = robot.q_nominal.copy()
    q[7:] += rng.uniform(-0.3, 0.3, robot.n_arm)
    v = 0.1 * rng.standard_normal(robot.nv)
    cam = robot.camera_frame_id

    def full():
        circumcentroidal(robot, q, v, data)

    def floor():
        pinocchio_calls(model, data, q, v, cam)

    G = circumcentroidal(robot, q, v, data).Gamma

    def numpy_part():
        Gi = np.linalg.inv(G)
        np.linalg.svd(G, compute_uv=False)
        np.linalg.svd(G[6:, 6:], compute_uv=False)
        Gi.T @ G @ Gi
        Gi.T @ (G - G @ (Gi @ G)) @ Gi

    t_full = median_ns(full, repeats) / 1e3
    t_floor = median_ns(floor, repeats) / 1e3
    t_numpy = median_ns(numpy_part, repeats) / 1e3
    return {
        "robot": robot_name,
        "repeats": repeats,
        "full_pass_us": round(t_full, 2),
        "pinocchio_floor_us": round(t_floor, 2),
        "numpy_linear_algebra_us": round(t_numpy, 2),
        "ratio_full_to_floor": round(t_full / t_floor, 3),
        **environment(pinocchio=pin.__version__),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="ur3_box")
    parser.add_argument("--repeats", type=int, default=3000)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "dynamics_cost.json")
    args = parser.parse_args()
    result = run(args.robot, args.repeats)
    print(f"robot {result['robot']}: median over {result['repeats']} calls")
    print(f"  full circumcentroidal pass   {result['full_pass_us']:8.1f} us")
    print(f"  bare Pinocchio calls (floor) {result['pinocchio_floor_us']:8.1f} us")
    print(f"  NumPy linear algebra share   {result['numpy_linear_algebra_us']:8.1f} us")
    print(f"  ratio full / floor           {result['ratio_full_to_floor']:8.2f}")
    write_result(result, args.out)


if __name__ == "__main__":
    main()
