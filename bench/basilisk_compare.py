"""breve's bus-hardware plant against Basilisk: a rigid spacecraft with reaction wheels and thrusters.

    BASILISK_PYTHON=<python with bsk 2.12.1> python bench/basilisk_compare.py [--out FILE]

The body: ``ur3_box`` frozen at its nominal configuration (composite mass, CoM and inertia about the
CoM, bus axes, rotors' spin inertia excluded as breve has it), no gravity, on the bus hardware of
``specs/inspection.yaml`` (twelve 0.25 N thrusters, three wheels on the bus axes). breve flies it
with its Pinocchio plant and ``BusPlant`` (RK4, h = 0.015 s, cut at every pulse edge); Basilisk
(``_basilisk_side.py``, its own interpreter) with a ``Spacecraft`` hub, ``BalancedWheels`` and a
``ThrusterDynamicEffector`` (RK4, 0.5 ms). Schedule (``default_rng(0)``), 333 periods of 0.03 s:
motor torques ``0.002 sin(2 pi t / 3 s + phase_j)`` N m held per period; 2 to 4 random thrusters
per period fire for one on-time (even ms, 2 to 20) centred in the period as breve fires them, so
both edges fall on Basilisk's steps. Wheels start at 1000, -2000, 500 rpm relative to the bus; the
bus at (0.01, -0.02, 0.015) rad/s ("slow": the runs agree to round-off) or (0.3, -0.2, 0.4) rad/s
("tumbling": breve's RK4 error stands above round-off).

Compared at t = 0 and every period's end, largest over the run: attitude error angle of
``R_breve^T R_bsk`` [rad], bus rate (bus frame) [rad/s], wheel speeds relative to the bus [rpm], bus
origin position [m] and velocity [m/s] (inertial frame). breve at h against h / 2 is breve's own
integration error (the h run's is ~16/15 of it for RK4; Basilisk against breve at h / 2 then shrinks
~16 fold). AGREE when every Basilisk difference is within twice that plus 1e-12 of the quantity's
largest value (round-off over 20 000 Basilisk steps). Writes ``bench/results/basilisk_compare.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from breve.control.digital import ActuatorCommand
from breve.hardware.allocation import BusCommand
from breve.hardware.layout import bus_hardware
from breve.hardware.plant import BusPlant
from breve.model import load_robot
from breve.sim.plants.multibody import PinocchioPlant
from breve.spec import load_spec
from _common import environment, write_result  # bench/ is on sys.path when run as a script

ROOT = Path(__file__).resolve().parents[1]
DT_NS = 30_000_000            # control period [ns]
BSK_STEP_NS = 500_000         # Basilisk's RK4 step [ns]: every pulse edge is a whole number of steps
N_PERIODS = 333               # 10 s
H = 0.015                     # breve's plant step [s]
WHEEL_RPM0 = np.array([1000.0, -2000.0, 500.0])
# initial bus rates [rad/s]: slow, and a tumble at which breve's RK4 error stands above round-off
INSTALL = "install Basilisk in its own environment (pip install bsk==2.12.1) and set BASILISK_PYTHON to its python"
CASES = {"slow": np.array([0.01, -0.02, 0.015]), "tumbling": np.array([0.3, -0.2, 0.4])}


def rigid_body():
    """(mass [kg], CoM in the bus frame [m], inertia about the CoM in bus axes [kg m^2]) of
    ``ur3_box`` at its nominal configuration, whose bus sits at the identity pose."""
    robot = load_robot("ur3_box")
    q = robot.q_nominal
    assert np.allclose(q[0:7], [0, 0, 0, 0, 0, 0, 1]), "the nominal bus pose is the identity: world axes = bus axes"
    data = robot.model.createData()
    pin.ccrba(robot.model, data, q, np.zeros(robot.nv))
    return float(data.Ig.mass), data.com[0].copy(), data.Ig.inertia.copy()


def schedule(n_t: int, n_w: int):
    """Per period: motor torques (n_w,) [N m], the firing thrusters, their common on-time [ns]."""
    rng = np.random.default_rng(0)
    phase = rng.uniform(0.0, 2 * np.pi, n_w)
    torque, firing, on_ns = [], [], []
    for k in range(N_PERIODS):
        t_mid = (k + 0.5) * DT_NS * 1e-9
        torque.append(0.002 * np.sin(2 * np.pi * t_mid / 3.0 + phase))
        firing.append(np.sort(rng.choice(n_t, size=int(rng.integers(2, 5)), replace=False)))
        on_ns.append(2_000_000 * int(rng.integers(1, 11)))   # 2..20 ms, even: (30 - t) / 2 whole ms
    return torque, firing, on_ns


def held(torque, firing, on_ns, n_t):
    """The plant's held decision: only the bus command matters (no arm, tau[0:6] is unused)."""
    on = np.zeros(n_t)
    on[firing] = on_ns * 1e-9
    z3, z6, none = np.zeros(3), np.zeros(6), np.zeros(0, dtype=bool)
    bus = BusCommand(on, np.asarray(torque), z3, z3, z6, z6, 0.0, 0.0)
    cmd = ActuatorCommand(z6, z6, z3, np.zeros(3, bool), np.zeros(3, bool), none, none, bus)
    return SimpleNamespace(held=cmd)


def fly_breve(body, hw, sched, h, omega0):
    """breve's trajectory on a one-body free flyer: per sample R_NB, omega_B, Omega [rad/s], r_N, v_N."""
    mass, com, inertia = body
    model = pin.Model()
    model.gravity.linear = np.zeros(3)
    joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "bus")
    model.appendBodyToJoint(joint, pin.Inertia(mass, com, inertia), pin.SE3.Identity())
    plant = PinocchioPlant(SimpleNamespace(model=model, lower_limit=np.zeros(0), upper_limit=np.zeros(0)), h)
    h0 = hw.rotor_inertia * (WHEEL_RPM0 * np.pi / 30.0 + hw.axis_B.T @ omega0)  # absolute momenta
    plant.bus = BusPlant(hw, h0)
    q = np.array([0, 0, 0, 0, 0, 0, 1.0])
    v = np.concatenate([np.zeros(3), omega0])
    out = [state(q, v, hw, h0)]
    for torque, firing, on_ns in zip(*sched):
        rec = plant.advance(q, v, None, held(torque, firing, on_ns, hw.n_thrusters), DT_NS * 1e-9)
        q, v = rec.q, rec.v
        out.append(state(q, v, hw, rec.wheels))
    return out


def state(q, v, hw, h):
    R = pin.Quaternion(q[3:7]).toRotationMatrix()      # q[3:7] = (x, y, z, w), bus to world
    return {"R_NB": R, "omega_B": v[3:6].copy(), "Omega": hw.wheel_speed(h, v[3:6]), "r_N": q[0:3].copy(),
            "v_N": R @ v[0:3]}   # Pinocchio's free-flyer velocity is in the bus frame


def basilisk_case(body, hw, sched, omega0):
    """The case for ``_basilisk_side.py`` (JSON: lists, SI units, bus axes)."""
    mass, com, inertia = body
    return {"step_ns": BSK_STEP_NS, "dt_ns": DT_NS, "mass": mass, "com_B": com.tolist(), "I_com_B": inertia.tolist(),
            "wheel_axes_B": hw.axis_B.T.tolist(), "wheel_Js": hw.rotor_inertia.tolist(),
            "wheel_rpm0": WHEEL_RPM0.tolist(), "thruster_r_B": hw.position_B.tolist(),
            "thruster_d_B": hw.direction_B.tolist(), "thruster_F": hw.max_force.tolist(),
            "r_CN_N0": com.tolist(), "v_CN_N0": np.cross(omega0, com).tolist(),   # bus origin at rest
            "sigma_BN0": [0.0, 0.0, 0.0], "omega_BN_B0": omega0.tolist(),   # identity attitude: N = B axes
            "motor_torque": [t.tolist() for t in sched[0]], "firing": [f.tolist() for f in sched[1]],
            "on_ns": sched[2]}


def fly_basilisk(case):
    """Basilisk's trajectory (same samples as :func:`fly_breve`), from ``_basilisk_side.py`` run by
    the interpreter ``$BASILISK_PYTHON`` (breve's environment never imports Basilisk)."""
    python = os.environ.get("BASILISK_PYTHON", "python")
    side = Path(__file__).with_name("_basilisk_side.py")
    with tempfile.TemporaryDirectory() as tmp:
        case_path, out_path = Path(tmp) / "case.json", Path(tmp) / "out.json"
        case_path.write_text(json.dumps(case))
        try:
            proc = subprocess.run([python, str(side), str(case_path), str(out_path)], capture_output=True, text=True)
        except FileNotFoundError:
            sys.exit(f"no interpreter {python!r}. {INSTALL}")
        if proc.returncode != 0:
            hint = INSTALL if "No module named 'Basilisk'" in proc.stderr else ""
            sys.exit(f"the Basilisk side failed under {python!r}:\n{proc.stderr[-2000:]}\n{hint}")
        out = json.loads(out_path.read_text())
    return out["bsk"], [{k: np.array(s[k]) for k in s} for s in out["samples"]]


def angle(E: np.ndarray) -> float:
    """Rotation angle of the rotation matrix ``E`` [rad], accurate near the identity (atan2 of
    the skew part's norm, sin, over the trace's cos; arccos of the trace alone loses 1e-8 rad)."""
    s = 0.5 * np.linalg.norm([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    return float(np.arctan2(s, 0.5 * (np.trace(E) - 1.0)))


# each compared quantity: the difference of two samples (the same of a sample and rest is its size)
METRICS = {"attitude_rad": lambda x, y: angle(x["R_NB"].T @ y["R_NB"]),
           "rate_rad_s": lambda x, y: np.max(np.abs(x["omega_B"] - y["omega_B"])),
           "wheel_rpm": lambda x, y: np.max(np.abs(x["Omega"] - y["Omega"])) * 30.0 / np.pi,
           "position_m": lambda x, y: np.linalg.norm(x["r_N"] - y["r_N"]),
           "velocity_m_s": lambda x, y: np.linalg.norm(x["v_N"] - y["v_N"])}
REST = {"R_NB": np.eye(3), "omega_B": np.zeros(3), "Omega": np.zeros(3), "r_N": np.zeros(3), "v_N": np.zeros(3)}


def differences(a, b) -> dict:
    """Largest difference over the samples, per quantity."""
    return {k: float(max(f(x, y) for x, y in zip(a, b))) for k, f in METRICS.items()}


def compare_case(name, omega0, body, hw, sched):
    """The three rows of one case and its verdict."""
    version, bsk = fly_basilisk(basilisk_case(body, hw, sched, omega0))
    coarse, fine = (fly_breve(body, hw, sched, h, omega0) for h in (H, H / 2))
    rows = {f"Basilisk vs breve h={H:g}": differences(bsk, coarse),
            f"Basilisk vs breve h={H / 2:g}": differences(bsk, fine),
            f"breve h={H:g} vs h={H / 2:g}": differences(coarse, fine)}
    keys = list(next(iter(rows.values())))
    print(f"{name}: initial bus rate {omega0.tolist()} rad/s, max over 10 s")
    print(f"{'':<28}" + "".join(f"{k:>15}" for k in keys))
    for row, d in rows.items():
        print(f"{row:<28}" + "".join(f"{d[k]:>15.3e}" for k in keys))
    # breve stops a wheel's torque at its speed limit, Basilisk (no limit set) does not: stay under it
    peak = max(np.max(np.abs(s["Omega"])) for s in coarse)
    assert peak < hw.max_speed.min(), "a wheel reached its speed limit: the two models would differ by design"
    verdict = agreement(rows, coarse)
    print(verdict)
    return {"bsk": version, "omega0_rad_s": omega0.tolist(), "max_differences": rows, "verdict": verdict}


def agreement(rows, traj) -> str:
    """One line: is every Basilisk difference breve's own integration error (RK4: ~16/15 of
    the step halving's difference) or round-off (1e-12 of the quantity's largest value)?"""
    bsk, own = list(rows.values())[0], list(rows.values())[2]
    size = differences(traj, [REST] * len(traj))
    bound = {k: 2.0 * own[k] + 1e-12 * size[k] for k in own}
    over = [k for k in own if bsk[k] > bound[k]]
    worst = max(bsk[k] / bound[k] for k in own)
    if over:
        return f"DISAGREE: {', '.join(over)} above breve's integration error and round-off ({worst:.3g} x the bound)"
    return (f"AGREE: every difference within 2 x breve's step-halving difference + 1e-12 of its size "
            f"(at most {worst:.2f} x that bound)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "basilisk_compare.json")
    args = parser.parse_args()
    hw = bus_hardware(load_spec(str(ROOT / "specs" / "inspection.yaml")).bus)
    body = rigid_body()
    sched = schedule(hw.n_thrusters, hw.n_wheels)
    print(f"rigid ur3_box: {body[0]:.2f} kg, CoM {np.round(body[1], 4).tolist()} m in the bus frame; "
          f"{hw.n_thrusters} thrusters, {hw.n_wheels} wheels; {N_PERIODS} periods of {DT_NS * 1e-6:g} ms")
    result = {"environment": environment(pinocchio=pin.__version__), "periods": N_PERIODS, "dt_s": DT_NS * 1e-9,
              "breve_h_s": H, "basilisk_step_s": BSK_STEP_NS * 1e-9, "wheel_rpm0": WHEEL_RPM0.tolist(), "cases": {}}
    for name, omega0 in CASES.items():
        result["cases"][name] = compare_case(name, omega0, body, hw, sched)
    write_result(result, args.out)


if __name__ == "__main__":
    main()
