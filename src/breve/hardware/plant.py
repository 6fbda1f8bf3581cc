"""The bus hardware in the multibody plant: thruster pulses with their edges, wheels as state.

The bus with its wheels is a gyrostat. Each wheel's rotor spins about its axis ``a_j`` with
absolute axial momentum ``h_j = J_j (a_j . omega + Omega_j)``; with its motor torque ``m_j``
held, ``dh_j/dt = m_j`` exactly (a symmetric rotor on a frictionless bearing), so ``h`` is
linear in time over a held interval. The bus feels the motors' reaction ``-A m`` and the
gyroscopic torque ``-omega x (A h)`` (bus frame), which the plant's integrator evaluates at
every stage (:func:`breve.sim.plants._rk4.rk4_gyro_step`); the robot model's bus inertia is the
platform's, without the rotors' spin-axis inertia (that is in ``h``). The system's angular
momentum is then the robot's plus ``R_B A h``, conserved under internal torques
(tests/test_bus_hardware.py measures it).

A wheel at its speed limit (``|Omega_j| >= Omega_max``) gets no motor torque that would drive it
faster, checked at each held interval's start (at most one control period; the speed then
overshoots by at most ``m_max dt / J``, under 1 % on the reference wheels).

Thruster ``i`` fires for its on-time ``t_i`` centred in the period (its impulse acts at the
period's mid-time, as the zero-order hold's does): the period is cut at every pulse edge, and
each piece is integrated with whole plant steps no longer than ``plant.dt`` under its constant
wrench, so the plant never steps across an edge.
"""

from __future__ import annotations

import numpy as np

from breve.carried import Carries
from breve.hardware import _allocation
from breve.hardware.layout import BusHardware
from breve.sim.plants.record import PlantRecord


def pulse_pieces(on: np.ndarray, dt: float) -> list[tuple[float, np.ndarray]]:
    """The period cut at every pulse edge: ``[(length [s], firing (n_t,) bool), ...]`` in time
    order, thruster ``i`` firing over ``[(dt - t_i) / 2, (dt + t_i) / 2]`` (``on`` (n_t,) the
    on-times [s]). Centred, each pulse's impulse acts at the period's mid-time, as the zero-order
    hold's does, so the state at the period's end differs from the held wrench's only at second
    order in the pulse. :func:`breve.hardware._pulses.pulsed_period` is its compiled twin."""
    start = 0.5 * (dt - on)
    stop = start + on
    cuts = np.unique(np.concatenate([start[on > 0.0], stop[on > 0.0]]))
    pieces = []
    t0 = 0.0
    for t1 in cuts[(cuts > 0.0) & (cuts < dt)].tolist() + [dt]:
        if t1 - t0 > 1e-12 * dt:    # a repeated edge makes no piece
            mid = 0.5 * (t0 + t1)
            pieces.append((t1 - t0, (on > 0.0) & (start < mid) & (stop > mid)))
        t0 = t1
    return pieces


class BusPlant(Carries):
    """The wheels' state and the pulse timing of a :class:`~breve.sim.plants.multibody.PinocchioPlant`.

    Args:
        hardware: the bus's :class:`BusHardware`.
        h0: (n_w,) initial absolute wheel momenta [N m s].
    """

    CARRIED = ("h", "on_time_total", "t")   # the wheels' momenta and the firing so far

    def __init__(self, hardware: BusHardware, h0: np.ndarray):
        self.hw = hardware
        self.h = np.asarray(h0, dtype=float).copy()
        self._B = hardware.wrench_per_newton
        self.on_time_total = np.zeros(hardware.n_thrusters)   # cumulative firing [s]
        self.t = 0.0

    def limited_torque(self, m: np.ndarray, omega_B: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
        """(n_w,) the motor torques a wheel at its speed limit can still give (none outward), the
        wheels' momenta ``h`` (n_w,) [N m s] (the carried ones when None) and the bus rate
        ``omega_B`` (3,) [rad/s] at the held interval's start."""
        Omega = self.hw.wheel_speed(self.h if h is None else h, omega_B)
        out = (Omega >= self.hw.max_speed) & (m > 0.0) | (Omega <= -self.hw.max_speed) & (m < 0.0)
        return np.where(out, 0.0, m)

    def advance(self, plant, q: np.ndarray, v: np.ndarray, held, dt: float) -> PlantRecord:
        """One control period of ``plant`` under ``held`` (an ActuatorCommand whose ``bus`` is a
        :class:`~breve.hardware.allocation.BusCommand`, or None: every thruster and motor off)."""
        hw = self.hw
        A = hw.axis_B
        bus = held.bus
        on = np.zeros(hw.n_thrusters) if bus is None else np.asarray(bus.on_time, dtype=float)
        m_cmd = np.zeros(hw.n_wheels) if bus is None else np.asarray(bus.motor_torque, dtype=float)
        tau = np.array(held.tau, dtype=float)
        q, v, self.h, substeps, stopped, wrench_dt, m_dt = plant.pulsed_period(self, q, v, tau, on, m_cmd, dt)
        self.on_time_total += on
        self.t += dt
        tau_mean = np.array(held.tau, dtype=float)
        tau_mean[0:6] = wrench_dt / dt
        # every row carries the same keys (a held zero command under a delay has no allocation)
        residual = np.zeros(6) if bus is None else bus.residual
        modulation = np.zeros(6) if bus is None else bus.modulation_residual
        (wheel_torque, thruster_torque, motor, momentum, rpm, fraction, duty, force_res, torque_res,
         modulation_res) = _allocation.bus_diagnostics(A, m_dt, dt, tau_mean[3:6], self.h, v[3:6], hw.rotor_inertia,
                                                       hw.max_speed, self.on_time_total, self.t, residual, modulation)
        diagnostics = {
            "wheel_torque_B": wheel_torque,
            "thruster_torque_B": thruster_torque,
            "wheel_motor_torque": motor,
            "wheel_momentum": momentum,
            "wheel_speed_rpm": rpm,
            "wheel_speed_fraction": float(fraction),
            "thruster_on_time": on,
            "thruster_duty": float(duty),
            "allocation_force_residual": float(force_res),
            "allocation_torque_residual": float(torque_res),
            "modulation_torque_residual": float(modulation_res),
        }
        return PlantRecord(q, v, tau_mean, held.F_breve, held.thrust_saturated, held.wheel_saturated,
                           held.joint_saturated, held.speed_limited, substeps, stopped, diagnostics,
                           wheels=self.h.copy())
