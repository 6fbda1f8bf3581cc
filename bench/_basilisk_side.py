"""Basilisk's side of ``bench/basilisk_compare.py``: fly the rigid spacecraft with Basilisk (bsk 2.12.1).

    <basilisk python> bench/_basilisk_side.py CASE.json OUT.json

Run by ``basilisk_compare.py`` with the interpreter of a separate environment holding Basilisk
(breve's environment never imports it). CASE.json holds the hub (mass, CoM offset from the body
frame origin, inertia about the CoM, body axes, SI units), the wheels, the thrusters, the initial
state and the command schedule per control period; OUT.json receives, at t = 0 and at every
period's end, the body attitude as the matrix ``[NB]`` (body to inertial), ``omega_BN_B`` [rad/s,
body frame], the wheel speeds relative to the body ``Omega`` [rad/s], ``r_BN_N`` [m] and
``v_BN_N`` [m/s] (the body frame origin, inertial frame).

Model choices (each one makes Basilisk's model breve's gyrostat, nothing more):

* Wheels: ``BalancedWheels`` without friction, torque, power or speed limits. A balanced wheel
  gives the spacecraft no mass properties of its own: Basilisk's hub inertia is the *whole*
  vehicle's, rotors included, and the wheel's ``Js`` is taken off on its spin axis in the
  rotational equation (``matrixD -= Js g g^T``). breve's body inertia excludes ``Js``, so the
  hub inertia here is breve's plus ``Js g g^T`` per wheel (the rotor mass, ``Jt``, ``Jg`` are
  unused by this wheel model). Without the ``Js`` the slow case differs by 2e-5 rad.
* Thrusters: no on/off ramps (rectangular pulses), no minimum on-time, ``updateOnly`` (no
  jet-damping force or torque from the mass flow) and no fuel tank, so the hub mass is fixed.
* Commands are written between runs of the simulation: the effectors run before the spacecraft
  in the task, so a command written when the simulation stopped at ``t`` acts from ``t`` on (the
  other order delays every command by one step: 4e-3 rad in the slow case).
* A pulse is commanded on at its leading edge with its on-time. Basilisk keeps a thruster on
  while ``t <= start + on-time`` (to round-off), so the first RK4 stage of the step after the
  trailing edge, at that very instant, still sees it firing: an extra F h / 6 of impulse per
  pulse (1 % of a 10 ms pulse; 8e-4 rad in the slow case). A zero command written at the
  trailing edge ends the pulse there: it is exactly ``[start, start + on-time]``.
"""

from __future__ import annotations

import json
import sys
from importlib.metadata import version

import numpy as np
from Basilisk.architecture import messaging
from Basilisk.simulation import reactionWheelStateEffector, spacecraft, thrusterDynamicEffector
from Basilisk.utilities import RigidBodyKinematics, SimulationBaseClass, simIncludeRW, simIncludeThruster

TASK = "dynamics"


def column(v) -> list:
    return [[float(x)] for x in v]


def build(case: dict):
    """The simulation, its spacecraft, the two effectors and their command messages."""
    sim = SimulationBaseClass.SimBaseClass()
    sim.CreateNewProcess("process").addTask(sim.CreateNewTask(TASK, int(case["step_ns"])))

    sc = spacecraft.Spacecraft()
    sc.ModelTag = "bus"
    axes = np.array(case["wheel_axes_B"], dtype=float)           # (n_w, 3) unit spin axes
    J = np.array(case["wheel_Js"], dtype=float)
    I_hub = np.array(case["I_com_B"]) + sum(j * np.outer(g, g) for j, g in zip(J, axes))
    sc.hub.mHub = float(case["mass"])
    sc.hub.r_BcB_B = column(case["com_B"])
    sc.hub.IHubPntBc_B = I_hub.tolist()
    # Basilisk starts from the CoM's position and velocity; breve's state is the body origin's.
    sc.hub.r_CN_NInit = column(case["r_CN_N0"])
    sc.hub.v_CN_NInit = column(case["v_CN_N0"])
    sc.hub.sigma_BNInit = column(case["sigma_BN0"])
    sc.hub.omega_BN_BInit = column(case["omega_BN_B0"])

    wheels = reactionWheelStateEffector.ReactionWheelStateEffector()
    factory = simIncludeRW.rwFactory()
    for g, j, rpm in zip(axes, J, case["wheel_rpm0"]):
        factory.create("custom", g.tolist(), Omega=float(rpm), Js=float(j), RWModel=messaging.BalancedWheels,
                       useRWfriction=False, useMaxTorque=False, useMinTorque=False)
    factory.addToSpacecraft("wheels", wheels, sc)

    thrusters = thrusterDynamicEffector.ThrusterDynamicEffector()
    thr_factory = simIncludeThruster.thrusterFactory()
    for r, d, f in zip(case["thruster_r_B"], case["thruster_d_B"], case["thruster_F"]):
        th = thr_factory.create("Blank_Thruster", r, d, MaxThrust=float(f), MinOnTime=0.0, steadyIsp=230.0,
                                useMinPulseTime=False)
        th.updateOnly = True          # no mass-flow (jet damping) force or torque
    thr_factory.addToSpacecraft("thrusters", thrusters, sc)

    motor_msg = messaging.ArrayMotorTorqueMsg()
    wheels.rwMotorCmdInMsg.subscribeTo(motor_msg)
    fire_msg = messaging.THRArrayOnTimeCmdMsg()
    thrusters.cmdsInMsg.subscribeTo(fire_msg)
    # higher priority runs first: the effectors read their commands before the spacecraft steps
    sim.AddModelToTask(TASK, wheels, 200)
    sim.AddModelToTask(TASK, thrusters, 200)
    sim.AddModelToTask(TASK, sc, 100)
    return sim, sc, wheels, motor_msg, fire_msg


def write_motor(msg, torque, t_ns: int) -> None:
    payload = messaging.ArrayMotorTorqueMsgPayload()
    payload.motorTorque = [float(x) for x in torque]
    msg.write(payload, t_ns)


def write_fire(msg, on_time, t_ns: int) -> None:
    payload = messaging.THRArrayOnTimeCmdMsgPayload()
    payload.OnTimeRequest = [float(x) for x in on_time]
    msg.write(payload, t_ns)


def run_to(sim, t_ns: int) -> None:
    sim.ConfigureStopTime(t_ns)
    sim.ExecuteSimulation()


def sample(sc, wheels, n_w: int) -> dict:
    s = sc.scStateOutMsg.read()
    dcm_BN = RigidBodyKinematics.MRP2C(np.array(s.sigma_BN))   # MRP2C gives [BN] (inertial to body)
    Omega = list(wheels.rwSpeedOutMsg.read().wheelSpeeds)[:n_w]   # relative to the body [rad/s]
    return {"R_NB": dcm_BN.T.tolist(), "omega_B": list(s.omega_BN_B), "Omega": Omega, "r_N": list(s.r_BN_N),
            "v_N": list(s.v_BN_N)}


def fly(case: dict) -> list[dict]:
    sim, sc, wheels, motor_msg, fire_msg = build(case)
    n_t, n_w = len(case["thruster_F"]), len(case["wheel_Js"])
    write_motor(motor_msg, case["motor_torque"][0], 0)
    write_fire(fire_msg, np.zeros(n_t), 0)
    sim.InitializeSimulation()
    run_to(sim, 0)
    out = [sample(sc, wheels, n_w)]
    dt_ns = int(case["dt_ns"])
    for k, (torque, firing, on_ns) in enumerate(zip(case["motor_torque"], case["firing"], case["on_ns"])):
        t0 = k * dt_ns
        write_motor(motor_msg, torque, t0)
        start = t0 + (dt_ns - on_ns) // 2          # breve centres each pulse in its period
        run_to(sim, start)
        on = np.zeros(n_t)
        on[firing] = on_ns * 1e-9
        write_fire(fire_msg, on, start)
        run_to(sim, start + on_ns)
        write_fire(fire_msg, np.zeros(n_t), start + on_ns)   # ends the pulse at its edge (docstring)
        run_to(sim, t0 + dt_ns)
        out.append(sample(sc, wheels, n_w))
    return out


def main() -> None:
    case_path, out_path = sys.argv[1], sys.argv[2]
    with open(case_path) as f:
        case = json.load(f)
    with open(out_path, "w") as f:
        json.dump({"bsk": version("bsk"), "samples": fly(case)}, f)


if __name__ == "__main__":
    main()
