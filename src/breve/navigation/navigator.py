"""The navigation filters flying along a mission (``navigation.enabled``): one part of the loop.

Every control period ``k`` (time ``t = k dt``), before the controller:

1. the gyro samples the true bus rate over the period before ``t`` (a rate-integrating gyro: the
   attitude's increment over the period, ``log(R_{k-1}^T R_k) / dt``; the bus's rate jitters
   under the thrusters' pulses within a period, which a sample at ``t`` would alias) and the
   MEKF propagates over it;
2. every ``star_tracker.period`` the star tracker samples the true attitude (outside its outages);
   the sample reaches the MEKF ``star_tracker.latency`` later, and is fused at the time it was
   taken (:class:`~breve.navigation.delayed.LateFusion`: the filter goes back to that time and
   re-propagates on the gyro samples since);
3. the relative filter propagates over the period before with the force the controller commanded
   then (:meth:`Navigator.command`), and every ``relative.period`` the sensor samples the CoM's
   position (unless the sample is lost), fused ``relative.latency`` later at the time taken;
4. the encoders read the arm's angles.

At ``k = 0`` the estimates start from the truth displaced by draws of their initial covariance
(the start the filters claim). The sensors draw from their own stream of the run's seed
(``SeedSequence(seed, spawn_key=(1,))``), so turning navigation on changes no other draw.

The record is the estimates, their errors against the truth, their sigmas (the covariances'
diagonals), their NEES, and each fused sample's innovation divided by its predicted sigma (zero at the
periods no sample is fused; ``nav_star_tracker`` and ``nav_relative_sample`` flag the periods
one is: the whiteness check reads those). With
``navigation.control`` the controller and guidance fly on :meth:`Navigator.estimated_state`
(the loop builds the circumcentroidal terms of the estimated state for them); otherwise they
read the truth and this part only rides along.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from breve.carried import Carries
from breve.navigation.attitude import AttitudeMEKF, nees
from breve.navigation.delayed import InFlight, LateFusion
from breve.navigation.sensors import (ARCSEC, DEG_PER_HOUR, DEG_PER_RT_HOUR, Gyro, JointEncoders, RelativePosition,
                                     StarTracker)
from breve.navigation.translation import RelativeKF

#: The spawn key of the navigation sensors' random stream (the uncertainty model has the seed's own).
NAVIGATION_STREAM = 1


def _every(period: float, dt: float) -> int:
    return max(1, int(round(period / dt)))


def _or_zeros(x: np.ndarray | None) -> np.ndarray:
    return np.zeros(3) if x is None else x


class Navigator(Carries):
    """Sensors and filters of one mission (module docstring).

    Args:
        nav: the spec's ``navigation`` section (enabled).
        mass: the system's mass [kg] (the relative filter's input is force / mass).
        dt: the control period [s].
        seed: the run's seed.
    """

    CARRIED = ("rng", "gyro", "attitude_fusion", "relative_fusion", "tracker_flight", "relative_flight", "force_W",
               "R_prev", "omega_meas", "q_read", "motor_read", "qdot_read", "k")

    def __init__(self, nav, mass: float, dt: float, seed: int):
        s = nav.sensors
        self.nav, self.mass, self.dt = nav, float(mass), float(dt)
        self.rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(NAVIGATION_STREAM,)))
        self.sigma_bias0 = s.gyro.initial_bias * DEG_PER_HOUR
        self.gyro = Gyro(s.gyro.angle_random_walk * DEG_PER_RT_HOUR,
                         s.gyro.bias_instability * DEG_PER_HOUR / math.sqrt(s.gyro.bias_time))
        st = s.star_tracker
        self.tracker = StarTracker(st.cross_boresight * ARCSEC, st.about_boresight * ARCSEC,
                                   np.asarray(st.boresight, dtype=float), tuple(tuple(w) for w in st.outages))
        self.tracker_every = _every(st.period, dt)
        self.tracker_flight = InFlight(int(round(st.latency / dt)))
        self.encoders = JointEncoders(2.0 * math.pi / 2 ** s.encoders.bits)
        self.motor = JointEncoders(2.0 * math.pi / 2 ** s.encoders.bits / s.encoders.gear_ratio)
        self.controls = bool(nav.control)
        r = s.relative
        self.sensor = RelativePosition(r.sigma_0, r.sigma_per_m, r.dropout)
        self.relative_every = _every(r.period, dt)
        self.relative_flight = InFlight(int(round(r.latency / dt)))
        self.attitude_fusion: LateFusion | None = None   # the filters, made at the first period
        self.relative_fusion: LateFusion | None = None
        self.force_W = np.zeros(3)
        self.R_prev: np.ndarray | None = None
        self.omega_meas = np.zeros(3)        # the last gyro sample [rad/s] (none before the first period)
        self.q_read = self.motor_read = self.qdot_read = None   # the encoders' last readings [rad, rad/s]
        self.k = 0
        self.keep_out = None            # the robot's distance on the estimate (navigation.control)
        self.keep_out_limit = 0.0
        self.keep_out_record: dict = {}

    @property
    def attitude(self) -> AttitudeMEKF | None:
        """The attitude and gyro-bias MEKF (None before the first period)."""
        return None if self.attitude_fusion is None else self.attitude_fusion.filter

    @property
    def relative(self) -> RelativeKF | None:
        """The relative CoM filter (None before the first period)."""
        return None if self.relative_fusion is None else self.relative_fusion.filter

    def attach_keep_out(self, keep_out, distance: float) -> None:
        """Keep the robot ``distance`` [m] plus ``navigation.keep_out_sigmas`` of the CoM estimate's
        sigma from the target, on the estimated configuration (``keep_out``: a
        :class:`~breve.inspection.keepout.KeepOut` of its own: its bounds follow the estimate)."""
        self.keep_out, self.keep_out_limit = keep_out, float(distance)

    def carried_state(self) -> dict:
        state = super().carried_state()
        state["keep_out_record"] = dict(self.keep_out_record)
        state["keep_out"] = None if self.keep_out is None else self.keep_out.carried_state()
        return state

    def load_carried_state(self, state: dict) -> None:
        super().load_carried_state(state)
        self.keep_out_record = dict(state.get("keep_out_record") or {})
        if self.keep_out is not None:
            self.keep_out.load_carried_state(state["keep_out"])

    def keep_out_step(self, k: int, every: int, data_estimate) -> dict:
        """The keep-out on the estimate (``data_estimate``'s placements, the estimated
        configuration's) at period ``k``: its distance [m] and its margin over
        ``keep_out.distance`` plus ``keep_out_sigmas`` times the CoM estimate's largest position
        sigma [m]; taken every ``every`` periods and held between, as the true keep-out is."""
        if k % every:
            return self.keep_out_record
        ko = self.keep_out.update(data_estimate)
        sigma = float(np.sqrt(np.max(np.diag(self.relative.P)[:3])))
        kept = self.keep_out_limit + self.nav.keep_out_sigmas * sigma
        self.keep_out_record = {"nav_keep_out_distance": ko.distance, "nav_keep_out_margin": ko.distance - kept}
        return self.keep_out_record

    def _start(self, R_WB: np.ndarray, p_c: np.ndarray, v_c: np.ndarray) -> None:
        nav, rng = self.nav, self.rng
        self.gyro.bias = self.sigma_bias0 * rng.standard_normal(3)
        attitude = AttitudeMEKF.started(R_WB, math.radians(nav.initial_attitude), self.sigma_bias0, self.gyro, rng)
        self.attitude_fusion = LateFusion(attitude, self.tracker_flight.latency)
        sig = np.array([nav.initial_position] * 3 + [nav.initial_velocity] * 3)
        relative = RelativeKF.started(np.concatenate([p_c, v_c]), sig, nav.sensors.relative.accel_psd, rng)
        self.relative_fusion = LateFusion(relative, self.relative_flight.latency)

    def step(self, k: int, R_WB: np.ndarray, p_c: np.ndarray, v_c: np.ndarray, q_arm: np.ndarray) -> dict:
        """Period ``k``'s sensing and filtering on the truth at its start (module docstring);
        its record.

        Args:
            R_WB: (3, 3) the true bus attitude (world from bus);
            p_c, v_c: (3,) the true CoM position [m] and velocity [m/s] relative to the target;
            q_arm: (n,) the true joint angles [rad].
        """
        t = k * self.dt
        if self.attitude_fusion is None:
            self._start(R_WB, p_c, v_c)
        att_fusion, rel_fusion, rng = self.attitude_fusion, self.relative_fusion, self.rng
        att, rel = att_fusion.filter, rel_fusion.filter
        star_innovation = relative_innovation = None
        R_WB = np.array(R_WB, dtype=float)
        if k > 0:
            omega_mean_B = pin.log3(self.R_prev.T @ R_WB) / self.dt
            self.omega_meas = self.gyro.measure(omega_mean_B, self.dt, rng)
            att_fusion.propagate(k, self.omega_meas, self.dt)
            rel_fusion.propagate(k, self.force_W, self.mass, self.dt)
        if k % self.tracker_every == 0 and k > 0:
            R_meas = self.tracker.measure(R_WB, t, rng)
            if R_meas is not None:
                self.tracker_flight.put(k, R_meas)
        for taken, R_meas in self.tracker_flight.due(k):
            r, S = att_fusion.update(taken, R_meas, self.tracker.covariance_B)
            star_innovation = r / np.sqrt(np.diag(S))
        if k % self.relative_every == 0 and k > 0:
            z = self.sensor.measure(p_c, rng)
            if z is not None:
                self.relative_flight.put(k, z)
        for taken, z in self.relative_flight.due(k):
            r, S = rel_fusion.update(taken, z, self.sensor.sigma(float(np.linalg.norm(z))))
            relative_innovation = r / np.sqrt(np.diag(S))
        q_read = self.encoders.measure(q_arm)
        motor = self.motor.measure(q_arm)
        self.qdot_read = np.zeros_like(motor) if self.motor_read is None else (motor - self.motor_read) / self.dt
        self.q_read, self.motor_read = q_read, motor
        self.R_prev = R_WB
        self.k = k + 1
        e_att = att.error(R_WB, self.gyro.bias)
        e_rel = np.concatenate([p_c, v_c]) - rel.x
        sigma_rel = np.sqrt(np.diag(rel.P))
        return {
            "nav_attitude_estimate": pin.Quaternion(att.R_WB).coeffs().copy(),   # world from bus, x y z w
            "nav_position_estimate_W": rel.x[:3].copy(),           # the CoM relative to the target [m]
            "nav_attitude_error_deg": math.degrees(float(np.linalg.norm(e_att[:3]))),
            "nav_attitude_error_B_deg": np.degrees(e_att[:3]),     # per bus axis, truth less estimate
            "nav_position_error_W": e_rel[:3].copy(),               # per world axis [m], truth less estimate
            "nav_attitude_sigma_deg": att.sigma_deg(),
            "nav_gyro_bias_error_deg_h": e_att[3:] / DEG_PER_HOUR,
            "nav_position_error": float(np.linalg.norm(e_rel[:3])),
            "nav_gyro_bias_sigma_deg_h": np.sqrt(np.diag(att.P)[3:]) / DEG_PER_HOUR,
            "nav_position_sigma": sigma_rel[:3],
            "nav_velocity_error": float(np.linalg.norm(e_rel[3:])),
            "nav_velocity_sigma": sigma_rel[3:],
            "nav_nees_attitude": nees(e_att, att.P),
            "nav_nees_relative": nees(e_rel, rel.P),
            "nav_encoder_error_max": float(np.abs(q_read - q_arm).max()) if len(q_arm) else 0.0,
            "nav_star_tracker": star_innovation is not None,      # a sample was fused this period
            "nav_relative_sample": relative_innovation is not None,
            "nav_star_innovation": _or_zeros(star_innovation),        # per bus axis / its predicted sigma
            "nav_relative_innovation": _or_zeros(relative_innovation),  # per world axis / its predicted sigma
        }

    def estimated_state(self, robot, data) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(q, v, p_c, v_c)``: the state the controller flies on under ``navigation.control``,
        built from the estimates of this period (after :meth:`step`).

        The bus attitude is the MEKF's, its rate the gyro's last sample less the estimated bias;
        the joint angles are the joint encoders' and their rates the motor encoders' counts over
        the period; the bus position and (bus-frame) linear velocity are those that put the
        system CoM where the relative filter has it, at the velocity it has (the CoM of the
        estimated configuration, ``data`` being scratch Pinocchio data for it).
        """
        att = self.attitude
        R = att.R_WB
        q = np.zeros(robot.nq)
        q[3:7] = pin.Quaternion(R).coeffs()   # x, y, z, w: Pinocchio's order
        q[7:] = self.q_read
        v = np.zeros(robot.nv)
        v[3:6] = self.omega_meas - att.bias
        v[6:] = self.qdot_read
        pin.centerOfMass(robot.model, data, q, v)   # with the bus at the origin, not translating
        p_c, v_c = self.relative.x[:3].copy(), self.relative.x[3:].copy()
        q[0:3] = p_c - data.com[0]
        v[0:3] = R.T @ (v_c - data.vcom[0])
        return q, v, p_c, v_c

    def command(self, force_W: np.ndarray) -> None:
        """The CoM force [N] the controller commanded this period: the relative filter's input over it."""
        self.force_W = np.asarray(force_W, dtype=float).copy()
