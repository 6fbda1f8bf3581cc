"""Mission resources: thruster impulse, delta-v and propellant; reaction-wheel momentum.

A :class:`ResourceTracker` is updated once per control period with the commands the plant held
over it and logs cumulative values (plain floats: it runs every period of a mission).

Thrusters. The bus is modelled as a 6-thruster cube, one thruster per bus axis each way, so the
held bus-frame force ``f_B`` is produced by three thrusters firing ``|f_x|``, ``|f_y|``, ``|f_z|``
and the propellant burnt is proportional to the per-axis impulse ``sum_i |f_i| dt``, not to the
norm ``|f_B| dt`` (a diagonal force burns up to sqrt(3) more than its norm). So:

* ``impulse`` [N s]: ``int |f_B| dt``, the impulse delivered to the robot;
* ``impulse_axes`` [N s]: ``int sum_i |f_i| dt``, the impulse the thrusters fired;
* ``propellant`` [kg]: ``dm/dt = -sum_i |f_i| / (Isp g0)`` (driven by the per-axis impulse,
  the physical one for this thruster layout);
* ``delta_v`` [m/s]: ``int |f_B| / m(t) dt`` with ``m(t) = m0 - propellant(t)``.

Both integrals are exact per period under the held force (the mass falls linearly over the
period, so ``int_0^dt |f| / (m_k - mdot s) ds = |f| / mdot * ln(m_k / m_k+1)``); for a force along
one axis this is the rocket equation ``dv = Isp g0 ln(m0 / m1)``.

Wheels. ``wheel_momentum_B`` [N m s] is the wheels' angular momentum ``h_w`` in the bus frame;
``wheel_torque_B`` is the torque the wheels put on the bus, the reaction to the torque the bus
puts on them, so in the inertial frame ``d(R h_w)/dt = -R tau_B`` and in the bus frame

    dh_w/dt = -tau_B - omega_B x h_w

(``h_w`` starts at zero: the wheels start at rest). The gyroscopic term only turns ``h_w`` in
the bus frame, so the update is the exact solution of this linear ODE over the period with
``tau_B`` held (as the plant held it) and ``omega_B`` held at the period's starting rate (the
logged ``omega_b``): ``h+ = E h - S tau`` with ``E = exp(-[omega]x dt)`` (Rodrigues) and
``S = int_0^dt exp(-[omega]x s) ds``. A simple (Euler) step would grow ``|h_w|`` by
``sqrt(1 + (|omega| dt)^2)`` every period under zero torque; the exact step conserves it to
rounding. Holding the rate over the period is first order in the rate's change over one period
(the bus turns ~1e-3 rad per period on the reference mission). ``wheel_momentum_max_axis`` is
``max_i |h_w,i|`` [N m s]; ``wheel_momentum_fraction`` is that over the per-axis wheel capacity
(0 when there is none: no capacity, nothing used of it).

Flyability (the default gates): ``thruster_duty`` is the largest thruster's share of the time it
fired (the idealised bus's six one-way thrusters at ``controller.base.thrust_limit``; 0 without
a limit), ``propellant_fraction`` the propellant burnt over ``bus.propellant_mass``. On a bus with
hardware (:mod:`breve.hardware`) the plant's thrusters and wheels give them instead.
"""

from __future__ import annotations

import math

import numpy as np

from breve.carried import Carries
from breve.sim import _resources

G0 = 9.80665  # standard gravity [m/s^2]


class ResourceTracker(Carries):
    """Cumulative thruster and wheel resources of one mission (the update is compiled:
    :mod:`breve.sim._resources`).

    Args:
        mass0: initial (wet) mass of the robot [kg], > 0.
        isp: thruster specific impulse [s], > 0.
        dt: control period [s] over which each update's commands are held.
        g0: standard gravity [m/s^2] in ``Isp g0``.
        wheel_capacity: per-axis wheel momentum capacity [N m s], or None (no capacity).
    """

    CARRIED = ("_state", "_t", "_fired_time", "_duty", "_fraction")   # impulse, propellant, delta-v, wheel momentum, firing

    __slots__ = ("mass0", "isp", "g0", "dt", "wheel_capacity", "_c", "_state", "_fraction", "propellant_budget",
                 "thrust_limit", "_fired_time", "_t", "_duty")

    def __init__(self, mass0: float, isp: float, dt: float, g0: float = G0,
                 wheel_capacity: float | None = None, propellant_budget: float | None = None,
                 thrust_limit: float | None = None):
        if not (mass0 > 0 and isp > 0 and dt > 0 and g0 > 0):
            raise ValueError(f"mass0, isp, dt and g0 must be > 0, got {mass0}, {isp}, {dt}, {g0}")
        self.mass0, self.isp, self.g0, self.dt = float(mass0), float(isp), float(g0), float(dt)
        self.wheel_capacity = None if wheel_capacity is None else float(wheel_capacity)
        self._c = self.isp * self.g0  # effective exhaust velocity [m/s]
        self._state = np.zeros(_resources.STATE_SIZE)
        self._fraction = None   # the wheels' share of their capacity, from the plant (bus hardware)
        self.propellant_budget = None if propellant_budget is None else float(propellant_budget)
        self.thrust_limit = None if thrust_limit is None else float(thrust_limit)
        # the idealised bus's six one-way thrusters (each axis, each way): seconds at full thrust
        self._fired_time = np.zeros(6)
        self._t = 0.0
        self._duty = 0.0

    @property
    def impulse(self) -> float:
        """``int |f_B| dt`` [N s]."""
        return float(self._state[_resources.IMPULSE])

    @property
    def impulse_axes(self) -> float:
        """``int sum_i |f_i| dt`` [N s]."""
        return float(self._state[_resources.IMPULSE_AXES])

    @property
    def propellant(self) -> float:
        """Propellant burnt [kg]."""
        return float(self._state[_resources.PROPELLANT])

    @property
    def delta_v(self) -> float:
        """``int |f_B| / m dt`` [m/s]."""
        return float(self._state[_resources.DELTA_V])

    @property
    def mass(self) -> float:
        """Current mass ``m0 - propellant`` [kg]."""
        return self.mass0 - self.propellant

    @property
    def wheel_momentum_B(self) -> np.ndarray:
        """(3,) wheel angular momentum in the bus frame [N m s] (settable: a tracker may start
        from stored momentum)."""
        return self._state[_resources.H:_resources.H + 3].copy()

    @wheel_momentum_B.setter
    def wheel_momentum_B(self, h) -> None:
        self._state[_resources.H:_resources.H + 3] = np.asarray(h, dtype=float)

    def update(self, thrust_B, wheel_torque_B, omega_B) -> None:
        """Advance one control period under the held ``thrust_B`` (3,) [N] and ``wheel_torque_B``
        (3,) [N m], with the bus rate ``omega_B`` (3,) [rad/s] held at its starting value.

        Raises:
            ValueError: the burn would exhaust the robot's mass.
        """
        f = np.asarray(thrust_B, dtype=float)
        if not _resources.update(self._state, f, np.asarray(wheel_torque_B, dtype=float),
                                 np.asarray(omega_B, dtype=float), self.dt, self._c, self.mass0):
            m, dm = self.mass, float(np.abs(f).sum()) * self.dt / self._c
            raise ValueError(f"propellant exhausted the mass ({m} kg left, {dm} kg asked)")
        self._t += self.dt
        if self.thrust_limit is not None:  # an unlimited thruster fires for no time: duty 0
            self._fired_time[0:3] += np.maximum(f, 0.0) * (self.dt / self.thrust_limit)
            self._fired_time[3:6] += np.maximum(-f, 0.0) * (self.dt / self.thrust_limit)
            self._duty = float(self._fired_time.max() / self._t)

    def update_fired(self, thrust_B, fired_impulse: float, propellant: float, wheel_momentum_B,
                     wheel_fraction: float, duty: float) -> None:
        """Advance one control period of a bus with hardware (:mod:`breve.hardware`): the
        thrusters fired ``fired_impulse`` [N s] (``sum F_i t_i``) burning ``propellant`` [kg]
        for a mean force ``thrust_B`` (3,) [N]; the wheels' momentum ``wheel_momentum_B`` (3,)
        [N m s] is the plant's state (bus axes), ``wheel_fraction`` its largest share of a
        wheel's capacity, ``duty`` the largest thruster's share of the time fired. The delta-v is ``|thrust| dt / m`` at the period's mid mass (the
        pulses burn under 1e-5 of the mass a period: the rocket equation's difference is below
        that squared)."""
        st = self._state
        thrust_B = np.asarray(thrust_B, dtype=float)
        f = math.sqrt(float(thrust_B @ thrust_B))   # np.linalg.norm's value (its dot, then sqrt), without its 2 us
        m = self.mass0 - st[_resources.PROPELLANT]
        if propellant >= m:
            raise ValueError(f"propellant exhausted the mass ({m} kg left, {propellant} kg asked)")
        st[_resources.DELTA_V] += f * self.dt / (m - 0.5 * propellant)
        st[_resources.PROPELLANT] += propellant
        st[_resources.IMPULSE] += f * self.dt
        st[_resources.IMPULSE_AXES] += fired_impulse
        st[_resources.H:_resources.H + 3] = np.asarray(wheel_momentum_B, dtype=float)
        self._fraction = float(wheel_fraction)
        self._duty = float(duty)

    def record(self) -> dict:
        """The values to log after the latest update."""
        impulse, impulse_axes, propellant, delta_v, hx, hy, hz = self._state.tolist()
        h_max = max(abs(hx), abs(hy), abs(hz))
        cap = self.wheel_capacity
        return {
            "impulse": impulse,
            "impulse_axes": impulse_axes,
            "propellant": propellant,
            "delta_v": delta_v,
            "wheel_momentum_B": self._state[_resources.H:_resources.H + 3].copy(),
            "wheel_momentum_max_axis": h_max,
            "wheel_momentum_fraction": (self._fraction if self._fraction is not None
                                        else 0.0 if cap is None else h_max / cap),
            "thruster_duty": self._duty,
            "propellant_fraction": 0.0 if self.propellant_budget is None else propellant / self.propellant_budget,
        }
