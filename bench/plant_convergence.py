"""Convergence study of the multibody plant's step: where the default ``plant.dt`` comes from.

    python bench/plant_convergence.py [--out bench/results/plant_convergence.json]

Two measurements, each against step halving:

1. One control period (0.03 s) under the held command, at mission states of the reference
   mission (implicit law, smooth) and of ``legacy_truth`` (explicit law, rippling, wheels
   saturated): the plant's RK4 at ``dt / N`` for N = 1, 2, 4, 8 against ``dt / 256``. Printed:
   the largest relative error of v and of q (``|pin.difference|``) over the states, and the
   observed order between successive N.
2. Closed loop: 30 s of each mission with ``plant.dt = dt / N`` for N = 1, 2, 4 against N = 16;
   printed: the largest camera-position difference [m] and bus-rate difference [rad/s], and the
   bus pointing p99. A rippling explicit loop multiplies any difference by ``1 - dt mu = -2.86``
   per period until the wheels saturate, so its trajectories separate to the ripple's own
   amplitude whatever the plant step: compare its statistics, not its samples.

The plant is not stiff under a held command (no feedback acts inside a period), so RK4's
error at one or two steps per period is far below anything the controller or the scorecard can
see; the README quotes the numbers and the default is chosen from them.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

import breve
from breve.runlog import open_run
from breve.sim.plants import PinocchioPlant
from breve.spec import load_spec
from _common import environment, fly, write_result  # bench/ is on sys.path when run as a script

SPECS = Path(__file__).resolve().parents[1] / "specs"
COMMON = ["simulation.termination=duration", "inspection.enabled=false", "metrics.window_start=0"]


def mission_states(spec_name: str, times: list[float]) -> tuple[list[tuple], object, float]:
    """(q, v, held tau) at ``times`` [s] of a mission flown on the default multibody plant."""
    spec = load_spec(SPECS / spec_name, [f"simulation.duration={max(times) + 1}", *COMMON])
    dt = spec.controller.dt
    wanted = {int(round(t / dt)) for t in times}
    out = []
    for robot, _, (k, q, v, _, _, decision) in fly(spec, max(wanted) + 1):
        if k in wanted:
            out.append((q.copy(), v.copy(), decision.held.tau.copy()))
    return out, robot, dt


def one_period(spec_name: str, times: list[float], levels=(1, 2, 4, 8), ref_level: int = 256) -> dict:
    states, robot, dt = mission_states(spec_name, times)
    err_v = {n: 0.0 for n in levels}
    err_q = {n: 0.0 for n in levels}
    for q, v, tau in states:
        q_ref, v_ref = (lambda s: (s.q, s.v))(PinocchioPlant(robot, dt / ref_level).run(q, v, tau, dt))
        scale = max(np.linalg.norm(v_ref), 1e-300)
        for n in levels:
            s = PinocchioPlant(robot, dt / n).run(q, v, tau, dt)
            err_v[n] = max(err_v[n], float(np.linalg.norm(s.v - v_ref) / scale))
            err_q[n] = max(err_q[n], float(np.linalg.norm(pin.difference(robot.model, q_ref, s.q))))
    order = {f"{a}->{b}": math.log2(err_v[a] / err_v[b]) if err_v[b] > 0 else float("nan")
             for a, b in zip(levels, levels[1:])}
    return {"states": len(states), "rel_err_v": err_v, "err_q": err_q, "observed_order_v": order}


def closed_loop(spec_name: str, seconds: float = 30.0, levels=(1, 2, 4), ref_level: int = 16) -> dict:
    spec = load_spec(SPECS / spec_name)
    dt = spec.controller.dt
    signals = {}
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for n in (*levels, ref_level):
            res = breve.run(SPECS / spec_name, out=Path(tmp) / f"n{n}",
                            overrides=[f"simulation.duration={seconds}", *COMMON, f"plant.dt={dt / n!r}"])
            r = open_run(res.run_dir)
            late = r.signal("t") >= seconds / 3
            signals[n] = (r.signal("p_e"), r.signal("omega_b"), float(np.percentile(r.signal("z_b_err_deg")[late], 99)))
    p_ref, w_ref, _ = signals[ref_level]
    return {n: {"camera_position_m": float(np.abs(signals[n][0] - p_ref).max()),
                "bus_rate_rad_s": float(np.abs(signals[n][1] - w_ref).max()),
                "bus_pointing_p99_deg": signals[n][2], "bus_pointing_p99_deg_reference": signals[ref_level][2]}
            for n in levels}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "plant_convergence.json")
    args = parser.parse_args()
    result = {"environment": environment(pinocchio=pin.__version__), "one_period": {}, "closed_loop": {}}
    cases = {"inspection.yaml": [5.0, 30.0, 60.0, 90.0], "legacy_truth.yaml": [60.0, 90.0, 120.0, 120.03]}
    for name, times in cases.items():
        r = one_period(name, times)
        result["one_period"][name] = r
        print(f"{name}: one 0.03 s period, RK4 at dt/N against dt/256, max over {r['states']} states")
        for n in r["rel_err_v"]:
            print(f"  N = {n:<3} relative v error {r['rel_err_v'][n]:.2e}   |dq| {r['err_q'][n]:.2e}")
        print("  observed order (v): " + ", ".join(f"{k} {o:.2f}" for k, o in r["observed_order_v"].items()))
    for name in cases:
        r = closed_loop(name)
        result["closed_loop"][name] = r
        print(f"{name}: 30 s closed loop, plant.dt = dt/N against dt/16")
        for n, d in r.items():
            print(f"  N = {n:<3} max camera position difference {d['camera_position_m']:.2e} m, "
                  f"bus rate {d['bus_rate_rad_s']:.2e} rad/s; bus pointing p99 over the last 2/3 "
                  f"{d['bus_pointing_p99_deg']:.4f} deg (dt/16: {d['bus_pointing_p99_deg_reference']:.4f})")
    write_result(result, args.out)


if __name__ == "__main__":
    main()
