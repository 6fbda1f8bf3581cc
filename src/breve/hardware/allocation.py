"""Allocation: the law's bus wrench to thruster on-times and wheel motor torques, each period.

The law asks a bus wrench ``(f*, tau_law)`` (bus frame, about the bus frame's origin; the
generalized force's first six entries). The hardware gives it as

    B_f u = f*,    B_tau u - A m - omega x (A h) = tau_law                  (1)

with ``u`` (n_t,) the thrusters' mean forces over the period (``0 <= u_i <= F_i``: on-time
``t_i = u_i dt / F_i``), ``m`` (n_w,) the wheel motor torques (``|m_j| <= m_max``; the bus
feels ``-A m``), and ``-omega x (A h)`` the wheels' gyroscopic torque on the bus, which the
allocation compensates from the measured wheel momenta ``h``.

Where (1) has many solutions, the thrusters' torque goes to a target ``T*``: the moment about the
bus origin of the force acting through the system's centre of mass, ``r_Bc x f*`` (so the force
adds no net angular momentum about the CoM for the wheels to absorb), plus the momentum dump
``-k (H_w - H_set)`` (``H_w = A J Omega``, the wheels' momentum in bus axes). The wheels take the
rest of the torque, so the wheels' momentum obeys ``dH_w/dt = -k (H_w - H_set) + (r_Bc x f* -
tau*)``: a first-order unload at rate ``k`` that leaves the net force unchanged. (The dump alone,
without ``r_Bc x f*``, leaves the thrust's moment to the wheels until the dump catches up: on
the reference mission they reached their capacity within 40 s.) One bounded least-squares
problem holds the three wishes in order of weight,

    min  w_F |B_f u - f*|^2 + w_T |B_tau u - A m - tau*|^2 + w_thr |B_tau u - T*|^2 + eps (|u|^2 + |m|^2)

(``tau* = tau_law + omega x (A h)``), solved by DAQP (a dual active-set QP solver; ``bench/
allocation_solvers.py`` measures it against SciPy's bounded-variable least squares). It is
solved first with (1) as equality constraints (exact to round-off, and so linear in the wrench
asked: the period map differentiates it), and only when the limits make (1) infeasible as the
weighted least squares above; the residual of (1) is logged.

Pulse modulation (``bus.allocation.modulation: remainder``): a thruster cannot fire less than
its ``min_on_time``. The on-time wanted this period plus what was not fired before is fired when
it reaches the minimum (at most one period; what is left carries over), else carried whole. The
mean impulse over periods is the allocation's (a Schmitt trigger drops the part below its
threshold: a steady bias on the CoM loop). The wheels then re-solve (1)'s torque row for the
thrust actually fired, within their limits; what they cannot take is the modulation residual.
Pulses are centred in the period; the plant integrates their edges (:mod:`breve.hardware.plant`).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import daqp
import numpy as np

from breve.carried import Carries
from breve.hardware import _allocation, _daqp
from breve.hardware.layout import G0, BusHardware


#: DAQP's bound tolerance [N, N m]. Its default (1e-6) let a thrust come out at -1.2e-7 N, which
#: the clip to the bounds then turned into a 2.5e-7 N force residual: twice the force a period
#: map's perturbation asks (the map's CoM multiplier read 0.9978 for the closed form's 0.99295).
PRIMAL_TOL = 1e-14


@dataclass(frozen=True, slots=True)
class BusCommand:
    """What the bus hardware is commanded over one period.

    Attributes:
        on_time: (n_t,) each thruster's on-time from the period's start [s].
        motor_torque: (n_w,) each wheel's motor torque on its rotor [N m] (the bus feels -A m).
        thrust_B: (3,) mean thruster force over the period, bus frame [N].
        thruster_torque_B: (3,) mean thruster torque about the bus origin [N m].
        residual: (6,) wanted minus allocated mean bus wrench, before pulse modulation [N, N m].
        modulation_residual: (6,) wanted minus the wrench actually fired (after modulation).
        fired_impulse: sum of F_i t_i [N s]; propellant: sum of F_i t_i / (Isp_i g0) [kg].
    """

    on_time: np.ndarray
    motor_torque: np.ndarray
    thrust_B: np.ndarray
    thruster_torque_B: np.ndarray
    residual: np.ndarray
    modulation_residual: np.ndarray
    fired_impulse: float
    propellant: float

    def bus_torque_B(self, wheel_axis_B: np.ndarray) -> np.ndarray:
        """(3,) mean actuator torque on the bus [N m]: the thrusters' and the motors' reaction
        (the gyroscopic torque excluded)."""
        return self.thruster_torque_B - wheel_axis_B @ self.motor_torque


class Allocator(Carries):
    """The allocation and pulse modulation of one mission (it carries the modulation's remainder).

    Args:
        hardware: the :class:`~breve.hardware.layout.BusHardware`.
        spec: the spec's ``bus`` section (``allocation``, ``momentum``).
        dt: control period [s].
    """

    CARRIED = ("remainder",)   # the pulse modulation's on-time not yet fired [s]

    def __init__(self, hardware: BusHardware, spec, dt: float):
        self.hw = hardware
        self.dt = float(dt)
        a, mom = spec.allocation, spec.momentum
        self.modulate = a.modulation == "remainder"
        self.gain = float(mom.gain)
        self.set_point_B = np.asarray(mom.set_point, dtype=float)
        B = hardware.wrench_per_newton
        self._B_force, self._B_torque = np.ascontiguousarray(B[0:3]), np.ascontiguousarray(B[3:6])
        n_t, n_w = hardware.n_thrusters, hardware.n_wheels
        self._n_t, self._n_w = n_t, n_w
        A = hardware.axis_B
        # Rows of the stacked least squares (force, torque, thruster torque), weighted.
        sf, st, sr = np.sqrt(a.force_weight), np.sqrt(a.torque_weight), np.sqrt(a.thruster_torque_weight)
        G = np.zeros((9, n_t + n_w))
        G[0:3, :n_t] = sf * B[0:3]
        G[3:6, :n_t] = st * B[3:6]
        G[3:6, n_t:] = -st * A
        G[6:9, :n_t] = sr * B[3:6]
        self._G = G
        self._w = np.array([sf] * 3 + [st] * 3 + [sr] * 3)
        self._H = 2.0 * (G.T @ G) + 2.0 * a.propellant_weight * np.eye(n_t + n_w)
        # The exact problem: (1) as equalities, the thruster-torque wish and the propellant as cost.
        E = np.zeros((6, n_t + n_w))
        E[0:3, :n_t] = B[0:3]
        E[3:6, :n_t] = B[3:6]
        E[3:6, n_t:] = -A
        self._E = E
        self._G_thr = G[6:9] / sr
        self._H_eq = 2.0 * a.thruster_torque_weight * (self._G_thr.T @ self._G_thr) \
            + 2.0 * a.propellant_weight * np.eye(n_t + n_w)
        self._w_thr = a.thruster_torque_weight
        self._sense_eq = np.concatenate([np.zeros(n_t + n_w, dtype=np.int32), np.full(6, 5, dtype=np.int32)])
        self._upper = np.concatenate([hardware.max_force, hardware.max_torque])
        self._lower = np.concatenate([np.zeros(n_t), -hardware.max_torque])
        self._A_empty = np.zeros((0, n_t + n_w))
        self._sense = np.zeros(n_t + n_w, dtype=np.int32)
        # DAQP's settings as its C structure, for the compiled call (None: another daqp than the
        # layout's, the wrapper's path)
        self._daqp_settings = _daqp.settings(PRIMAL_TOL) if _daqp.AVAILABLE else None
        self._t_to_u = hardware.max_force / self.dt       # mean force per second of on-time [N/s]
        self._c = hardware.isp * G0                       # exhaust velocity [m/s]
        self._A_pinv = np.linalg.pinv(A)
        self.remainder = np.zeros(n_t)                    # on-time wanted and not yet fired [s]
        groups = same_direction_groups(hardware.direction_B)
        self._n_groups = len(groups)
        self._group_of = np.empty(n_t, dtype=np.int64)
        for g, members in enumerate(groups):
            self._group_of[members] = g

    @contextmanager
    def smooth(self):
        """Allocate without pulse modulation inside the block (the mean thrusts as fired): the
        period map differentiates the loop, and the modulation's on/off decisions have no
        derivative."""
        saved = self.modulate
        self.modulate = False
        try:
            yield self
        finally:
            self.modulate = saved

    # -- one period --------------------------------------------------------------------------

    def solve(self, f_B: np.ndarray, tau_star_B: np.ndarray, T_target_B: np.ndarray) -> np.ndarray:
        """The bounded least squares: (n_t + n_w,) ``[u; m]`` (mean thrusts [N], motor torques [N m]).

        Raises:
            RuntimeError: DAQP did not report an optimum (it does on every bounded, convex
                problem of this form; the message carries its exit flag).
        """
        f_B, tau_star_B, T_target_B = (np.asarray(a, dtype=float) for a in (f_B, tau_star_B, T_target_B))
        f, upper_eq, lower_eq = _allocation.qp_data(f_B, tau_star_B, T_target_B, self._G_thr, self._w_thr,
                                                    self._upper, self._lower)
        return np.clip(self._qp(f_B, tau_star_B, T_target_B, f, upper_eq, lower_eq), self._lower, self._upper)

    def _qp(self, f_B, tau_star_B, T_target_B, f, upper_eq, lower_eq) -> np.ndarray:
        """DAQP on the exact problem (the wrench as equalities, cost ``f``, bounds ``upper_eq``,
        ``lower_eq``), else on the least squares over it; ``x`` unclipped."""
        x, _, exitflag, _ = daqp.solve(self._H_eq, f, self._E, upper_eq, lower_eq, self._sense_eq,
                                       primal_tol=PRIMAL_TOL)
        if exitflag != 1:   # the limits cannot give the wrench: least squares over it
            return self._least_squares(f_B, tau_star_B, T_target_B)
        return np.asarray(x, dtype=float)

    def _least_squares(self, f_B, tau_star_B, T_target_B) -> np.ndarray:
        """DAQP on the weighted least squares over the wrench and the thruster-torque target,
        within the limits; ``x`` unclipped."""
        g = np.concatenate([f_B, tau_star_B, T_target_B]) * self._w
        f = -2.0 * (self._G.T @ g)
        x, _, exitflag, _ = daqp.solve(self._H, f, self._A_empty, self._upper, self._lower, self._sense,
                                       primal_tol=PRIMAL_TOL)
        if exitflag < 1:
            raise RuntimeError(f"allocation: DAQP exit flag {exitflag} on f_B {f_B}, tau* {tau_star_B}")
        return np.asarray(x, dtype=float)

    def allocate(self, f_B, tau_B, r_Bc_B, omega_B, h) -> BusCommand:
        """One period's :class:`BusCommand`: the QP's data (``tau* = tau_B + omega x A h``, the
        thruster-torque target ``r_Bc x f_B - gain (A J Omega - set point)``), the QP
        (:meth:`solve`), the residual, the pulse modulation and what it fires; the arithmetic
        around DAQP compiled (:mod:`breve.hardware._allocation`, NumPy's results bit for bit).

        Args:
            f_B, tau_B: (3,) the law's bus force [N] and torque [N m] (bus frame, bus origin).
            r_Bc_B: (3,) the system CoM from the bus origin, bus frame [m].
            omega_B: (3,) bus rate [rad/s]; h: (n_w,) the wheels' absolute axial momenta [N m s].
        """
        hw = self.hw
        f_B = np.asarray(f_B, dtype=float)
        tau_B = np.asarray(tau_B, dtype=float)
        if self._daqp_settings is not None:
            # prepare, DAQP and finish in one compiled call (the same numbers as the path below)
            flag, tau_star, T_target, out = _allocation.allocate_period(
                hw.axis_B, hw.rotor_inertia, h, omega_B, f_B, tau_B, r_Bc_B, self.gain, self.set_point_B,
                self._G_thr, self._w_thr, self._upper, self._lower, self._H_eq, self._E, self._sense_eq,
                self._daqp_settings, self._n_t, self._B_force, self._B_torque, self._A_pinv, self._t_to_u,
                self.modulate, self.remainder, hw.min_on_time, self._group_of, self._n_groups, self.dt,
                hw.max_torque, hw.max_force, self._c)
            if flag != 1:   # the limits cannot give the wrench: least squares over it
                out = self._finish(self._least_squares(f_B, tau_star, T_target), f_B, tau_star)
        else:
            tau_star, T_target, f, upper_eq, lower_eq = _allocation.prepare(
                hw.axis_B, hw.rotor_inertia, h, omega_B, f_B, tau_B, r_Bc_B, self.gain,
                self.set_point_B, self._G_thr, self._w_thr, self._upper, self._lower)
            out = self._finish(self._qp(f_B, tau_star, T_target, f, upper_eq, lower_eq), f_B, tau_star)
        t_on, m, thrust, thr_torque, residual, mod_residual, impulse, propellant, remainder = out
        if self.modulate:
            self.remainder = remainder
        return BusCommand(t_on, m, thrust, thr_torque, residual, mod_residual, float(impulse), float(propellant))

    def _finish(self, x, f_B, tau_star) -> tuple:
        """:func:`breve.hardware._allocation.finish` on the QP's ``x``."""
        hw = self.hw
        return _allocation.finish(x, self._lower, self._upper, self._n_t, self._B_force, self._B_torque, hw.axis_B,
                                  self._A_pinv, f_B, tau_star, self._t_to_u, self.modulate, self.remainder,
                                  hw.min_on_time, self._group_of, self._n_groups, self.dt, hw.max_torque,
                                  hw.max_force, self._c)


def same_direction_groups(direction_B: np.ndarray, tol: float = 1e-9) -> list[np.ndarray]:
    """Index arrays of the thrusters whose unit directions (n_t, 3) agree to ``tol``."""
    groups, seen = [], np.zeros(direction_B.shape[0], dtype=bool)
    for i in range(direction_B.shape[0]):
        if seen[i]:
            continue
        members = np.flatnonzero(np.linalg.norm(direction_B - direction_B[i], axis=1) <= tol)
        seen[members] = True
        groups.append(members)
    return groups
