"""The reduced plant's period after the controller's step, compiled (Numba, cached on disk).

The only copy of :class:`breve.sim.plants.reduced.ReducedPlant`'s arithmetic between the damping
law's step and the configuration update (see that module for the model): the applied reduced
wrench, the bus torque limit (by re-solving the step), the CoM channel's Euler step, the
reconstruction (:func:`breve.dynamics._kernel.reconstruct`), the joint-rate clip and the joint
stops, and the held generalized force. The configuration update and the momentum projection
(two Pinocchio calls) stay with the plant. LAPACK goes through :mod:`breve._lapack_jit` and the
products through BLAS as NumPy's ``@`` does, so a run logs the bits the NumPy code logged
(``tests/test_mission.py`` pins the seed's).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from breve._lapack_jit import spd_solve
from breve._put import put
from breve.dynamics._kernel import com_increment, generalized_force, rate_corrected, reconstruct

#: Status codes of :func:`reduced_plant_period`.
OK, BUS_SOLVE_FAILED = 0, 1


@njit(cache=True)
def reduced_plant_period(M, v_breve, v_breve_next, f_c, Gamma, Gamma_dot, v, C_hat, y, mass, dt, bus_limit, bus_limited,
           effort_limit, lam, theta_dot_last, v_max, stop_at_limits, theta, upper, lower):
    """One period of the reduced plant from the damping law's ``v_breve_next`` (nb,).

    Args:
        M: (nb, nb) ``M_breve``; v_breve: (nb,) its velocity now; f_c: (3,) CoM force [N].
        Gamma, Gamma_dot: (nv, nv); v: (nv,) generalized velocity; C_hat: (nv, nv); y: (nv,)
            ``Gamma v``; mass [kg]; dt [s].
        bus_limit [N m], bus_limited: the bus torque limit and whether there is one.
        effort_limit: (n,) joint torque limits (flagged, not clipped) [N m].
        lam: the reconstruction's damping (``DampingSchedule.damping(s_min_J)``);
            theta_dot_last: (n,) last good arm rates [rad/s].
        v_max: joint rate clip [rad/s]; stop_at_limits: stop joints at their position limits
            ``theta`` (n,) against ``upper``/``lower`` (n,) [rad].

    Returns:
        ``(status, v_new, v_c_next, F, tau, tau_held, bus_sat, arm_sat, tier, clipped, stopped, info)``:
        ``v_new`` (nv,) the reconstructed velocity at the current configuration, ``v_c_next`` (3,)
        the CoM velocity the step integrated (the momentum projection's), ``F`` (nb,) the
        applied reduced wrench, ``tau``/``tau_held`` (nv,) as ``PlantStep`` has them, the
        saturation flags, the reconstruction tier, joints clipped / stopped; status
        ``BUS_SOLVE_FAILED`` (``info``: dposv's) when ``M`` is not SPD for the bus re-solve.
    """
    v_b = v_breve_next.copy()
    F = np.dot(M, v_b - v_breve) / dt
    tau = generalized_force(Gamma, f_c, F)
    bus_sat = np.zeros(3, dtype=np.bool_)
    n = Gamma.shape[0] - 6
    if bus_limited:
        tau_b = tau[3:6].copy()
        bus_sat = np.abs(tau_b) > bus_limit
        if bus_sat.any():
            # A change of the bus generalized torque maps one-to-one onto the bus block of
            # F_breve (the tau_B column of Gamma^-T is [0; I; 0]); re-solve the step with it.
            delta = np.minimum(np.maximum(tau_b, -bus_limit), bus_limit) - tau_b
            for i in range(3):
                F[i] += delta[i]
                tau[3 + i] += delta[i]
            d = np.zeros_like(F)
            put(d[0:3], delta)
            x, info = spd_solve(M, d)
            if info != 0:
                return (BUS_SOLVE_FAILED, v.copy(), y[:3].copy(), F, tau, tau, bus_sat, np.zeros(n, dtype=np.bool_),
                        0, 0, 0, info)
            v_b = v_b + dt * x
    arm_sat = np.abs(tau[6:]) > effort_limit

    v_c_next = y[:3] + com_increment(f_c, C_hat, y, mass, dt)
    y_next = rate_corrected(np.concatenate((v_c_next, v_b)), Gamma_dot, v, dt)
    v_new, tier = reconstruct(Gamma, y_next, lam, theta_dot_last)
    th_dot = v_new[6:]
    clipped = int(np.count_nonzero(np.abs(th_dot) > v_max))
    if clipped:
        put(th_dot, np.minimum(np.maximum(th_dot, -v_max), v_max))  # np.clip's order (NaN stays NaN)
    stopped = 0
    if stop_at_limits:
        for j in range(n):
            if (theta[j] >= upper[j] and th_dot[j] > 0.0) or (theta[j] <= lower[j] and th_dot[j] < 0.0):
                th_dot[j] = 0.0
                stopped += 1
    Fh = F + np.dot(np.ascontiguousarray(C_hat[3:]), y)
    tau_held = generalized_force(Gamma, f_c, Fh)
    return OK, v_new, v_c_next, F, tau, tau_held, bus_sat, arm_sat, tier, clipped, stopped, 0
