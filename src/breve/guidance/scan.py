"""The scan aim: the arm points the camera off the bus's inward axis, at the surface not yet seen.

``guidance.camera.aim: scan`` (options ``guidance.camera.scan``). The bus reference is the inward
mode's, untouched; only the camera reference changes. Three parts:

**Aim parametrisation.** The camera axis is the desired bus frame ``D`` (inward ``z``) turned by
the *swing* ``theta = (theta_x, theta_y)`` [rad], a rotation vector in D's x-y plane (no twist
about the optical axis), ``Q(theta) = exp([theta_x, theta_y, 0])``:

    R_W_ed = R_W_bd Q(theta),   z_ed = R_W_ed e_z,   p_ed = p_cd + r_cam z_ed                  (1)

The angle between the camera axis and the bus axis is ``|theta|``, so the aim cone of half-angle
``cone_deg`` is the disk ``|theta| <= cone`` (convex: a straight slew between two aims in the
cone stays in it). With the right Jacobian ``J_r`` of SO(3) (``R^T R_dot = [J_r(theta) theta_dot]x``),
the analytic rate feed-forward is

    omega_ed_W = R_W_bd (omega_bd_D + Q J_r(theta) theta_dot),
    nu_e+_des = [r_cam omega_ed_W x z_ed ; omega_ed_W]                                          (2)

(eq. 2 of :mod:`breve.guidance.mission`, with the bus rate plus the swing's).

**Slew** (:class:`AimSlew`). Choice: a discrete double integrator at the control period, the
reference's own clock, so that the feed-forward is *exactly* the rate of the reference the
controller sees (``theta_(k+1) = theta_k + theta_dot_k dt``, like ``s_d``): the swing rate heads
for the braking curve toward the goal, ``v_des = min(max_rate, b(|e|)) e / |e|`` (``b``: the speed
that stops within ``|e|`` when slowing by ``max_accel dt`` a step, about ``sqrt(2 max_accel |e|)``),
with its outward radial part held to the braking curve toward the cone's edge, and changes by at
most ``max_accel dt`` per step. So ``|theta_dot| <= max_rate`` and
``|theta_dot_(k+1) - theta_dot_k| <= max_accel dt`` hold by construction (measured by the
tests), the reference is C0 in rate-integrated angle with a rate that jumps by at most
``max_accel dt`` per period. (A continuous-time filter with an analytic rate would be smoother
between steps, but the controller samples at dt anyway and its rate term would then not be the
step's own motion.)

**Planner** (:class:`ScanPlanner`). Every ``replan_period`` [s] (whole control periods) it
scores ``1 + rings * per_ring`` candidate swings -- the inward axis and rings at
``cone * i / rings`` -- by the area not yet seen (``CoverageMap.counts == 0``, area-weighted,
each triangle once) that a coarse frustum (``score_rays_h x score_rays_v`` rays, the inspection
camera's field of view and depth band) would see from the *planned* pose ``horizon`` seconds
ahead on the path (the CoM reference advanced at its current speed, the bus frame there, eq. 1).
All candidates go to Embree in one batched cast. The goal is the best candidate; ties go to the
lower index, so to the inward axis and inner rings, and when nothing unseen is in view the goal is
the inward axis. Choice: greedy over the next horizon, no tour planning -- coverage is limited by
what the path brings into line of sight (on the reference 5-turn helix the bus's underside, 7.2 %
of the area, is seen only once the camera passes below it, at 375-387 s whatever the aim), so
what the arm buys is filling the gaps between helix turns, which a greedy score finds: a helix
of 3 turns instead of 5 (``specs/inspection_scan.yaml``). Coverage itself is still marked from the achieved camera pose by the existing
:class:`~breve.inspection.CoverageMap`.

Deterministic: no randomness, no wall clock; the scores depend only on the coverage counts.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from breve.carried import Carries
from breve.guidance._kernel import exp3
from breve.inspection.camera import PinholeCamera


def swing_rotation(theta: np.ndarray) -> np.ndarray:
    """Q(theta) (3, 3): the rotation by the swing ``theta`` (2,) [rad] about an axis in the x-y plane
    (:func:`breve.guidance._kernel.exp3`, the formula ``pin.exp3`` evaluates, bit for bit)."""
    return exp3(np.array([float(theta[0]), float(theta[1]), 0.0]))


def swing_rate(theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """(3,) angular velocity of Q(theta) in the frame Q turns from (D axes) [rad/s]:
    ``Q J_r(theta) theta_dot``, eq. (2)."""
    th = np.array([theta[0], theta[1], 0.0])
    return exp3(th) @ (pin.Jexp3(th) @ np.array([theta_dot[0], theta_dot[1], 0.0]))


#: The least share of ``max_accel`` the slew's braking at the cone's edge counts on. Where
#: ``max_rate^2 / cone`` (the outward acceleration of crossing at full rate near the edge) is more
#: than the rest of it, the braking cannot cover that term and a goal switch at speed may carry the
#: swing out of the cone (the preflight warns: :func:`breve.sim.preflight.scan_slew_warnings`).
EDGE_ACCEL_FLOOR = 0.25


def candidate_swings(cone: float, rings: int, per_ring: int) -> np.ndarray:
    """(1 + rings * per_ring, 2) candidate swings [rad]: the inward axis, then ring i = 1..rings
    at ``cone * i / rings``, ``per_ring`` azimuths each (ring i turned by half a step on odd i, so
    that neighbouring rings interleave)."""
    out = [np.zeros(2)]
    for i in range(1, rings + 1):
        r = cone * i / rings
        phase = math.pi / per_ring * (i % 2)
        for j in range(per_ring):
            a = 2.0 * math.pi * j / per_ring + phase
            out.append(np.array([r * math.cos(a), r * math.sin(a)]))
    return np.array(out)


class AimSlew(Carries):
    """Rate- and acceleration-limited swing (see the module docstring, "Slew").

    Args:
        cone: cone half-angle [rad]; max_rate: [rad/s]; max_accel: [rad/s^2].

    Attributes:
        theta, theta_dot: (2,) swing [rad] and its rate [rad/s] for the current step.
    """

    CARRIED = ("theta", "theta_dot")   # the swing and its rate

    def __init__(self, cone: float, max_rate: float, max_accel: float):
        self.cone, self.max_rate, self.max_accel = float(cone), float(max_rate), float(max_accel)
        # Radial deceleration the edge braking may count on: moving across at speed w near the
        # edge turns the radial direction, which by itself adds w^2 / r of outward acceleration
        # (at most max_rate^2 / cone there); a quarter of the budget is kept at worst.
        self.edge_accel = max(self.max_accel - self.max_rate ** 2 / self.cone, EDGE_ACCEL_FLOOR * self.max_accel)
        self.theta = np.zeros(2)
        self.theta_dot = np.zeros(2)

    def advance(self, goal: np.ndarray, dt: float) -> None:
        """Move the current swing on by one step (``theta += theta_dot dt``) and choose the next
        step's rate toward ``goal`` (2,) [rad]."""
        a, vmax = self.max_accel, self.max_rate

        def brake(d: float, a: float = a) -> float:
            # The discrete braking curve: from speed v, slowing by a dt per step, the steps cover
            # dt (v + (v - a dt) + ...) = v^2 / (2 a) + v dt / 2 before rest, so this v stops
            # within d exactly (the continuous sqrt(2 a d) overshoots by about v dt / 2).
            return a * (math.sqrt(0.25 * dt * dt + 2.0 * max(d, 0.0) / a) - 0.5 * dt)

        self.theta = self.theta + self.theta_dot * dt
        e = np.asarray(goal, dtype=float) - self.theta
        dist = math.hypot(e[0], e[1])
        # dist / dt: arrive in one step when that is slower (the braking curve alone, ~2 dist / dt
        # for dist << a dt^2, would step over the goal and oscillate about it).
        v_des = np.zeros(2) if dist < 1e-12 else e / dist * min(vmax, brake(dist), dist / dt)
        budget = a * dt
        dv = v_des - self.theta_dot
        size = math.hypot(dv[0], dv[1])
        # Straight toward v_des within the acceleration budget: the rate stays in the disk
        # |theta_dot| <= max_rate (both ends are in it).
        new = self.theta_dot + (dv * (budget / size) if size > budget else dv)
        r = math.hypot(self.theta[0], self.theta[1])
        if r > 1e-12:
            # Braking toward the cone's edge: the outward radial rate must stay on the braking
            # curve of the room left, or a goal switch at speed carries the aim out of the cone.
            # If the straight step breaks that, take the rate on the line (rate . n = cap) nearest
            # v_des within both disks (budget, max_rate); if the line is out of reach, brake
            # radially with the whole budget.
            n = self.theta / r
            cap = brake(self.cone - r, self.edge_accel)
            if float(new @ n) > cap:
                new = self._on_cap_line(self.theta_dot, v_des, n, cap, budget, vmax)
        self.theta_dot = new

    @staticmethod
    def _on_cap_line(rate, v_des, n, cap, budget, vmax) -> np.ndarray:
        tan = np.array([-n[1], n[0]])
        u0, w0 = float(rate @ n), float(rate @ tan)
        lo, hi = -math.inf, math.inf
        for centre_u, centre_w, radius in ((u0, w0, budget), (0.0, 0.0, vmax)):  # disks in (u, w)
            room = radius * radius - (cap - centre_u) ** 2
            if room < 0.0:
                return rate - budget * n
            half = math.sqrt(room)
            lo, hi = max(lo, centre_w - half), min(hi, centre_w + half)
        if lo > hi:
            return rate - budget * n
        w = min(max(float(v_des @ tan), lo), hi)
        return cap * n + w * tan


class ScanPlanner(Carries):
    """Scores candidate swings by the unseen area their coarse frustum would see (module docstring).

    Args:
        target: the inspection target (``ray_caster``, ``triangle_areas``).
        camera: the inspection camera (field of view and depth band are reused).
        options: a ``ScanAimSpec``.

    Attributes:
        candidates: (C, 2) candidate swings [rad].
        last_scores: (C,) unseen area per candidate at the last plan [m^2].
        n_plans: plans made so far.
    """

    CARRIED = ("last_scores", "n_plans")   # the last plan's scores and the plans made

    def __init__(self, target, camera: PinholeCamera, options):
        self.target = target
        self.areas = np.asarray(target.triangle_areas, dtype=float)
        self.camera = PinholeCamera(camera.h_fov_deg, camera.v_fov_deg, options.score_rays_h, options.score_rays_v,
                                    camera.near, camera.far)
        self.candidates = candidate_swings(math.radians(options.cone_deg), options.rings, options.per_ring)
        self._Q = np.array([swing_rotation(th) for th in self.candidates])  # (C, 3, 3)
        self.last_scores = np.zeros(len(self.candidates))
        self.n_plans = 0

    def poses(self, p_cd_W: np.ndarray, R_W_bd: np.ndarray, r_cam: float) -> tuple[np.ndarray, np.ndarray]:
        """Candidate camera poses for a CoM reference and bus frame, eq. (1):
        (R_W_cam (C, 3, 3), p_W (C, 3) [m])."""
        R = np.einsum("ij,cjk->cik", R_W_bd, self._Q)
        return R, p_cd_W[None, :] + r_cam * R[:, :, 2]

    def score(self, R_W_cam: np.ndarray, p_W: np.ndarray, unseen: np.ndarray) -> np.ndarray:
        """(C,) area [m^2] of the ``unseen`` (T,) bool triangles each pose's frustum hits (each
        triangle once per pose; first hit within the depth band), by one batched Embree cast."""
        d_C = self.camera.directions_C                     # (n, 3)
        n = len(d_C)
        d_W = np.einsum("cij,nj->cni", R_W_cam, d_C).reshape(-1, 3)
        origins = np.repeat(p_W, n, axis=0)
        tri, t = self.target.ray_caster.first_hit(origins, d_W)
        ok = (tri >= 0) & (t >= self.camera.near) & (t <= self.camera.far)
        hit = np.zeros((len(p_W), len(self.areas)), dtype=bool)
        rows = np.repeat(np.arange(len(p_W)), n)
        hit[rows[ok], tri[ok]] = True
        return (hit & unseen[None, :]) @ self.areas

    def plan(self, p_cd_W: np.ndarray, R_W_bd: np.ndarray, r_cam: float, counts: np.ndarray) -> np.ndarray:
        """The goal swing (2,) [rad] for the planned CoM reference ``p_cd_W`` (3,) and bus frame
        ``R_W_bd`` (3, 3), given the coverage counts (T,)."""
        R, p = self.poses(p_cd_W, R_W_bd, r_cam)
        self.last_scores = self.score(R, p, np.asarray(counts) == 0)
        self.n_plans += 1
        best = int(np.argmax(self.last_scores))   # first maximum: the inward axis, then inner rings
        return self.candidates[best] if self.last_scores[best] > 0.0 else self.candidates[0]
