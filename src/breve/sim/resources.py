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
"""

from __future__ import annotations

import math

import numpy as np

G0 = 9.80665  # standard gravity [m/s^2]


class ResourceTracker:
    """Cumulative thruster and wheel resources of one mission.

    Args:
        mass0: initial (wet) mass of the robot [kg], > 0.
        isp: thruster specific impulse [s], > 0.
        dt: control period [s] over which each update's commands are held.
        g0: standard gravity [m/s^2] in ``Isp g0``.
        wheel_capacity: per-axis wheel momentum capacity [N m s], or None (no capacity).
    """

    __slots__ = ("mass0", "isp", "g0", "dt", "wheel_capacity", "_c", "impulse", "impulse_axes",
                 "propellant", "delta_v", "_h")

    def __init__(self, mass0: float, isp: float, dt: float, g0: float = G0,
                 wheel_capacity: float | None = None):
        if not (mass0 > 0 and isp > 0 and dt > 0 and g0 > 0):
            raise ValueError(f"mass0, isp, dt and g0 must be > 0, got {mass0}, {isp}, {dt}, {g0}")
        self.mass0, self.isp, self.g0, self.dt = float(mass0), float(isp), float(g0), float(dt)
        self.wheel_capacity = None if wheel_capacity is None else float(wheel_capacity)
        self._c = self.isp * self.g0  # effective exhaust velocity [m/s]
        self.impulse = self.impulse_axes = self.propellant = self.delta_v = 0.0
        self._h = [0.0, 0.0, 0.0]

    @property
    def mass(self) -> float:
        """Current mass ``m0 - propellant`` [kg]."""
        return self.mass0 - self.propellant

    @property
    def wheel_momentum_B(self) -> np.ndarray:
        """(3,) wheel angular momentum in the bus frame [N m s]."""
        return np.array(self._h)

    def update(self, thrust_B, wheel_torque_B, omega_B) -> None:
        """Advance one control period under the held ``thrust_B`` (3,) [N] and ``wheel_torque_B``
        (3,) [N m], with the bus rate ``omega_B`` (3,) [rad/s] held at its starting value."""
        dt = self.dt
        fx, fy, fz = float(thrust_B[0]), float(thrust_B[1]), float(thrust_B[2])
        f = math.sqrt(fx * fx + fy * fy + fz * fz)
        f1 = abs(fx) + abs(fy) + abs(fz)
        self.impulse += f * dt
        self.impulse_axes += f1 * dt
        if f1 > 0.0:
            m = self.mass0 - self.propellant
            dm = f1 * dt / self._c
            if dm >= m:
                raise ValueError(f"propellant exhausted the mass ({m} kg left, {dm} kg asked)")
            # int_0^dt f / (m - mdot s) ds = (f / mdot) ln(m / (m - dm)), mdot = f1 / c
            self.delta_v += (f / f1) * self._c * -math.log1p(-dm / m)
            self.propellant += dm
        self._h = self._wheel_step(self._h, wheel_torque_B, omega_B, dt)

    @staticmethod
    def _wheel_step(h, tau, omega, dt):
        """Exact step of ``dh/dt = -tau - omega x h`` over ``dt`` with tau, omega held."""
        hx, hy, hz = h
        tx, ty, tz = float(tau[0]), float(tau[1]), float(tau[2])
        wx, wy, wz = float(omega[0]), float(omega[1]), float(omega[2])
        w2 = wx * wx + wy * wy + wz * wz
        th2 = w2 * dt * dt
        if th2 < 1e-4:  # series, |omega| dt < 1e-2: truncation below 1e-16 relative
            a = dt * (1.0 - th2 / 6.0 * (1.0 - th2 / 20.0))            # sin(th) / |w|
            b = dt * dt * (0.5 - th2 / 24.0 * (1.0 - th2 / 30.0))      # (1 - cos th) / |w|^2
            c = dt ** 3 * (1.0 / 6.0 - th2 / 120.0 * (1.0 - th2 / 42.0))  # (dt - sin th / |w|) / |w|^2
        else:
            wn = math.sqrt(w2)
            th = wn * dt
            s, co = math.sin(th), math.cos(th)
            a, b, c = s / wn, (1.0 - co) / w2, (dt - s / wn) / w2
        # E = I - a W + b W^2 with W = [omega]x (E = exp(-W dt)); S = dt I - b W + c W^2.
        # W v = omega x v; W^2 v = omega (omega . v) - w2 v.
        def cross(vx, vy, vz):
            return wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx

        def sq(vx, vy, vz):
            d = wx * vx + wy * vy + wz * vz
            return wx * d - w2 * vx, wy * d - w2 * vy, wz * d - w2 * vz

        ch, sh = cross(hx, hy, hz), sq(hx, hy, hz)
        ct, st = cross(tx, ty, tz), sq(tx, ty, tz)
        return [
            hx - a * ch[0] + b * sh[0] - (dt * tx - b * ct[0] + c * st[0]),
            hy - a * ch[1] + b * sh[1] - (dt * ty - b * ct[1] + c * st[1]),
            hz - a * ch[2] + b * sh[2] - (dt * tz - b * ct[2] + c * st[2]),
        ]

    def record(self) -> dict:
        """The values to log after the latest update."""
        hx, hy, hz = self._h
        h_max = max(abs(hx), abs(hy), abs(hz))
        cap = self.wheel_capacity
        return {
            "impulse": self.impulse,
            "impulse_axes": self.impulse_axes,
            "propellant": self.propellant,
            "delta_v": self.delta_v,
            "wheel_momentum_B": np.array(self._h),
            "wheel_momentum_max_axis": h_max,
            "wheel_momentum_fraction": 0.0 if cap is None else h_max / cap,
        }
