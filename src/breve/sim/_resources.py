"""The resource tracker's per-period update, compiled (Numba, cached on disk).

The only copy of the thruster integrals and the exact wheel-momentum step of
:mod:`breve.sim.resources` (see its docstring for the mathematics); the Python class keeps the
state array and the log record. Scalar code in Python's order of operations (no fast-math), so
the numbers are those the interpreted version gave, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from breve._put import put

#: Layout of the tracker's state array.
IMPULSE, IMPULSE_AXES, PROPELLANT, DELTA_V, H = 0, 1, 2, 3, 4
STATE_SIZE = 7


@njit(cache=True)
def wheel_step(h: np.ndarray, tau: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Exact step of ``dh/dt = -tau - omega x h`` over ``dt`` with tau, omega held; (3,)."""
    hx, hy, hz = h[0], h[1], h[2]
    tx, ty, tz = tau[0], tau[1], tau[2]
    wx, wy, wz = omega[0], omega[1], omega[2]
    w2 = wx * wx + wy * wy + wz * wz
    th2 = w2 * dt * dt
    if th2 < 1e-4:  # series, |omega| dt < 1e-2: truncation below 1e-16 relative
        a = dt * (1.0 - th2 / 6.0 * (1.0 - th2 / 20.0))            # sin(th) / |w|
        b = dt * dt * (0.5 - th2 / 24.0 * (1.0 - th2 / 30.0))      # (1 - cos th) / |w|^2
        c = dt ** 3.0 * (1.0 / 6.0 - th2 / 120.0 * (1.0 - th2 / 42.0))  # (dt - sin th / |w|) / |w|^2
    else:
        wn = math.sqrt(w2)
        th = wn * dt
        s, co = math.sin(th), math.cos(th)
        a, b, c = s / wn, (1.0 - co) / w2, (dt - s / wn) / w2
    # E = I - a W + b W^2 with W = [omega]x (E = exp(-W dt)); S = dt I - b W + c W^2.
    # W v = omega x v; W^2 v = omega (omega . v) - w2 v.
    ch0, ch1, ch2 = wy * hz - wz * hy, wz * hx - wx * hz, wx * hy - wy * hx
    d = wx * hx + wy * hy + wz * hz
    sh0, sh1, sh2 = wx * d - w2 * hx, wy * d - w2 * hy, wz * d - w2 * hz
    ct0, ct1, ct2 = wy * tz - wz * ty, wz * tx - wx * tz, wx * ty - wy * tx
    d = wx * tx + wy * ty + wz * tz
    st0, st1, st2 = wx * d - w2 * tx, wy * d - w2 * ty, wz * d - w2 * tz
    out = np.empty(3)
    out[0] = hx - a * ch0 + b * sh0 - (dt * tx - b * ct0 + c * st0)
    out[1] = hy - a * ch1 + b * sh1 - (dt * ty - b * ct1 + c * st1)
    out[2] = hz - a * ch2 + b * sh2 - (dt * tz - b * ct2 + c * st2)
    return out


@njit(cache=True)
def update(state: np.ndarray, thrust_B: np.ndarray, wheel_torque_B: np.ndarray, omega_B: np.ndarray, dt: float,
           c: float, mass0: float) -> bool:
    """One control period of :meth:`breve.sim.resources.ResourceTracker.update` on ``state``
    (layout ``IMPULSE`` ... ``H``), in place; False (state untouched) when the burn would
    exhaust the mass. ``c = Isp g0`` [m/s]."""
    fx, fy, fz = thrust_B[0], thrust_B[1], thrust_B[2]
    f = math.sqrt(fx * fx + fy * fy + fz * fz)
    f1 = abs(fx) + abs(fy) + abs(fz)
    if f1 > 0.0:
        m = mass0 - state[PROPELLANT]
        dm = f1 * dt / c
        if dm >= m:
            return False
        # int_0^dt f / (m - mdot s) ds = (f / mdot) ln(m / (m - dm)), mdot = f1 / c
        state[DELTA_V] += (f / f1) * c * -math.log1p(-dm / m)
        state[PROPELLANT] += dm
    state[IMPULSE] += f * dt
    state[IMPULSE_AXES] += f1 * dt
    put(state[H:H + 3], wheel_step(state[H:H + 3], wheel_torque_B, omega_B, dt))
    return True
