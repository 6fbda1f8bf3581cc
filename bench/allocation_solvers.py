"""The bus hardware's allocation problem on two maintained solvers: DAQP (what breve uses) and
SciPy's bounded-variable least squares (``lsq_linear``, method ``bvls``).

The same bounded least squares (breve.hardware.allocation) on the reference bus's twelve
thrusters and three wheels, for 2000 wrenches drawn like the reference mission's (forces up to
0.15 N, torques up to 0.008 N m, wheels up to a third full): the median time per solve, and the
largest difference of the two solutions. Prints the figures and writes bench/results/allocation_solvers.json.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from scipy.optimize import lsq_linear

from breve.hardware.allocation import Allocator
from breve.hardware.layout import bus_hardware
from breve.spec import load_spec

OVERRIDES = ["bus.thrusters=reference", "bus.wheels=reference", "controller.base.thrust_limit=null",
             "controller.base.torque_limit=null"]


def main(n: int = 2000) -> dict:
    spec = load_spec(Path(__file__).resolve().parents[1] / "specs" / "inspection.yaml", overrides=OVERRIDES)
    hw = bus_hardware(spec.bus)
    al = Allocator(hw, spec.bus, spec.controller.dt)
    rng = np.random.default_rng(0)
    G = al._G
    reg = np.sqrt(spec.bus.allocation.propellant_weight)
    G_full = np.vstack([G, reg * np.eye(G.shape[1])])
    t_daqp, t_bvls, diff = [], [], []
    for _ in range(n):
        f = rng.uniform(-0.15, 0.15, 3)
        tau = rng.uniform(-0.008, 0.008, 3)
        T = rng.uniform(-0.001, 0.001, 3)
        t0 = time.perf_counter()
        x = al.solve(f, tau, T)
        t1 = time.perf_counter()
        g = np.concatenate([np.concatenate([f, tau, T]) * al._w, np.zeros(G.shape[1])])
        y = lsq_linear(G_full, g, bounds=(al._lower, al._upper), method="bvls", tol=1e-12).x
        t2 = time.perf_counter()
        t_daqp.append(t1 - t0)
        t_bvls.append(t2 - t1)
        diff.append(float(np.max(np.abs(x - y))))
    out = {"n": n, "daqp_median_us": 1e6 * float(np.median(t_daqp)), "bvls_median_us": 1e6 * float(np.median(t_bvls)),
           "ratio_bvls_over_daqp": float(np.median(t_bvls) / np.median(t_daqp)), "max_solution_difference": max(diff)}
    print(f"allocation, {n} wrenches: DAQP {out['daqp_median_us']:.1f} us, SciPy BVLS {out['bvls_median_us']:.1f} us "
          f"(median; BVLS / DAQP = {out['ratio_bvls_over_daqp']:.1f}x); solutions agree to "
          f"{out['max_solution_difference']:.2e} [N, N m]")
    results = Path(__file__).resolve().parent / "results"
    results.mkdir(exist_ok=True)
    (results / "allocation_solvers.json").write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
