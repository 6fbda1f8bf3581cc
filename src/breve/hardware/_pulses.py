"""One control period of the gyrostat plant under thruster pulses, compiled (Numba, cached).

The same period as :meth:`breve.hardware.plant.BusPlant.advance`'s Python loop (see its module
for the physics): the period cut at every centred pulse edge, each piece integrated in whole RK4
steps no longer than the plant step with the wheels' momentum on its line, the motor torque a
wheel at its speed limit cannot give withheld at each piece's start. It returns without a
result when a step would pass a joint stop (or the period starts on one), and the Python loop,
which handles the stops, flies that period instead.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from breve.sim.plants._aba import workspace
from breve.sim.plants._rk4 import joint_gap, rk4_into


@njit(cache=True)
def pulsed_period(joint, body, extra, q, v, tau, on, B, F, A, m_cmd, h, J, omega_max, dt, h_plant, lower, upper):
    """One period; ``tau`` (nv,) the held generalized force whose first six entries the pulses and
    motors replace; ``on`` (n_t,) on-times [s]; ``B`` (6, n_t) wrench per newton, ``F`` (n_t,)
    thrusts [N]; ``A`` (3, n_w) wheel axes, ``m_cmd`` (n_w,) motor torques [N m], ``h`` (n_w,)
    absolute momenta [N m s], ``J`` (n_w,) rotor inertias, ``omega_max`` (n_w,) speed limits
    [rad/s].

    Returns:
        (ok, q, v, h, substeps, wrench_dt (6,), m_dt (n_w,)): ``ok`` False (and the rest
        meaningless) when a joint stop is met; ``wrench_dt`` and ``m_dt`` the actuators' bus
        wrench and the motor torques integrated over the period.
    """
    n_t, n_w, nv = on.shape[0], h.shape[0], v.shape[0]
    q = q.copy()
    v = v.copy()
    h = h.copy()
    wrench_dt = np.zeros(6)
    m_dt = np.zeros(n_w)
    # runtime flags for rk4_into (literals would make Numba compile it again for their types)
    on_stop = not joint_gap(q[7:], lower, upper) < 0.0
    gyro = n_w > 0   # the wheels' gyroscopic torque (with no wheels it would add -omega x 0)
    if on_stop:
        return False, q, v, h, 0, wrench_dt, m_dt
    start = np.empty(n_t)
    stop = np.empty(n_t)
    cuts = np.empty(2 * n_t + 1)
    nc = 0
    for i in range(n_t):
        start[i] = 0.5 * (dt - on[i])
        stop[i] = start[i] + on[i]
        if on[i] > 0.0:
            for c in (start[i], stop[i]):
                if 0.0 < c < dt:
                    cuts[nc] = c
                    nc += 1
    cuts[nc] = dt
    # sorted by insertion: a few dozen cut times, all in (0, dt], so the array is np.sort's to the
    # bit (equal values are the same float); np.sort's quicksort costs ~1.4 s of the first compile
    edges = cuts[:nc + 1].copy()
    for a in range(1, nc + 1):
        x = edges[a]
        b = a - 1
        while b >= 0 and edges[b] > x:
            edges[b + 1] = edges[b]
            b -= 1
        edges[b + 1] = x
    ws, S, Jm, qs = workspace(joint.shape[0]), np.empty((10, nv)), np.empty((6, 6)), np.empty_like(q)
    q_next, v_next = np.empty_like(q), np.empty_like(v)
    tau_s = tau.copy()
    m = np.empty(n_w)
    Hw = np.empty((2, 3))
    Hk = np.empty((2, 3))
    substeps = 0
    t0 = 0.0
    for e in range(edges.shape[0]):
        t1 = edges[e]
        length = t1 - t0
        if length <= 1e-12 * dt:      # a repeated edge
            t0 = t1
            continue
        mid = 0.5 * (t0 + t1)
        for r in range(6):
            s = 0.0
            for i in range(n_t):
                if on[i] > 0.0 and start[i] < mid and stop[i] > mid:
                    s += B[r, i] * F[i]
            tau_s[r] = s
        for j in range(n_w):           # the speed limit: no torque that drives a wheel faster
            Omega = h[j] / J[j] - (A[0, j] * v[3] + A[1, j] * v[4] + A[2, j] * v[5])
            mj = m_cmd[j]
            if (Omega >= omega_max[j] and mj > 0.0) or (Omega <= -omega_max[j] and mj < 0.0):
                mj = 0.0
            m[j] = mj
        for r in range(3):
            am, ah = 0.0, 0.0
            for j in range(n_w):
                am += A[r, j] * m[j]
                ah += A[r, j] * h[j]
            tau_s[3 + r] -= am
            Hw[0, r], Hw[1, r] = ah, am
            Hk[0, r], Hk[1, r] = ah, am
        n = max(1, math.ceil(length / h_plant - 1e-9))
        step = length / n
        for k in range(n):
            rk4_into(joint, body, extra, q, v, tau_s, step, on_stop, lower, upper, ws, S, Jm, qs, q_next, v_next, Hk,
                      gyro)
            if joint_gap(q_next[7:], lower, upper) > 0.0:
                return False, q, v, h, substeps, wrench_dt, m_dt
            q, q_next = q_next, q
            v, v_next = v_next, v
            for r in range(3):
                Hk[0, r] = Hw[0, r] + (k + 1) * step * Hw[1, r]
        substeps += n
        for j in range(n_w):
            h[j] = h[j] + length * m[j]
            m_dt[j] += length * m[j]
        for r in range(6):
            wrench_dt[r] += length * tau_s[r]
        t0 = t1
    return True, q, v, h, substeps, wrench_dt, m_dt
