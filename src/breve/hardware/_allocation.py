"""The allocation's arithmetic around its QP, compiled: what :meth:`Allocator.allocate
<breve.hardware.allocation.Allocator.allocate>` does before DAQP and after it.

Every operation is NumPy's, in NumPy's order: the small matrix-vector products sum per row from
zero in column order (what NumPy gave for the reference hardware's arrays as Python passes them
here; the BLAS that Numba's ``@`` calls rounds otherwise), a vector's sum is NumPy's pairwise
reduction (:func:`numpy_sum`) and a clip NumPy's ties (:func:`numpy_clip`). So the logs are
those the NumPy code gave, bit for bit, on this machine (``bench/log_hashes.py``).

That is a fact about one machine and these layouts, not a law: NumPy hands a C-contiguous
matrix to its BLAS, whose kernels (chosen per CPU) may sum with FMA or in another order. Here
``np.ascontiguousarray(B[0:3]) @ u`` for the reference thrusters' force rows differed from the
sequential sum in the last bit on 4308 of 5000 samples, and ``R.T @ x`` for a Pinocchio rotation
on 70989 of 100000. The tests hold each kernel to the rounding bound of its length against
NumPy (``tests/test_bus_hardware.py``; bit-equal on every sample of the shapes it flies when
measured), and across machines the logs agree to a tolerance, not to the bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from breve._put import put
from breve.guidance._kernel import cross3   # the compiled 3-vector cross product's one copy
from breve.hardware._daqp import quadprog


@njit(cache=True)
def matvec(A, x):
    """(m,) ``A @ x`` for ``A`` (m, n), summed per row from zero in column order (NumPy's
    loop for the allocation's small shapes)."""
    m, n = A.shape
    out = np.empty(m)
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@njit(cache=True)
def matvec_t(A, x):
    """(n,) ``A.T @ x`` for ``A`` (m, n), summed per column from zero in row order."""
    m, n = A.shape
    out = np.empty(n)
    for j in range(n):
        s = 0.0
        for i in range(m):
            s += A[i, j] * x[i]
        out[j] = s
    return out


@njit(cache=True)
def numpy_sum(a):
    """``a.sum()`` for a contiguous float64 vector of up to 128 elements, as NumPy 2 reduces it
    (its pairwise sum's leaf): under 8 elements a plain sum from zero; else eight running sums
    over blocks of eight, combined as a tree, then the tail added in order."""
    n = a.shape[0]
    if n < 8:
        s = 0.0
        for i in range(n):
            s += a[i]
        return s
    r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
    r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
    i = 8
    full = n - n % 8
    while i < full:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        s += a[i]
        i += 1
    return s


@njit(cache=True)
def numpy_clip(x, lower, upper):
    """``np.clip(x, lower, upper)`` elementwise as NumPy computes it (a tie, ``-0.0`` against
    ``0.0``, gives the bound: the sign of a zero is NumPy's)."""
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        v = x[i]
        v = v if (v > lower[i] or np.isnan(v)) else lower[i]
        out[i] = v if (v < upper[i] or np.isnan(v)) else upper[i]
    return out


@njit(cache=True)
def prepare(A, rotor_inertia, h, omega_B, f_B, tau_B, r_Bc_B, gain, set_point_B, G_thr, w_thr, upper, lower):
    """The QP's data: ``(tau_star, T_target, f, upper_eq, lower_eq)``.

    ``tau* = tau_B + omega x A h`` (3,) [N m], the thruster-torque target ``T = r_Bc x f_B -
    gain (A J Omega - set point)`` (3,) [N m], the cost's linear term ``f = -2 w G_thr^T T`` and
    the bounds with the wanted wrench as equalities (n + 6,)."""
    tau_star = tau_B + cross3(omega_B, matvec(A, h))
    wheel_speed = h / rotor_inertia - matvec_t(A, omega_B)
    H_w = matvec(A, rotor_inertia * wheel_speed)
    T_target = cross3(r_Bc_B, f_B) - gain * (H_w - set_point_B)
    f, upper_eq, lower_eq = qp_data(f_B, tau_star, T_target, G_thr, w_thr, upper, lower)
    return tau_star, T_target, f, upper_eq, lower_eq


@njit(cache=True)
def qp_data(f_B, tau_star, T_target, G_thr, w_thr, upper, lower):
    """``(f, upper_eq, lower_eq)``: the cost's linear term ``f = -2 w G_thr^T T`` and the bounds
    (n + 6,) with the wanted wrench ``[f_B; tau*]`` as equalities."""
    f = -2.0 * w_thr * matvec_t(G_thr, T_target)
    n = upper.shape[0]
    upper_eq = np.empty(n + 6)
    lower_eq = np.empty(n + 6)
    put(upper_eq[:n], upper)
    put(lower_eq[:n], lower)
    put(upper_eq[n:n + 3], f_B)
    put(upper_eq[n + 3:], tau_star)
    put(lower_eq[n:], upper_eq[n:])
    return f, upper_eq, lower_eq


@njit(cache=True)
def finish(x, lower, upper, n_t, B_force, B_torque, A, A_pinv, f_B, tau_star, t_to_u, modulate, remainder, t_min,
           group_of, n_groups, dt, max_torque, max_force, c):
    """From the QP's ``x`` (clipped to its bounds): ``(t_on, m, thrust_B, thruster_torque_B,
    residual, modulation_residual, fired_impulse, propellant, remainder)``, with the remainder
    pulse modulation when ``modulate`` (else ``remainder`` is returned as given). ``B_force``,
    ``B_torque``: (3, n_t) the thrusters' wrench rows, each its own contiguous array (a row
    slice would be a second argument type for :func:`matvec`, compiled twice).

    The modulation (the allocation module's docstring): thrusters pushing the same way fire
    together: when one of them has reached its minimum on-time, every one of them with on-time
    owed fires, at least its minimum. Fired one at a time, two such thrusters mounted either side
    of the CoM would take turns and kick the bus with the torque of a whole pulse each time
    (measured: 0.028 N m against the reference wheels' 0.004). A thruster that fired more than it
    was owed carries the excess as a negative remainder, so each thruster's impulse over time is
    still the allocation's; the wheels take the torque the pulses change, within their limits."""
    x = numpy_clip(x, lower, upper)
    u, m = x[:n_t], x[n_t:]
    wanted = np.empty(6)
    put(wanted[:3], f_B)
    put(wanted[3:], tau_star)
    given = np.empty(6)
    put(given[:3], matvec(B_force, u))
    put(given[3:], matvec(B_torque, u) - matvec(A, m))
    residual = wanted - given
    t_wanted = u / t_to_u
    if modulate:
        total = remainder + t_wanted
        reached = np.full(n_groups, -np.inf)
        for i in range(n_t):
            g = group_of[i]
            reached[g] = max(reached[g], total[i] - t_min[i])
        t_on = np.empty(n_t)
        for i in range(n_t):
            fire = reached[group_of[i]] >= 0.0 and total[i] > 0.0
            t_on[i] = min(max(total[i], t_min[i]), dt) if fire else 0.0
        remainder = total - t_on
        u_fired = t_on * t_to_u
        m = numpy_clip(matvec(A_pinv, matvec(B_torque, u_fired) - tau_star), -max_torque, max_torque)
    else:
        t_on, u_fired = t_wanted, u
    thrust = matvec(B_force, u_fired)
    thr_torque = matvec(B_torque, u_fired)
    fired = np.empty(6)
    put(fired[:3], thrust)
    put(fired[3:], thr_torque - matvec(A, m))
    impulse = max_force * t_on
    return (t_on, m, thrust, thr_torque, residual, wanted - fired, numpy_sum(impulse), numpy_sum(impulse / c),
            remainder)


@njit(cache=True)
def allocate_period(A, rotor_inertia, h, omega_B, f_B, tau_B, r_Bc_B, gain, set_point_B, G_thr, w_thr, upper, lower,
                    H_eq, E, sense_eq, settings, n_t, B_force, B_torque, A_pinv, t_to_u, modulate, remainder, t_min,
                    group_of, n_groups, dt, max_torque, max_force, c):
    """One period's allocation in one call: :func:`prepare`, DAQP on the exact problem (the
    wanted wrench as equalities; :func:`breve.hardware._daqp.quadprog`, ``daqp.solve``'s
    solution to the bit) and :func:`finish`.

    Returns:
        ``(flag, tau_star, T_target, outputs)``: DAQP's exit flag; where it is 1, ``outputs`` are
        :func:`finish`'s; otherwise (the limits cannot give the wrench) they are empty, and the
        caller solves the least squares over the wrench and calls :func:`finish` itself.
    """
    tau_star, T_target, f, upper_eq, lower_eq = prepare(A, rotor_inertia, h, omega_B, f_B, tau_B, r_Bc_B, gain,
                                                        set_point_B, G_thr, w_thr, upper, lower)
    x = np.empty(upper.shape[0])
    flag = quadprog(H_eq, f, E, upper_eq, lower_eq, sense_eq, settings, x)
    if flag != 1:
        z = np.zeros(0)
        return flag, tau_star, T_target, (z, z, z, z, z, z, 0.0, 0.0, remainder)
    return flag, tau_star, T_target, finish(x, lower, upper, n_t, B_force, B_torque, A, A_pinv, f_B, tau_star, t_to_u,
                                            modulate, remainder, t_min, group_of, n_groups, dt, max_torque,
                                            max_force, c)


@njit(cache=True)
def norm3(x):
    """``np.linalg.norm`` of a short vector as NumPy computes it (the square root of the
    sequential sum of squares; equal on 100000 random 3-vectors when written)."""
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] * x[i]
    return math.sqrt(s)


@njit(cache=True)
def bus_diagnostics(A, m_dt, dt, thruster_torque_mean, h, omega_B, rotor_inertia, max_speed, on_time_total, t, residual,
                    modulation):
    """What the bus plant's record says of a period (:meth:`BusPlant.advance
    <breve.hardware.plant.BusPlant.advance>`), in NumPy's arithmetic: ``(wheel_torque_B,
    thruster_torque_B, wheel_motor_torque, wheel_momentum, wheel_speed_rpm, speed_fraction,
    duty, force_residual, torque_residual, modulation_torque_residual)``.

    ``m_dt`` (n_w,) the motor impulse over the period [N m s]; ``thruster_torque_mean`` (3,) the
    period's mean bus torque of the thrusters and wheels together [N m]; ``h`` (n_w,) the wheels'
    momenta at its end; ``on_time_total`` (n_t,) [s] over the time ``t`` [s] flown."""
    Am = matvec(A, m_dt)
    Omega = h / rotor_inertia - matvec_t(A, omega_B)
    return (-Am / dt, thruster_torque_mean + Am / dt, m_dt / dt, rotor_inertia * Omega, Omega * 30.0 / math.pi,
            np.max(np.abs(Omega) / max_speed), np.max(on_time_total) / t, norm3(residual[0:3]), norm3(residual[3:6]),
            norm3(modulation[3:6]))
